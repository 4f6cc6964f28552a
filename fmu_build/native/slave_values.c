/*
 * slave_values.c -- get and set of every value type (LayerValueType): through the slave's getters
 * and setters, or the plans of its Real readers and writers carried out here with no Python call;
 * and FMI 3.0's independent variable, served from the layer's time.
 */
#include "slave_internal.h"

/* The FMI functions that hand arrays over must get them (nvr > 0). */
#define CHECK_ARRAYS(function, ...)                                                            \
    if (nvr > 0 && !(__VA_ARGS__)) {                                                           \
        slave_instance_logf(s, LAYER_ERROR, "%s: NULL array for %zu value references", function, nvr); \
        status = LAYER_ERROR;                                                                  \
        LEAVE();                                                                               \
    }

void slave_free_strings(Instance *s)
{
    size_t i;
    for (i = 0; i < s->n_strings; ++i) free(s->strings[i]);
    free(s->strings);
    s->strings = NULL;
    s->n_strings = 0;
}

/* ---- getters: the slave returns a sequence (list or tuple) of nvr values ---------------- */
typedef int (*ConvertItem)(Instance *s, PyObject *item, void *values, size_t i);

static int convert_real(Instance *s, PyObject *item, void *values, size_t i)
{
    (void)s;
    ((double *)values)[i] = slave_py.PyFloat_AsDouble(item);
    return 0;
}

static int convert_integer(Instance *s, PyObject *item, void *values, size_t i)
{
    long v = slave_py.PyLong_AsLong(item);
    (void)s;
    if (v < INT_MIN || v > INT_MAX) return -1;
    ((int *)values)[i] = (int)v;
    return 0;
}

static int convert_boolean(Instance *s, PyObject *item, void *values, size_t i)
{
    int v = slave_py.PyObject_IsTrue(item);
    (void)s;
    ((int *)values)[i] = v > 0 ? 1 : 0;
    return v < 0 ? -1 : 0;
}

static int convert_boolean_byte(Instance *s, PyObject *item, void *values, size_t i)
{
    int v = slave_py.PyObject_IsTrue(item);
    (void)s;
    ((bool *)values)[i] = v > 0;
    return v < 0 ? -1 : 0;
}

static int convert_string(Instance *s, PyObject *item, void *values, size_t i)
{
    const char *utf8 = slave_py.PyUnicode_AsUTF8(item);
    if (utf8 == NULL) return -1;
    s->strings[i] = strdup(utf8);
    if (s->strings[i] == NULL) return -1;
    s->n_strings = i + 1;
    ((const char **)values)[i] = s->strings[i];
    return 0;
}

/* A reader given as a plan (store, names) (adapter.py, fmi2_real_reader): value[i] =
 * store[names[i]], read here with no Python call at all. */
static int is_reader_plan(PyObject *reader, size_t nvr)
{
    PyObject *type = slave_py.PyObject_Type(reader);
    slave_decref(type);
    if (type != slave_py.TupleType || slave_py.PyTuple_Size(reader) != 2) return 0;
    if (slave_py.PyTuple_Size(slave_py.PyTuple_GetItem(reader, 1)) != (Py_ssize_t)nvr) {
        slave_py.PyErr_Clear(); /* names not a tuple: the plan is called, and fails saying so */
        return 0;
    }
    return 1;
}

static LayerStatus read_by_plan(Instance *s, PyObject *plan, size_t nvr, double value[], const char *function)
{
    PyObject *store = slave_py.PyTuple_GetItem(plan, 0), *names = slave_py.PyTuple_GetItem(plan, 1);
    size_t i;
    for (i = 0; i < nvr; ++i) {
        PyObject *name = slave_py.PyTuple_GetItem(names, (Py_ssize_t)i);
        PyObject *item = slave_py.PyDict_GetItemWithError(store, name); /* borrowed */
        if (item != NULL) value[i] = slave_py.PyFloat_AsDouble(item);
        if (item == NULL || slave_py.PyErr_Occurred() != NULL) {
            if (slave_py.PyErr_Occurred() != NULL) {
                slave_log_python_exception(s, function, "reading a value");
            } else {
                const char *text = slave_py.PyUnicode_AsUTF8(name);
                if (text == NULL) slave_py.PyErr_Clear();
                slave_instance_logf(s, LAYER_ERROR, "%s: the slave holds no value of %s (reference %zu of the call)",
                                    function, text != NULL ? text : "?", i);
            }
            return LAYER_ERROR;
        }
    }
    return LAYER_OK;
}

