/*
 * slave_calls.c -- the slave object and the calls into it: constructing it with pythonfmu's keyword
 * arguments, binding its methods (SLAVE_METHODS: our protocol's, else pythonfmu's), the status of a
 * finished call, and the cache of value-reference tuples with their Real readers and writers.
 */
#include "slave_internal.h"

/* ------------------------------------------------------------------------------------------ */
/* Calls into the slave                                                                       */
/* ------------------------------------------------------------------------------------------ */
/* Our protocol's name and pythonfmu's of every method the layer calls (M_*). */
const SlaveMethod SLAVE_METHODS[M_COUNT] = {
    {"fmi2_setup_experiment", "setup_experiment", RESULT_STATUS},
    {"fmi2_enter_initialization_mode", "enter_initialization_mode", RESULT_STATUS},
    {"fmi2_exit_initialization_mode", "exit_initialization_mode", RESULT_STATUS},
    {"fmi2_do_step", "do_step", RESULT_STEP},
    {"fmi2_terminate", "terminate", RESULT_STATUS},
    {"fmi2_get_real", "get_real", RESULT_VALUE}, /* fmi2_real_reader first: see slave_real_callable */
    {"fmi2_get_integer", "get_integer", RESULT_VALUE},
    {"fmi2_get_boolean", "get_boolean", RESULT_VALUE},
    {"fmi2_get_string", "get_string", RESULT_VALUE},
    {"fmi2_set_real", "set_real", RESULT_STATUS}, /* fmi2_real_writer first */
    {"fmi2_set_integer", "set_integer", RESULT_STATUS},
    {"fmi2_set_boolean", "set_boolean", RESULT_STATUS},
    {"fmi2_set_string", "set_string", RESULT_STATUS},
    {"fmi2_get_state", "_get_fmu_state", RESULT_VALUE},
    {"fmi2_set_state", "_set_fmu_state", RESULT_STATUS},
    {"fmi2_state_to_bytes", "_fmu_state_to_bytes", RESULT_VALUE},
    {"fmi2_state_from_bytes", "_fmu_state_from_bytes", RESULT_VALUE},
};

/* The status of a finished call of method m: what the protocol method returned, or pythonfmu's
 * convention plus the logged-error rule. result is consumed unless keep_result. */
LayerStatus slave_finish_result(Instance *s, int m, PyObject *result, const char *function, int protocol)
{
    LayerStatus logged = slave_drain_log_queue(s);
    LayerStatus status = LAYER_OK;
    if (result == NULL) {
        slave_log_python_exception(s, function, protocol ? SLAVE_METHODS[m].protocol : SLAVE_METHODS[m].pythonfmu);
        return LAYER_ERROR;
    }
    if (protocol && SLAVE_METHODS[m].kind != RESULT_VALUE) {
        long code = result == slave_py.None ? 0 : slave_py.PyLong_AsLong(result);
        if (code == -1 && slave_py.PyErr_Occurred() != NULL) {
            slave_py.PyErr_Clear();
            slave_instance_logf(s, LAYER_ERROR, "%s: %s returned no status", function, SLAVE_METHODS[m].protocol);
            code = LAYER_ERROR;
        } else if (code < LAYER_OK || code > LAYER_ERROR) {
            /* LAYER_FATAL is the layer's to say (a broken interpreter), not a slave's */
            slave_instance_logf(s, LAYER_ERROR, "%s: %s returned status %ld (expected 0..3)", function,
                                SLAVE_METHODS[m].protocol, code);
            code = LAYER_ERROR;
        }
        status = (LayerStatus)code;
    } else {
        if (SLAVE_METHODS[m].kind == RESULT_STEP) {
            int ok = slave_py.PyObject_IsTrue(result);
            if (ok < 0) slave_py.PyErr_Clear();
            if (ok <= 0) status = LAYER_DISCARD;
        }
        if (logged >= LAYER_ERROR) status = LAYER_ERROR;
    }
    slave_decref(result);
    return status;
}

LayerStatus slave_finish_call(Instance *s, int m, PyObject *result, const char *function)
{
    return slave_finish_result(s, m, result, function, s->uses_protocol[m]);
}

static void clear_vr_entry_callables(VrTuple *c)
{
    slave_decref(c->reader);
    slave_decref(c->writer);
    c->reader = c->writer = NULL;
    c->writer_is_plan = -1;
    c->reader_is_plan = -1;
}