static LayerStatus get_values(Instance *s, int m, const LayerValueReference vr[], size_t nvr, void *values,
                             ConvertItem convert, const char *function)
{
    VrTuple *entry = slave_vr_entry(s, vr, nvr);
    PyObject *result, *reader = NULL, *type;
    Py_ssize_t n;
    int is_tuple = 1;
    size_t i;
    if (entry == NULL) {
        slave_log_python_exception(s, function, "building the value references");
        return LAYER_ERROR;
    }
    if (m == M_GET_REAL && s->real_reader_factory != NULL) {
        reader = slave_real_callable(s, entry, 0);
        if (reader == NULL) {
            slave_drain_log_queue(s);
            slave_log_python_exception(s, function, "fmi2_real_reader");
            return LAYER_ERROR;
        }
        if (entry->reader_is_plan < 0) entry->reader_is_plan = is_reader_plan(reader, nvr);
        if (entry->reader_is_plan) return read_by_plan(s, reader, nvr, (double *)values, function);
        result = slave_call_python(reader, NULL, 0);
    } else {
        result = slave_call_python(s->methods[m], &entry->tuple, 1);
    }
    slave_drain_log_queue(s);
    if (result == NULL) {
        slave_log_python_exception(s, function, reader != NULL ? "the real reader" : SLAVE_METHODS[m].pythonfmu);
        return LAYER_ERROR;
    }
    type = slave_py.PyObject_Type(result);
    slave_decref(type); /* only compared: the result keeps its type alive */
    if (type == slave_py.TupleType) {
        n = slave_py.PyTuple_Size(result);
    } else if (type == slave_py.ListType) {
        is_tuple = 0;
        n = slave_py.PyList_Size(result);
    } else if (nvr == 1 && convert == convert_real && reader != NULL) {
        /* a reader of one Real returns the number itself (fmi2_real_reader: no tuple per call) */
        ((double *)values)[0] = slave_py.PyFloat_AsDouble(result);
        slave_decref(result);
        if (slave_py.PyErr_Occurred() != NULL) {
            slave_log_python_exception(s, function, "converting a value");
            return LAYER_ERROR;
        }
        return LAYER_OK;
    } else {
        n = -1;
    }
    if (n < 0 || (size_t)n != nvr) {
        if (n < 0) slave_py.PyErr_Clear();
        slave_instance_logf(s, LAYER_ERROR, "%s: the slave returned %s%zd values for %zu value references", function,
                            n < 0 ? "not a list or tuple of " : "", n < 0 ? (Py_ssize_t)0 : n, nvr);
        slave_decref(result);
        return LAYER_ERROR;
    }
    for (i = 0; i < nvr; ++i) {
        PyObject *item = is_tuple ? slave_py.PyTuple_GetItem(result, (Py_ssize_t)i)
                                  : slave_py.PyList_GetItem(result, (Py_ssize_t)i);
        if (item == NULL || convert(s, item, values, i) != 0 || slave_py.PyErr_Occurred() != NULL) {
            if (slave_py.PyErr_Occurred() != NULL) {
                slave_log_python_exception(s, function, "converting a value");
            } else {
                slave_instance_logf(s, LAYER_ERROR, "%s: value of reference %u out of range", function, vr[i]);
            }
            slave_decref(result);
            return LAYER_ERROR;
        }
    }
    slave_decref(result);
    return LAYER_OK;
}

/* ---- setters: the slave gets (value references, values) as two tuples ------------------- */
typedef PyObject *(*MakeItem)(const void *values, size_t i);

static PyObject *make_real(const void *values, size_t i)
{
    return slave_py.PyFloat_FromDouble(((const double *)values)[i]);
}
static PyObject *make_integer(const void *values, size_t i) { return slave_py.PyLong_FromLong(((const int *)values)[i]); }
static PyObject *make_boolean(const void *values, size_t i)
{
    return slave_py.PyBool_FromLong(((const int *)values)[i] != 0);
}
static PyObject *make_boolean_byte(const void *values, size_t i)
{
    return slave_py.PyBool_FromLong(((const bool *)values)[i]);
}
static PyObject *make_string(const void *values, size_t i)
{
    const char *v = ((const char *const *)values)[i];
    return v != NULL ? slave_py.PyUnicode_FromString(v) : NULL;
}

/* A writer given as a plan (store, names, fallback, changed) (adapter.py, fmi2_real_writer):
 * finite values are stored here, store[names[i]] = value[i], then changed() is called if it is
 * not None; a set with a NaN or an infinity goes to fallback(values), which says why it is
 * rejected. No Python frame for the common case: about 0.4 us of a 0.8 us fmi2SetReal.
 * Returns 1 and sets *status if the plan handled the call, 0 if the values must go to fallback. */
static int store_by_plan(Instance *s, PyObject *plan, size_t nvr, const double value[], const char *function,
                         LayerStatus *status)
{
    PyObject *store = slave_py.PyTuple_GetItem(plan, 0), *names = slave_py.PyTuple_GetItem(plan, 1);
    PyObject *changed = slave_py.PyTuple_GetItem(plan, 3), *result;
    size_t i;
    for (i = 0; i < nvr; ++i) {
        if (!isfinite(value[i])) return 0;
    }
    for (i = 0; i < nvr; ++i) {
        PyObject *item = slave_py.PyFloat_FromDouble(value[i]);
        int failed =
            item == NULL || slave_py.PyDict_SetItem(store, slave_py.PyTuple_GetItem(names, (Py_ssize_t)i), item) != 0;
        slave_decref(item);
        if (failed) {
            slave_log_python_exception(s, function, "storing a value");
            *status = LAYER_ERROR;
            return 1;
        }
    }
    if (changed == slave_py.None) {
        *status = LAYER_OK;
        return 1;
    }
    result = slave_call_python(changed, NULL, 0);
    *status = slave_drain_log_queue(s);
    if (result == NULL) {
        slave_log_python_exception(s, function, "the writer's changed()");
        *status = LAYER_ERROR;
    }
    slave_decref(result);
    return 1;
}

/* A writer plan is a 4-tuple whose names are as many as the value references (checked once,
 * where the plan is made: see slave_real_callable). */
static int is_writer_plan(PyObject *writer, size_t nvr)
{
    PyObject *type = slave_py.PyObject_Type(writer);
    slave_decref(type);
    if (type != slave_py.TupleType || slave_py.PyTuple_Size(writer) != 4) return 0;
    if (slave_py.PyTuple_Size(slave_py.PyTuple_GetItem(writer, 1)) != (Py_ssize_t)nvr) {
        slave_py.PyErr_Clear(); /* names not a tuple: the plan is called, and fails saying so */
        return 0;
    }
    return 1;
}

static LayerStatus set_values(Instance *s, int m, const LayerValueReference vr[], size_t nvr, const void *values,
                             MakeItem make, const char *function)
{
    PyObject *args[2], *writer = NULL;
    VrTuple *entry = slave_vr_entry(s, vr, nvr);
    size_t i;
    LayerStatus status;
    if (entry == NULL) {
        slave_log_python_exception(s, function, "building the value references");
        return LAYER_ERROR;
    }
    args[0] = entry->tuple;
    if (m == M_SET_REAL && s->real_writer_factory != NULL) {
        writer = slave_real_callable(s, entry, 1);
        if (writer == NULL) {
            slave_drain_log_queue(s);
            slave_log_python_exception(s, function, "fmi2_real_writer");
            return LAYER_ERROR;
        }
        if (entry->writer_is_plan < 0) entry->writer_is_plan = is_writer_plan(writer, nvr);
        if (entry->writer_is_plan) {
            if (store_by_plan(s, writer, nvr, (const double *)values, function, &status)) return status;
            writer = slave_py.PyTuple_GetItem(writer, 2); /* the fallback, for non-finite values */
        }
    }
    args[1] = slave_py.PyTuple_New((Py_ssize_t)nvr);
    if (args[1] == NULL) {
        slave_log_python_exception(s, function, "building the values");
        return LAYER_ERROR;
    }
    for (i = 0; i < nvr; ++i) {
        PyObject *item = make(values, i);
        if (item == NULL || slave_py.PyTuple_SetItem(args[1], (Py_ssize_t)i, item) != 0) {
            if (slave_py.PyErr_Occurred() != NULL) {
                slave_log_python_exception(s, function, "building the values");
            } else {
                slave_instance_logf(s, LAYER_ERROR, "%s: NULL string for value reference %u", function, vr[i]);
            }
            slave_decref(args[1]);
            return LAYER_ERROR;
        }
    }
    if (writer != NULL) {
        status = slave_finish_result(s, m, slave_call_python(writer, &args[1], 1), function, 1);
    } else {
        status = slave_finish_call(s, m, slave_call_python(s->methods[m], args, 2), function);
    }
    slave_decref(args[1]);
    return status;
}