/* The cache entry of these value references (see VrTuple), made if new; NULL on failure. */
VrTuple *slave_vr_entry(Instance *s, const LayerValueReference vr[], size_t nvr)
{
    unsigned i;
    VrTuple *slot;
    PyObject *tuple;
    for (i = 0; i < VR_CACHE_SIZE; ++i) {
        VrTuple *c = &s->vr_cache[i];
        if (c->tuple != NULL && c->n == nvr && (nvr == 0 || memcmp(c->vrs, vr, nvr * sizeof *vr) == 0)) return c;
    }
    tuple = slave_py.PyTuple_New((Py_ssize_t)nvr);
    if (tuple == NULL) return NULL;
    for (i = 0; i < nvr; ++i) {
        PyObject *item = slave_py.PyLong_FromUnsignedLong(vr[i]);
        if (item == NULL || slave_py.PyTuple_SetItem(tuple, (Py_ssize_t)i, item) != 0) {
            slave_decref(tuple);
            return NULL;
        }
    }
    slot = &s->vr_cache[s->vr_cache_next];
    s->vr_cache_next = (s->vr_cache_next + 1) % VR_CACHE_SIZE;
    clear_vr_entry_callables(slot);
    slave_decref(slot->tuple);
    free(slot->vrs);
    slot->vrs = malloc(nvr > 0 ? nvr * sizeof *vr : 1);
    if (slot->vrs == NULL) {
        slot->tuple = NULL;
        slave_decref(tuple);
        return NULL;
    }
    if (nvr > 0) memcpy(slot->vrs, vr, nvr * sizeof *vr);
    slot->n = nvr;
    slot->tuple = tuple;
    return slot;
}

void slave_clear_methods(Instance *s)
{
    int m;
    unsigned i;
    for (m = 0; m < M_COUNT; ++m) {
        slave_decref(s->methods[m]);
        s->methods[m] = NULL;
    }
    /* readers and writers belong to the slave object they were made by */
    for (i = 0; i < VR_CACHE_SIZE; ++i) clear_vr_entry_callables(&s->vr_cache[i]);
    slave_decref(s->real_reader_factory);
    slave_decref(s->real_writer_factory);
    s->real_reader_factory = s->real_writer_factory = NULL;
    slave_decref(s->log_queue);
    s->log_queue = NULL;
}

/* Bound methods of a new slave object, looked up once. 0, or -1 with a Python exception. */
int slave_bind_methods(Instance *s)
{
    int m;
    for (m = 0; m < M_COUNT; ++m) {
        const char *name = SLAVE_METHODS[m].protocol;
        s->uses_protocol[m] = slave_py.PyObject_HasAttrString(s->slave, name);
        if (!s->uses_protocol[m]) name = SLAVE_METHODS[m].pythonfmu;
        s->methods[m] = slave_py.PyObject_GetAttrString(s->slave, name);
        if (s->methods[m] == NULL) return -1;
    }
    if (slave_py.PyObject_HasAttrString(s->slave, "fmi2_real_reader")) {
        s->real_reader_factory = slave_py.PyObject_GetAttrString(s->slave, "fmi2_real_reader");
        if (s->real_reader_factory == NULL) return -1;
    }
    if (slave_py.PyObject_HasAttrString(s->slave, "fmi2_real_writer")) {
        s->real_writer_factory = slave_py.PyObject_GetAttrString(s->slave, "fmi2_real_writer");
        if (s->real_writer_factory == NULL) return -1;
    }
    s->log_queue = slave_py.PyObject_GetAttrString(s->slave, "log_queue");
    if (s->log_queue == NULL) return -1;
    return 0;
}

/* The reader (writer) of these value references, made once by the slave's factory: a callable
 * the layer then calls with no Python-side lookup at all. Borrowed; NULL with an exception. */
PyObject *slave_real_callable(Instance *s, VrTuple *entry, int writer)
{
    PyObject **slot = writer ? &entry->writer : &entry->reader;
    if (*slot == NULL)
        *slot = slave_call_python(writer ? s->real_writer_factory : s->real_reader_factory, &entry->tuple, 1);
    return *slot;
}

/* A new slave object (pythonfmu's keyword arguments); 0, or -1 with a Python exception. */
PyObject *slave_construct_slave(Instance *s)
{
    PyObject *args = NULL, *kwargs = NULL, *value, *slave = NULL;
    int failed = 0;
    args = slave_py.PyTuple_New(0);
    kwargs = slave_py.PyDict_New();
    if (args == NULL || kwargs == NULL) goto done;
#define SET(key, expr)                                                                \
    value = (expr);                                                                   \
    if (value == NULL || slave_py.PyDict_SetItemString(kwargs, key, value) != 0) failed = 1; \
    slave_decref(value);
    SET("instance_name", slave_py.PyUnicode_FromString(s->instance_name));
    SET("resources", slave_py.PyUnicode_FromString(s->resources));
    SET("visible", slave_py.PyBool_FromLong(s->visible));
    SET("logger", slave_py.PyLong_FromVoidPtr(s)); /* pythonfmu passes its logger's address; unused */
#undef SET
    if (!failed) slave = slave_py.PyObject_Call(s->cls, args, kwargs);
done:
    slave_decref(args);
    slave_decref(kwargs);
    return slave;
}