static const struct {
    int get, set; /* SLAVE_METHODS */
    ConvertItem convert;
    MakeItem make;
} VALUE_TYPES[] = {
    [LAYER_FLOAT64] = {M_GET_REAL, M_SET_REAL, convert_real, make_real},
    [LAYER_INT32] = {M_GET_INTEGER, M_SET_INTEGER, convert_integer, make_integer},
    [LAYER_BOOLEAN_INT] = {M_GET_BOOLEAN, M_SET_BOOLEAN, convert_boolean, make_boolean},
    [LAYER_BOOLEAN_BYTE] = {M_GET_BOOLEAN, M_SET_BOOLEAN, convert_boolean_byte, make_boolean_byte},
    [LAYER_STRING] = {M_GET_STRING, M_SET_STRING, convert_string, make_string},
};

/* Where the layer's independent variable (FMI 3.0's time) is among vr, or -1. */
static long time_index(const Instance *s, const LayerValueReference vr[], size_t nvr)
{
    size_t i;
    if (!s->serves_time) return -1;
    for (i = 0; i < nvr; ++i) {
        if (vr[i] == s->time_vr) return (long)i;
    }
    return -1;
}

/* A Float64 get that names the independent variable: its values are the current time, the
 * others come from the slave in one call. */
static LayerStatus get_reals_with_time(Instance *s, const LayerValueReference vr[], size_t nvr, double values[],
                                       const char *function)
{
    size_t i, n = 0;
    LayerValueReference *others = malloc(nvr * sizeof *others);
    double *other_values = malloc(nvr * sizeof *other_values);
    LayerStatus status = LAYER_OK;
    if (others == NULL || other_values == NULL) {
        slave_instance_logf(s, LAYER_ERROR, "%s: out of memory", function);
        status = LAYER_ERROR;
        goto done;
    }
    for (i = 0; i < nvr; ++i) {
        if (vr[i] != s->time_vr) others[n++] = vr[i];
    }
    if (n > 0) status = get_values(s, M_GET_REAL, others, n, other_values, convert_real, function);
    if (status > LAYER_WARNING) goto done;
    for (i = 0, n = 0; i < nvr; ++i) values[i] = vr[i] == s->time_vr ? s->last_successful_time : other_values[n++];
done:
    free(others);
    free(other_values);
    return status;
}

LayerStatus layer_get(void *c, const char *function, LayerValueType type, const LayerValueReference vr[], size_t nvr,
                      void *values)
{
    ENTER(c, function, 0);
    CHECK_ARRAYS(function, vr != NULL && values != NULL);
    if (type == LAYER_STRING) { /* the strings of the last call are freed now, as the standard allows */
        slave_free_strings(s);
        s->strings = calloc(nvr > 0 ? nvr : 1, sizeof *s->strings);
        if (s->strings == NULL) {
            slave_instance_logf(s, LAYER_ERROR, "%s: out of memory", function);
            status = LAYER_ERROR;
            LEAVE();
        }
    }
    if (s->model_exchange && s->me_outputs_stale) {
        status = slave_me_publish(s, function);
        if (status > LAYER_WARNING) LEAVE();
    }
    if (type == LAYER_FLOAT64 && time_index(s, vr, nvr) >= 0) {
        status = get_reals_with_time(s, vr, nvr, (double *)values, function);
        LEAVE();
    }
    status = get_values(s, VALUE_TYPES[type].get, vr, nvr, values, VALUE_TYPES[type].convert, function);
    LEAVE();
}

LayerStatus layer_set(void *c, const char *function, LayerValueType type, const LayerValueReference vr[], size_t nvr,
                      const void *values)
{
    ENTER(c, function, 0);
    long t;
    CHECK_ARRAYS(function, vr != NULL && values != NULL);
    t = type == LAYER_FLOAT64 ? time_index(s, vr, nvr) : -1;
    if (t >= 0) { /* FMI 3.0, 2.4.7.4: no fmi3Set{VariableType} of the independent variable */
        slave_instance_logf(s, LAYER_ERROR, "%s: %s (value reference %u) is the independent variable: it cannot be set "
                            "(%.17g rejected; nothing set)", function, s->time_name, vr[t],
                            ((const double *)values)[t]);
        status = LAYER_ERROR;
        LEAVE();
    }
    status = set_values(s, VALUE_TYPES[type].set, vr, nvr, values, VALUE_TYPES[type].make, function);
    if (s->model_exchange) s->me_outputs_stale = 1; /* the derivatives depend on the inputs */
    LEAVE();
}
