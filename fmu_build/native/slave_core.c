/*
 * slave_core.c -- the shared core of our native FMI layers (slave_core.h): the FMI calls
 * implemented directly on the Python slave object through the CPython C API, for the thin
 * entry-point files fmi2_functions.c (FMI 2.0) and fmi3_functions.c (FMI 3.0).
 *
 * Installed as binaries/<platform>/<modelIdentifier>.so in place of pythonfmu 0.7.0's C++
 * library (fmu_build/native_shim.py), for x86-64 and aarch64 Linux and (as <id>.dll) x86-64
 * Windows, in the platform folders each FMI version names (native_shim.PLATFORM_FOLDERS). The
 * few _WIN32 parts: exports (slave_core.h), own file name, pinning, resource URI.
 * Why our own layer (docs/performance.md, docs/interop.md):
 *   - pythonfmu's library costs about 2 us a call (a new list per call, a method looked up by
 *     name, the log queue read through attribute lookups) and can only return OK, Discard or
 *     Fatal: a slave could not say fmi2Error;
 *   - it does not link libpython, so a C/C++ host cannot load it, and it frees a borrowed
 *     reference while finding the slave class (the heap corruption at process exit, PythonFMU
 *     issue #228);
 *   - it has no FMI 3.0.
 *
 * How a slave is found (as pythonfmu does): resources/slavemodule.txt names the module; it is
 * imported with resources/ first on sys.path; the class is the one named like the model
 * identifier (pythonfmu's modelIdentifier is the class name; ours is this library's file name).
 * It is constructed with pythonfmu's keyword arguments: instance_name, resources, visible, logger.
 * The same slave serves both FMI versions: the Python side knows nothing of the version.
 *
 * The Python side (slave_support/adapter.py, "native layer protocol"): for every call the layer
 * uses the slave's fmi2_* method if it has one, else pythonfmu's method of the same role:
 *   fmi2_* methods that change things (setup, initialization, doStep, terminate, set_*, set
 *   state) return the call's status as an int (0 OK .. 3 Error); getters return a sequence.
 *   The Real values, the hot path, go through two factories instead: fmi2_real_reader(vrs) and
 *   fmi2_real_writer(vrs) return, once per value-reference tuple (cached here, see VrTuple),
 *   either a callable, () -> values (a single Real's: the number) and (values) -> status, called
 *   for each later get / set of those references, or a plan that the layer carries out itself
 *   with no Python call: (store, names) to read value[i] = store[names[i]], (store, names,
 *   fallback, changed) to store finite values so, then call changed() unless it is None; a set
 *   with a NaN or an infinity goes to fallback(values) -> status (read_by_plan, store_by_plan).
 *   pythonfmu's methods return None (do_step: a bool); for them the layer keeps pythonfmu's
 *   convention and our old shim's rule: a message logged with status >= Error during the call
 *   makes it Error, do_step returning False without one is Discard.
 * Either way the slave's log_queue (pythonfmu's LogMsg list) is drained after every call and
 * forwarded to the host's logger, filtered by SetDebugLogging (errors always pass).
 *
 * Status codes: Error when the slave reports an error or raises (the exception text is logged,
 * the instance stays usable); Fatal only when the interpreter is gone. A failed reset (the
 * constructor raised) leaves the instance unusable until a successful reset: every call then
 * returns Error saying so.
 *
 * Python is found and started by python_runtime.c (python_runtime.h); every C-API function is
 * looked up by name (dlsym) and only exported functions are used (Py_IncRef / Py_DecRef, no
 * macros that touch object layouts), so one binary serves CPython 3.10 .. 3.13. Every entry
 * point holds the GIL through PyGILState_Ensure / PyGILState_Release: fmpy's ctypes calls
 * release it, C hosts never hold it, and hosts may call from any thread (one at a time per
 * instance, as FMI requires).
 *
 * The library is linked with -z nodelete (native_shim.py): Python keeps objects made while it
 * ran, so it must never be unmapped under them; and the interpreter is never finalized here,
 * because every FMU's copy of this library shares it.
 */
#define _GNU_SOURCE
#ifdef _WIN32
#include <windows.h> /* the win64 build: GetModuleHandleEx, GetModuleFileName (model_identifier) */
#else
#include <dlfcn.h>
#endif
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/types.h>

#include "python_runtime.h"
#include "slave_core.h"

/* ------------------------------------------------------------------------------------------ */
/* The CPython C API, by name                                                                 */
/* ------------------------------------------------------------------------------------------ */
typedef struct _object PyObject;
typedef ssize_t Py_ssize_t;
typedef int PyGILState_STATE; /* an enum in Python.h: int-sized */

static struct {
    int ready;
    int (*Py_IsInitialized)(void);
    PyGILState_STATE (*PyGILState_Ensure)(void);
    void (*PyGILState_Release)(PyGILState_STATE);
    void (*Py_IncRef)(PyObject *);
    void (*Py_DecRef)(PyObject *);
    PyObject *None;
    PyObject *(*PyImport_ImportModule)(const char *);
    PyObject *(*PyObject_GetAttrString)(PyObject *, const char *);
    int (*PyObject_HasAttrString)(PyObject *, const char *);
    PyObject *(*PyObject_Call)(PyObject *, PyObject *, PyObject *);
    PyObject *(*PyObject_Vectorcall)(PyObject *, PyObject *const *, size_t, PyObject *); /* 3.11+ */
    PyObject *(*PyObject_Str)(PyObject *);
    int (*PyObject_IsTrue)(PyObject *);
    PyObject *(*PyTuple_New)(Py_ssize_t);
    int (*PyTuple_SetItem)(PyObject *, Py_ssize_t, PyObject *);
    PyObject *(*PyTuple_GetItem)(PyObject *, Py_ssize_t);
    Py_ssize_t (*PyTuple_Size)(PyObject *);
    Py_ssize_t (*PyList_Size)(PyObject *);
    PyObject *(*PyList_GetItem)(PyObject *, Py_ssize_t);
    int (*PyList_Insert)(PyObject *, Py_ssize_t, PyObject *);
    int (*PyList_SetSlice)(PyObject *, Py_ssize_t, Py_ssize_t, PyObject *);
    int (*PySequence_Contains)(PyObject *, PyObject *);
    PyObject *(*PyDict_New)(void);
    int (*PyDict_SetItemString)(PyObject *, const char *, PyObject *);
    int (*PyDict_SetItem)(PyObject *, PyObject *, PyObject *);
    PyObject *(*PyDict_GetItemWithError)(PyObject *, PyObject *);
    PyObject *(*PyDict_Keys)(PyObject *);
    PyObject *(*PyUnicode_FromString)(const char *);
    const char *(*PyUnicode_AsUTF8)(PyObject *);
    PyObject *(*PyUnicode_Join)(PyObject *, PyObject *);
    PyObject *(*PyFloat_FromDouble)(double);
    double (*PyFloat_AsDouble)(PyObject *);
    PyObject *(*PyLong_FromLong)(long);
    PyObject *(*PyLong_FromUnsignedLong)(unsigned long);
    PyObject *(*PyLong_FromVoidPtr)(void *);
    long (*PyLong_AsLong)(PyObject *);
    PyObject *(*PyBool_FromLong)(long);
    PyObject *(*PyBytes_FromStringAndSize)(const char *, Py_ssize_t);
    int (*PyBytes_AsStringAndSize)(PyObject *, char **, Py_ssize_t *);
    PyObject *(*PyErr_Occurred)(void);
    PyObject *(*PyObject_Type)(PyObject *);
    PyObject *TupleType; /* &PyTuple_Type, &PyList_Type: a result's type is compared with */
    PyObject *ListType;  /* these instead of asking PyTuple_Size first, which sets (and costs)
                            a SystemError for every list */
    void (*PyErr_Fetch)(PyObject **, PyObject **, PyObject **);
    void (*PyErr_NormalizeException)(PyObject **, PyObject **, PyObject **);
    void (*PyErr_Clear)(void);
} py;

/* Resolves every function once per copy of this library; 0 on success, else -1 and the
 * missing name in message. */
static int resolve_python_api(char *message, size_t size)
{
#define NEED(field, name)                                                                      \
    do {                                                                                       \
        *(void **)(&py.field) = hydroarm_python_symbol(name);                                  \
        if (py.field == NULL) {                                                                \
            snprintf(message, size, "the loaded Python runtime has no C-API function %s", name); \
            return -1;                                                                         \
        }                                                                                      \
    } while (0)
    if (py.ready) return 0;
    NEED(Py_IsInitialized, "Py_IsInitialized");
    NEED(PyGILState_Ensure, "PyGILState_Ensure");
    NEED(PyGILState_Release, "PyGILState_Release");
    NEED(Py_IncRef, "Py_IncRef");
    NEED(Py_DecRef, "Py_DecRef");
    NEED(None, "_Py_NoneStruct");
    NEED(PyImport_ImportModule, "PyImport_ImportModule");
    NEED(PyObject_GetAttrString, "PyObject_GetAttrString");
    NEED(PyObject_HasAttrString, "PyObject_HasAttrString");
    NEED(PyObject_Call, "PyObject_Call");
    NEED(PyObject_Str, "PyObject_Str");
    NEED(PyObject_IsTrue, "PyObject_IsTrue");
    NEED(PyTuple_New, "PyTuple_New");
    NEED(PyTuple_SetItem, "PyTuple_SetItem");
    NEED(PyTuple_GetItem, "PyTuple_GetItem");
    NEED(PyTuple_Size, "PyTuple_Size");
    NEED(PyList_Size, "PyList_Size");
    NEED(PyList_GetItem, "PyList_GetItem");
    NEED(PyList_Insert, "PyList_Insert");
    NEED(PyList_SetSlice, "PyList_SetSlice");
    NEED(PySequence_Contains, "PySequence_Contains");
    NEED(PyDict_New, "PyDict_New");
    NEED(PyDict_SetItemString, "PyDict_SetItemString");
    NEED(PyDict_SetItem, "PyDict_SetItem");
    NEED(PyDict_GetItemWithError, "PyDict_GetItemWithError");
    NEED(PyDict_Keys, "PyDict_Keys");
    NEED(PyUnicode_FromString, "PyUnicode_FromString");
    NEED(PyUnicode_AsUTF8, "PyUnicode_AsUTF8");
    NEED(PyUnicode_Join, "PyUnicode_Join");
    NEED(PyFloat_FromDouble, "PyFloat_FromDouble");
    NEED(PyFloat_AsDouble, "PyFloat_AsDouble");
    NEED(PyLong_FromLong, "PyLong_FromLong");
    NEED(PyLong_FromUnsignedLong, "PyLong_FromUnsignedLong");
    NEED(PyLong_FromVoidPtr, "PyLong_FromVoidPtr");
    NEED(PyLong_AsLong, "PyLong_AsLong");
    NEED(PyBool_FromLong, "PyBool_FromLong");
    NEED(PyBytes_FromStringAndSize, "PyBytes_FromStringAndSize");
    NEED(PyBytes_AsStringAndSize, "PyBytes_AsStringAndSize");
    NEED(PyErr_Occurred, "PyErr_Occurred");
    NEED(PyObject_Type, "PyObject_Type");
    NEED(TupleType, "PyTuple_Type");
    NEED(ListType, "PyList_Type");
    NEED(PyErr_Fetch, "PyErr_Fetch");
    NEED(PyErr_NormalizeException, "PyErr_NormalizeException");
    NEED(PyErr_Clear, "PyErr_Clear");
#undef NEED
    /* An exported function from 3.11 on (a static inline in 3.10): the call without an argument
     * tuple. Where it is missing, call_python builds the tuple. */
    *(void **)(&py.PyObject_Vectorcall) = hydroarm_python_symbol("PyObject_Vectorcall");
    py.ready = 1;
    return 0;
}

static void decref(PyObject *o)
{
    if (o != NULL) py.Py_DecRef(o);
}

/* callable(*args): a new reference, or NULL with a Python exception set. */
static PyObject *call_python(PyObject *callable, PyObject *const *args, size_t nargs)
{
    PyObject *tuple, *result;
    size_t i;
    if (py.PyObject_Vectorcall != NULL) return py.PyObject_Vectorcall(callable, args, nargs, NULL);
    tuple = py.PyTuple_New((Py_ssize_t)nargs);
    if (tuple == NULL) return NULL;
    for (i = 0; i < nargs; ++i) {
        py.Py_IncRef(args[i]);
        py.PyTuple_SetItem(tuple, (Py_ssize_t)i, args[i]);
    }
    result = py.PyObject_Call(callable, tuple, NULL);
    decref(tuple);
    return result;
}

/* ------------------------------------------------------------------------------------------ */
/* Per-instance state                                                                         */
/* ------------------------------------------------------------------------------------------ */
/* The Python methods the layer calls: our protocol's name first, then pythonfmu's. */
enum {
    M_SETUP_EXPERIMENT, M_ENTER_INITIALIZATION, M_EXIT_INITIALIZATION, M_DO_STEP, M_TERMINATE,
    M_GET_REAL, M_GET_INTEGER, M_GET_BOOLEAN, M_GET_STRING,
    M_SET_REAL, M_SET_INTEGER, M_SET_BOOLEAN, M_SET_STRING,
    M_GET_STATE, M_SET_STATE, M_STATE_TO_BYTES, M_STATE_FROM_BYTES,
    M_COUNT
};
typedef enum { RESULT_STATUS, RESULT_STEP, RESULT_VALUE } ResultKind;
static const struct {
    const char *protocol;  /* returns a status (RESULT_STATUS/STEP) or a value */
    const char *pythonfmu; /* returns None, a bool (do_step) or a value */
    ResultKind kind;
} METHODS[M_COUNT] = {
    {"fmi2_setup_experiment", "setup_experiment", RESULT_STATUS},
    {"fmi2_enter_initialization_mode", "enter_initialization_mode", RESULT_STATUS},
    {"fmi2_exit_initialization_mode", "exit_initialization_mode", RESULT_STATUS},
    {"fmi2_do_step", "do_step", RESULT_STEP},
    {"fmi2_terminate", "terminate", RESULT_STATUS},
    {"fmi2_get_real", "get_real", RESULT_VALUE}, /* fmi2_real_reader first: see real_callable */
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

/* Value-reference arrays seen before, as Python tuples: a master asks for the same few sets of
 * variables at every step, and the slave side keys its per-set plan on the tuple. */
#define VR_CACHE_SIZE 8
typedef struct {
    size_t n;
    LayerValueReference *vrs;
    PyObject *tuple;
    PyObject *reader; /* from the slave's fmi2_real_reader(tuple): () -> values, or NULL */
    PyObject *writer; /* from the slave's fmi2_real_writer(tuple): (values) -> status or a plan, or NULL */
    int writer_is_plan; /* -1 not yet known, else whether writer is a (store, names, fallback, changed) plan */
    int reader_is_plan; /* -1 not yet known, else whether reader is a (store, names) plan */
} VrTuple;

#define INSTANCE_MAGIC 0x4c594532u /* "LYE2" */

/* The states of FMI 3.0's state machine (2.3, 4.2) that the layer tells apart, the same in FMI
 * 2.0 (4.2.4): a call the state does not allow is fmi2Error/fmi3Error saying so. Only successful
 * calls move it (an instance stays usable after an error, module header), so after an error the
 * slave's own message says what is wrong (a doStep after a failed initialization). */
typedef enum {
    PHASE_INSTANTIATED,   /* instantiated or reset: setup and enter initialization */
    PHASE_INITIALIZATION, /* initialization mode: exit it */
    PHASE_STEPPING,       /* initialized (step mode): doStep, terminate */
    PHASE_TERMINATED      /* terminated: values, states, reset, free */
} Phase;
static const char *const PHASE_NAMES[] = {"instantiated (not yet initialized)", "in initialization mode",
                                          "initialized", "terminated"};

/* The FMU states of an instance: a table of slots, and handles that are numbers, not addresses.
 *
 * A handle the host holds is (instance serial, slot generation, slot index, tag) packed into a
 * pointer-sized word (state_handle). It points nowhere, so nothing is ever read through it: a
 * handle is decoded and compared with its slot's generation, and freeing a state bumps that
 * generation, so every copy of a freed handle stays recognisable ("it was freed") for as long as
 * its instance lives, while a freed slot is reused for the next state. The memory is the table
 * alone: as many slots as the most states live at once (at most MAX_LIVE_STATES), whatever the
 * number of states freed. The tag's low bits (0b101) make every handle misaligned for a pointer
 * variable, so a handle given where the address of the host's state variable belongs is told
 * from such an address by its value, without reading it (layer_get_state, layer_free_state).
 * Limits: the generation wraps after 2^24 frees of one slot, the serial after 2^24 instances;
 * only then could a stale handle pass for a live one. */
#define STATE_TAG_BITS 3
#define STATE_TAG 0x5u
#define STATE_SLOT_BITS 13
#define STATE_GENERATION_BITS 24
#define STATE_SERIAL_BITS 24
#define MAX_LIVE_STATES (1u << STATE_SLOT_BITS)
#define NO_FREE_SLOT UINT32_MAX
_Static_assert(sizeof(void *) == 8 && sizeof(uintptr_t) == 8 && _Alignof(void *) >= (1 << STATE_TAG_BITS),
               "state handles pack 64 bits, with tag bits no pointer variable's address has");
_Static_assert(STATE_TAG_BITS + STATE_SLOT_BITS + STATE_GENERATION_BITS + STATE_SERIAL_BITS == 64, "64-bit handles");

/* One slot of the table: a live FMU state (the slave's state object and the layer's time at
 * fmi2GetFMUstate / fmi3GetFMUState) or a free slot. */
typedef struct {
    PyObject *state;      /* NULL: the slot is free */
    PyObject *serialized; /* bytes, from the first SerializedFMUstateSize / SerializeFMUstate */
    double time;          /* the layer's current time when the state was taken (s) */
    int phase;            /* and its Phase: setting the state restores both */
    uint32_t generation;  /* bumped when the state is freed: its old handles no longer match */
    uint32_t next_free;   /* the next free slot, while this one is free */
} LayerState;

typedef struct Instance {
    unsigned magic;
    LayerHostLogger logger; /* the entry file's wrapper of the host's logger */
    void *host;             /* its data: the host's callbacks (owned, freed with free()) */
    char *instance_name;
    char *resources;  /* file system path of resources/ */
    int visible;
    /* logging (SetDebugLogging): messages below LAYER_ERROR pass only if on and allowed */
    int logging_on;
    int all_categories;
    size_t n_categories;
    char **categories;
    /* the Python side */
    PyObject *cls;
    PyObject *slave;
    PyObject *log_queue;
    PyObject *methods[M_COUNT];
    int uses_protocol[M_COUNT];
    PyObject *real_reader_factory; /* the slave's fmi2_real_reader, or NULL */
    PyObject *real_writer_factory; /* the slave's fmi2_real_writer, or NULL */
    VrTuple vr_cache[VR_CACHE_SIZE];
    unsigned vr_cache_next;
    /* strings handed out by the last get of strings, valid until the next call of it */
    char **strings;
    size_t n_strings;
    /* where the instance is in the standard's state machine (Phase), and the experiment */
    int phase;
    int stop_time_defined;
    double stop_time;
    /* status queries */
    double last_successful_time;
    LayerStatus last_step_status;
    int terminated;
    char *unusable; /* why every call fails (a failed reset), or NULL */
    /* FMI 3.0's independent variable, served here (LayerInstantiation.independent_variable_file) */
    int serves_time;
    LayerValueReference time_vr;
    char time_name[64];
    /* the FMU states (see LayerState): slots [0, n_slots) in use or free, free ones chained */
    uint32_t serial; /* this instance's number in the process, in its state handles */
    LayerState *slots;
    uint32_t n_slots, slots_capacity, first_free;
} Instance;

/* ------------------------------------------------------------------------------------------ */
/* Logging                                                                                    */
/* ------------------------------------------------------------------------------------------ */
static void host_log(const Instance *s, LayerStatus status, const char *category, const char *message)
{
    s->logger(s->host, s->instance_name, status, category != NULL ? category : "", message != NULL ? message : "");
}

static const char *status_category(LayerStatus status)
{
    switch (status) {
    case LAYER_WARNING: return "logStatusWarning";
    case LAYER_DISCARD: return "logStatusDiscard";
    case LAYER_ERROR: return "logStatusError";
    case LAYER_FATAL: return "logStatusFatal";
    default: return "logAll";
    }
}

static int category_allowed(const Instance *s, const char *category)
{
    size_t i;
    if (s->all_categories || s->n_categories == 0) return 1;
    if (category == NULL) return 0;
    for (i = 0; i < s->n_categories; ++i) {
        if (strcmp(s->categories[i], category) == 0) return 1;
    }
    return 0;
}

/* Errors always reach the host (a bad input must say which variable and value, whatever the
 * debug-logging settings); other messages follow fmi2SetDebugLogging / loggingOn. */
static void instance_log(const Instance *s, LayerStatus status, const char *category, const char *message)
{
    if (category == NULL || category[0] == '\0') category = status_category(status);
    if (status >= LAYER_ERROR || (s->logging_on && category_allowed(s, category))) {
        host_log(s, status, category, message);
    }
}

static void instance_logf(const Instance *s, LayerStatus status, const char *fmt, ...)
{
    char buf[4096];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    instance_log(s, status, NULL, buf);
}

/* Logs the pending Python exception (type, message and traceback) as an LAYER_ERROR message and
 * clears it. */
static void log_python_exception(const Instance *s, const char *function, const char *what)
{
    PyObject *type = NULL, *value = NULL, *tb = NULL;
    PyObject *module = NULL, *format = NULL, *lines = NULL, *sep = NULL, *text = NULL;
    const char *utf8 = NULL;
    char *buf;
    size_t size;

    if (py.PyErr_Occurred() == NULL) {
        instance_logf(s, LAYER_ERROR, "%s: %s failed without a Python exception", function, what);
        return;
    }
    py.PyErr_Fetch(&type, &value, &tb);
    py.PyErr_NormalizeException(&type, &value, &tb);
    module = py.PyImport_ImportModule("traceback");
    if (module != NULL) format = py.PyObject_GetAttrString(module, "format_exception");
    if (format != NULL) {
        PyObject *args[3];
        args[0] = type != NULL ? type : py.None;
        args[1] = value != NULL ? value : py.None;
        args[2] = tb != NULL ? tb : py.None;
        lines = call_python(format, args, 3);
    }
    if (lines != NULL) sep = py.PyUnicode_FromString("");
    if (sep != NULL) text = py.PyUnicode_Join(sep, lines);
    if (text == NULL && value != NULL) {
        py.PyErr_Clear();
        text = py.PyObject_Str(value);
    }
    if (text != NULL) utf8 = py.PyUnicode_AsUTF8(text);
    if (utf8 == NULL) utf8 = "(the exception cannot be shown)";
    py.PyErr_Clear();
    size = strlen(function) + strlen(what) + strlen(utf8) + 32;
    buf = malloc(size);
    if (buf != NULL) {
        snprintf(buf, size, "%s: %s raised %s", function, what, utf8);
        /* the traceback ends with a newline: drop it */
        while (size > 0 && strlen(buf) > 0 && buf[strlen(buf) - 1] == '\n') buf[strlen(buf) - 1] = '\0';
        instance_log(s, LAYER_ERROR, "logStatusError", buf);
        free(buf);
    } else {
        instance_log(s, LAYER_ERROR, "logStatusError", utf8);
    }
    decref(text);
    decref(sep);
    decref(lines);
    decref(format);
    decref(module);
    decref(type);
    decref(value);
    decref(tb);
}

/* Forwards the messages the slave queued (pythonfmu's LogMsg: status, category, msg) and empties
 * the queue; returns the worst status among them. */
static LayerStatus drain_log_queue(Instance *s)
{
    Py_ssize_t n, i;
    LayerStatus worst = LAYER_OK;
    if (s->log_queue == NULL) return LAYER_OK;
    n = py.PyList_Size(s->log_queue);
    if (n <= 0) {
        if (n < 0) py.PyErr_Clear();
        return LAYER_OK;
    }
    for (i = 0; i < n; ++i) {
        PyObject *item = py.PyList_GetItem(s->log_queue, i); /* borrowed */
        PyObject *status_obj = item ? py.PyObject_GetAttrString(item, "status") : NULL;
        PyObject *category_obj = item ? py.PyObject_GetAttrString(item, "category") : NULL;
        PyObject *msg_obj = item ? py.PyObject_GetAttrString(item, "msg") : NULL;
        PyObject *msg_str = msg_obj ? py.PyObject_Str(msg_obj) : NULL;
        long status = status_obj ? py.PyLong_AsLong(status_obj) : (long)LAYER_ERROR;
        const char *category = (category_obj != NULL && category_obj != py.None) ? py.PyUnicode_AsUTF8(category_obj) : NULL;
        const char *msg = msg_str ? py.PyUnicode_AsUTF8(msg_str) : NULL;
        if (py.PyErr_Occurred() != NULL) py.PyErr_Clear();
        if (status < LAYER_OK || status > LAYER_FATAL) status = LAYER_ERROR;
        if ((LayerStatus)status > worst) worst = (LayerStatus)status;
        instance_log(s, (LayerStatus)status, category, msg != NULL ? msg : "(a log message that cannot be shown)");
        decref(msg_str);
        decref(msg_obj);
        decref(category_obj);
        decref(status_obj);
    }
    if (py.PyList_SetSlice(s->log_queue, 0, n, NULL) != 0) py.PyErr_Clear();
    return worst;
}

/* ------------------------------------------------------------------------------------------ */
/* Calls into the slave                                                                       */
/* ------------------------------------------------------------------------------------------ */
/* The status of a finished call of method m: what the protocol method returned, or pythonfmu's
 * convention plus the logged-error rule. result is consumed unless keep_result. */
static LayerStatus finish_result(Instance *s, int m, PyObject *result, const char *function, int protocol)
{
    LayerStatus logged = drain_log_queue(s);
    LayerStatus status = LAYER_OK;
    if (result == NULL) {
        log_python_exception(s, function, protocol ? METHODS[m].protocol : METHODS[m].pythonfmu);
        return LAYER_ERROR;
    }
    if (protocol && METHODS[m].kind != RESULT_VALUE) {
        long code = result == py.None ? 0 : py.PyLong_AsLong(result);
        if (code == -1 && py.PyErr_Occurred() != NULL) {
            py.PyErr_Clear();
            instance_logf(s, LAYER_ERROR, "%s: %s returned no status", function, METHODS[m].protocol);
            code = LAYER_ERROR;
        } else if (code < LAYER_OK || code > LAYER_ERROR) {
            /* LAYER_FATAL is the layer's to say (a broken interpreter), not a slave's */
            instance_logf(s, LAYER_ERROR, "%s: %s returned status %ld (expected 0..3)", function, METHODS[m].protocol, code);
            code = LAYER_ERROR;
        }
        status = (LayerStatus)code;
    } else {
        if (METHODS[m].kind == RESULT_STEP) {
            int ok = py.PyObject_IsTrue(result);
            if (ok < 0) py.PyErr_Clear();
            if (ok <= 0) status = LAYER_DISCARD;
        }
        if (logged >= LAYER_ERROR) status = LAYER_ERROR;
    }
    decref(result);
    return status;
}

static LayerStatus finish_call(Instance *s, int m, PyObject *result, const char *function)
{
    return finish_result(s, m, result, function, s->uses_protocol[m]);
}

static void clear_vr_entry_callables(VrTuple *c)
{
    decref(c->reader);
    decref(c->writer);
    c->reader = c->writer = NULL;
    c->writer_is_plan = -1;
    c->reader_is_plan = -1;
}

/* The cache entry of these value references (see VrTuple), made if new; NULL on failure. */
static VrTuple *vr_entry(Instance *s, const LayerValueReference vr[], size_t nvr)
{
    unsigned i;
    VrTuple *slot;
    PyObject *tuple;
    for (i = 0; i < VR_CACHE_SIZE; ++i) {
        VrTuple *c = &s->vr_cache[i];
        if (c->tuple != NULL && c->n == nvr && (nvr == 0 || memcmp(c->vrs, vr, nvr * sizeof *vr) == 0)) return c;
    }
    tuple = py.PyTuple_New((Py_ssize_t)nvr);
    if (tuple == NULL) return NULL;
    for (i = 0; i < nvr; ++i) {
        PyObject *item = py.PyLong_FromUnsignedLong(vr[i]);
        if (item == NULL || py.PyTuple_SetItem(tuple, (Py_ssize_t)i, item) != 0) {
            decref(tuple);
            return NULL;
        }
    }
    slot = &s->vr_cache[s->vr_cache_next];
    s->vr_cache_next = (s->vr_cache_next + 1) % VR_CACHE_SIZE;
    clear_vr_entry_callables(slot);
    decref(slot->tuple);
    free(slot->vrs);
    slot->vrs = malloc(nvr > 0 ? nvr * sizeof *vr : 1);
    if (slot->vrs == NULL) {
        slot->tuple = NULL;
        decref(tuple);
        return NULL;
    }
    if (nvr > 0) memcpy(slot->vrs, vr, nvr * sizeof *vr);
    slot->n = nvr;
    slot->tuple = tuple;
    return slot;
}

static void clear_methods(Instance *s)
{
    int m;
    unsigned i;
    for (m = 0; m < M_COUNT; ++m) {
        decref(s->methods[m]);
        s->methods[m] = NULL;
    }
    /* readers and writers belong to the slave object they were made by */
    for (i = 0; i < VR_CACHE_SIZE; ++i) clear_vr_entry_callables(&s->vr_cache[i]);
    decref(s->real_reader_factory);
    decref(s->real_writer_factory);
    s->real_reader_factory = s->real_writer_factory = NULL;
    decref(s->log_queue);
    s->log_queue = NULL;
}

/* Bound methods of a new slave object, looked up once. 0, or -1 with a Python exception. */
static int bind_methods(Instance *s)
{
    int m;
    for (m = 0; m < M_COUNT; ++m) {
        const char *name = METHODS[m].protocol;
        s->uses_protocol[m] = py.PyObject_HasAttrString(s->slave, name);
        if (!s->uses_protocol[m]) name = METHODS[m].pythonfmu;
        s->methods[m] = py.PyObject_GetAttrString(s->slave, name);
        if (s->methods[m] == NULL) return -1;
    }
    if (py.PyObject_HasAttrString(s->slave, "fmi2_real_reader")) {
        s->real_reader_factory = py.PyObject_GetAttrString(s->slave, "fmi2_real_reader");
        if (s->real_reader_factory == NULL) return -1;
    }
    if (py.PyObject_HasAttrString(s->slave, "fmi2_real_writer")) {
        s->real_writer_factory = py.PyObject_GetAttrString(s->slave, "fmi2_real_writer");
        if (s->real_writer_factory == NULL) return -1;
    }
    s->log_queue = py.PyObject_GetAttrString(s->slave, "log_queue");
    if (s->log_queue == NULL) return -1;
    return 0;
}

/* The reader (writer) of these value references, made once by the slave's factory: a callable
 * the layer then calls with no Python-side lookup at all. Borrowed; NULL with an exception. */
static PyObject *real_callable(Instance *s, VrTuple *entry, int writer)
{
    PyObject **slot = writer ? &entry->writer : &entry->reader;
    if (*slot == NULL) *slot = call_python(writer ? s->real_writer_factory : s->real_reader_factory, &entry->tuple, 1);
    return *slot;
}

/* A new slave object (pythonfmu's keyword arguments); 0, or -1 with a Python exception. */
static PyObject *construct_slave(Instance *s)
{
    PyObject *args = NULL, *kwargs = NULL, *value, *slave = NULL;
    int failed = 0;
    args = py.PyTuple_New(0);
    kwargs = py.PyDict_New();
    if (args == NULL || kwargs == NULL) goto done;
#define SET(key, expr)                                                                \
    value = (expr);                                                                   \
    if (value == NULL || py.PyDict_SetItemString(kwargs, key, value) != 0) failed = 1; \
    decref(value);
    SET("instance_name", py.PyUnicode_FromString(s->instance_name));
    SET("resources", py.PyUnicode_FromString(s->resources));
    SET("visible", py.PyBool_FromLong(s->visible));
    SET("logger", py.PyLong_FromVoidPtr(s)); /* pythonfmu passes its logger's address; unused */
#undef SET
    if (!failed) slave = py.PyObject_Call(s->cls, args, kwargs);
done:
    decref(args);
    decref(kwargs);
    return slave;
}


/* ------------------------------------------------------------------------------------------ */
/* Entry and exit of every FMI call                                                           */
/* ------------------------------------------------------------------------------------------ */
static Instance *as_instance(void *c)
{
    Instance *s = (Instance *)c;
    return (s != NULL && s->magic == INSTANCE_MAGIC) ? s : NULL;
}

int layer_is_instance(void *c) { return as_instance(c) != NULL; }

/* Takes the GIL; returns from the calling function with the status to give (logged) if the
 * call may not go on. */
#define ENTER(c, function, allow_unusable)                                                         \
    Instance *s = as_instance(c);                                                                  \
    PyGILState_STATE gil;                                                                          \
    LayerStatus status = LAYER_OK;                                                                 \
    if (s == NULL) return LAYER_ERROR;                                                             \
    if (!py.Py_IsInitialized()) {                                                                  \
        char fatal_[512];                                                                          \
        snprintf(fatal_, sizeof fatal_, "%s: the Python interpreter of this process is no longer running", function); \
        host_log(s, LAYER_FATAL, "logStatusFatal", fatal_);                                        \
        return LAYER_FATAL;                                                                        \
    }                                                                                              \
    if (!(allow_unusable) && s->unusable != NULL) {                                                \
        instance_logf(s, LAYER_ERROR, "%s refused: %s", function, s->unusable);                   \
        return LAYER_ERROR;                                                                        \
    }                                                                                              \
    gil = py.PyGILState_Ensure()

#define LEAVE()                 \
    do {                        \
        py.PyGILState_Release(gil); \
        return status;          \
    } while (0)

/* The FMI functions that hand arrays over must get them (nvr > 0). */
#define CHECK_ARRAYS(function, ...)                                                            \
    if (nvr > 0 && !(__VA_ARGS__)) {                                                           \
        instance_logf(s, LAYER_ERROR, "%s: NULL array for %zu value references", function, nvr); \
        status = LAYER_ERROR;                                                                    \
        LEAVE();                                                                               \
    }

void layer_logf(void *c, LayerStatus status, const char *fmt, ...)
{
    Instance *s = as_instance(c);
    char buf[4096];
    va_list ap;
    if (s == NULL) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    instance_log(s, status, NULL, buf);
}

/* ------------------------------------------------------------------------------------------ */
/* Instances                                                                                  */
/* ------------------------------------------------------------------------------------------ */

/* "file:///a%20b/resources/" -> "/a b/resources"; NULL if it is not a local file URI or path.
 * A plain path is percent-decoded too unless is_path (FMI 3.0 gives a path, FMI 2.0 a URI). */
static char *resource_path(const char *uri, int is_path)
{
    const char *p = uri;
    char *out, *o;
    int decode = 1;
    if (uri == NULL) return NULL;
    if (strncmp(p, "file://localhost/", 17) == 0) p += 16;
    else if (strncmp(p, "file:///", 8) == 0) p += 7;
    else if (strncmp(p, "file:/", 6) == 0) p += 5;
    else decode = !is_path; /* a plain path (checked below) */
#ifdef _WIN32
    /* file:///C:/dir -> C:/dir; a plain C:\dir or C:/dir is a path already */
    if (p[0] == '/' && p[1] != '\0' && p[2] == ':') ++p;
    else if (!(p[0] != '\0' && p[1] == ':') && p[0] != '/' && p[0] != '\\') return NULL;
#else
    if (p[0] != '/') return NULL;
#endif
    out = malloc(strlen(p) + 1);
    if (out == NULL) return NULL;
    for (o = out; *p; ++p) {
        unsigned hex;
        if (decode && p[0] == '%' && p[1] && p[2] && sscanf(p + 1, "%2x", &hex) == 1) {
            *o++ = (char)hex;
            p += 2;
        } else {
            *o++ = *p;
        }
    }
    *o = '\0';
    while (o > out + 1 && o[-1] == '/') *--o = '\0';
    return out;
}

/* This library's model identifier: its file name without ".so" (".dll"). */
static int model_identifier(char *out, size_t size)
{
    const char *base, *dot;
#ifdef _WIN32
    /* PIN: the DLL stays loaded after FreeLibrary, as -z nodelete does on Linux (header). */
    HMODULE self = NULL;
    char file_name[MAX_PATH];
    const char *p;
    if (!GetModuleHandleExA(GET_MODULE_HANDLE_EX_FLAG_FROM_ADDRESS | GET_MODULE_HANDLE_EX_FLAG_PIN,
                            (LPCSTR)(void *)&model_identifier, &self) ||
        GetModuleFileNameA(self, file_name, sizeof file_name) == 0)
        return -1;
    for (base = p = file_name; *p; ++p)
        if (*p == '\\' || *p == '/') base = p + 1;
    dot = strrchr(base, '.');
#else
    Dl_info info;
    memset(&info, 0, sizeof info);
    if (dladdr((const void *)&model_identifier, &info) == 0 || info.dli_fname == NULL) return -1;
    base = strrchr(info.dli_fname, '/');
    base = base ? base + 1 : info.dli_fname;
    dot = strstr(base, ".so");
#endif
    if (dot == NULL) dot = base + strlen(base);
    if ((size_t)(dot - base) + 1 > size) return -1;
    memcpy(out, base, (size_t)(dot - base));
    out[dot - base] = '\0';
    return 0;
}

/* The first line of resources/slavemodule.txt, trimmed. */
static int slave_module_name(const char *resources, char *out, size_t size)
{
    char path[PATH_MAX];
    FILE *f;
    size_t n;
    snprintf(path, sizeof path, "%s/slavemodule.txt", resources);
    f = fopen(path, "r");
    if (f == NULL) return -1;
    if (fgets(out, (int)size, f) == NULL) out[0] = '\0';
    fclose(f);
    n = strlen(out);
    while (n > 0 && (out[n - 1] == '\n' || out[n - 1] == '\r' || out[n - 1] == ' ')) out[--n] = '\0';
    return n > 0 ? 0 : -1;
}

static void free_strings(Instance *s)
{
    size_t i;
    for (i = 0; i < s->n_strings; ++i) free(s->strings[i]);
    free(s->strings);
    s->strings = NULL;
    s->n_strings = 0;
}

static void free_categories(Instance *s)
{
    size_t i;
    for (i = 0; i < s->n_categories; ++i) free(s->categories[i]);
    free(s->categories);
    s->categories = NULL;
    s->n_categories = 0;
}

static void free_instance_memory(Instance *s)
{
    s->magic = 0;
    free_strings(s);
    free_categories(s);
    free(s->instance_name);
    free(s->resources);
    free(s->unusable);
    free(s->slots);
    free(s->host);
    free(s);
}

/* The independent variable named by resources/<file>: "<valueReference> <name>". 0, or -1. */
static int read_independent_variable(Instance *s, const char *file)
{
    char path[PATH_MAX];
    unsigned vr;
    int ok;
    FILE *f;
    snprintf(path, sizeof path, "%s/%s", s->resources, file);
    f = fopen(path, "r");
    if (f == NULL) return -1;
    ok = fscanf(f, "%u %63s", &vr, s->time_name) == 2;
    fclose(f);
    if (!ok) return -1;
    s->time_vr = vr;
    s->serves_time = 1;
    return 0;
}

/* Imports the slave module and finds the class; 0, or -1 after logging why. */
static int load_slave_class(Instance *s, const char *function)
{
    char module_name[512], class_name[512];
    PyObject *sys = NULL, *path = NULL, *entry = NULL, *module = NULL;
    int rc = -1, present;

    if (model_identifier(class_name, sizeof class_name) != 0) {
        instance_logf(s, LAYER_ERROR, "%s: cannot find the file name of this library (dladdr)", function);
        return -1;
    }
    if (slave_module_name(s->resources, module_name, sizeof module_name) != 0) {
        instance_logf(s, LAYER_ERROR, "%s: cannot read the slave module's name from %s/slavemodule.txt", function, s->resources);
        return -1;
    }
    sys = py.PyImport_ImportModule("sys");
    if (sys != NULL) path = py.PyObject_GetAttrString(sys, "path");
    if (path != NULL) entry = py.PyUnicode_FromString(s->resources);
    if (entry == NULL) {
        log_python_exception(s, function, "sys.path");
        goto done;
    }
    present = py.PySequence_Contains(path, entry);
    if (present == 0 && py.PyList_Insert(path, 0, entry) != 0) present = -1;
    if (present < 0) {
        log_python_exception(s, function, "sys.path.insert");
        goto done;
    }
    module = py.PyImport_ImportModule(module_name);
    if (module == NULL) {
        char what[600];
        snprintf(what, sizeof what, "import %s", module_name);
        log_python_exception(s, function, what);
        goto done;
    }
    s->cls = py.PyObject_GetAttrString(module, class_name);
    if (s->cls == NULL) {
        py.PyErr_Clear();
        instance_logf(s, LAYER_ERROR, "%s: module %s (%s) has no class %s (the model identifier)", function,
                      module_name, s->resources, class_name);
        goto done;
    }
    rc = 0;
done:
    decref(module);
    decref(entry);
    decref(path);
    decref(sys);
    return rc;
}


void *layer_instantiate(const LayerInstantiation *args)
{
    char message[8192];
    Instance *s;
    PyGILState_STATE gil;
    int ok;
    const char *function = args->function;

    s = calloc(1, sizeof *s);
    if (s == NULL) {
        args->logger(args->host, args->instance_name, LAYER_ERROR, "logStatusError", "out of memory");
        free(args->host);
        return NULL;
    }
    s->magic = INSTANCE_MAGIC;
    {
        static uint32_t instances_made; /* in the handles of each instance's states */
        s->serial = __atomic_add_fetch(&instances_made, 1, __ATOMIC_RELAXED) & ((1u << STATE_SERIAL_BITS) - 1);
    }
    s->first_free = NO_FREE_SLOT;
    s->logger = args->logger;
    s->host = args->host;
    s->instance_name = strdup(args->instance_name != NULL ? args->instance_name : "");
    s->resources = resource_path(args->resource_location, args->resource_location_is_path);
    s->visible = args->visible ? 1 : 0;
    s->logging_on = args->logging_on ? 1 : 0;
    s->last_step_status = LAYER_OK;
    if (s->instance_name == NULL) {
        args->logger(args->host, args->instance_name, LAYER_ERROR, "logStatusError", "out of memory");
        free_instance_memory(s);
        return NULL;
    }
    if (s->resources == NULL) {
        const char *where = args->resource_location;
        instance_logf(s, LAYER_ERROR, "%s: %s %s%s%s is not a local file %s", function, args->resource_argument,
                      where ? "'" : "", where ? where : "NULL", where ? "'" : "",
                      args->resource_location_is_path ? "path" : "URI");
        free_instance_memory(s);
        return NULL;
    }
    if (args->independent_variable_file != NULL && read_independent_variable(s, args->independent_variable_file) != 0) {
        instance_logf(s, LAYER_ERROR, "%s: cannot read the independent variable (\"<valueReference> <name>\") from "
                      "%s/%s", function, s->resources, args->independent_variable_file);
        free_instance_memory(s);
        return NULL;
    }
    message[0] = '\0';
    if (hydroarm_python_ensure(message, sizeof message) != 0 || resolve_python_api(message, sizeof message) != 0) {
        instance_logf(s, LAYER_ERROR, "%s: %s", function, message);
        free_instance_memory(s);
        return NULL;
    }
    gil = py.PyGILState_Ensure();
    ok = load_slave_class(s, function) == 0;
    if (ok) {
        s->slave = construct_slave(s);
        if (s->slave == NULL) {
            log_python_exception(s, function, "the slave's constructor");
            ok = 0;
        }
    }
    if (ok && bind_methods(s) != 0) {
        log_python_exception(s, function, "looking up the slave's methods");
        ok = 0;
    }
    /* a constructor that logged an error has refused the instance */
    if (ok && drain_log_queue(s) >= LAYER_ERROR) ok = 0;
    if (!ok) {
        clear_methods(s);
        decref(s->slave);
        decref(s->cls);
        py.PyGILState_Release(gil);
        free_instance_memory(s);
        return NULL;
    }
    py.PyGILState_Release(gil);
    return s;
}


void layer_free_instance(void *c)
{
    Instance *s = as_instance(c);
    unsigned i;
    size_t k;
    if (s == NULL) return;
    if (py.Py_IsInitialized()) {
        PyGILState_STATE gil = py.PyGILState_Ensure();
        drain_log_queue(s);
        clear_methods(s);
        decref(s->slave);
        decref(s->cls);
        for (i = 0; i < VR_CACHE_SIZE; ++i) decref(s->vr_cache[i].tuple); /* readers: clear_methods */
        /* the states the host did not free die with their instance (their slots: free_instance_memory) */
        for (k = 0; k < s->n_slots; ++k) {
            decref(s->slots[k].state);
            decref(s->slots[k].serialized);
        }
        py.PyGILState_Release(gil);
    } /* else their Python objects went with Python */
    for (i = 0; i < VR_CACHE_SIZE; ++i) free(s->vr_cache[i].vrs);
    free_instance_memory(s);
}

LayerStatus layer_set_debug_logging(void *c, const char *function, int loggingOn, size_t nCategories,
                                    const char *const categories[])
{
    size_t i, k;
    PyObject *known = NULL, *keys = NULL;
    ENTER(c, function, 1);
    free_categories(s);
    s->logging_on = loggingOn ? 1 : 0;
    s->all_categories = nCategories == 0;
    if (nCategories > 0 && categories == NULL) {
        instance_logf(s, LAYER_ERROR, "%s: NULL categories array for %zu categories", function, nCategories);
        s->all_categories = 1;
        status = LAYER_ERROR;
        LEAVE();
    }
    /* the categories the slave declares (pythonfmu's log_categories, the modelDescription's) */
    known = py.PyObject_GetAttrString(s->slave, "log_categories");
    if (known != NULL) keys = py.PyDict_Keys(known);
    if (keys == NULL) py.PyErr_Clear();
    s->categories = calloc(nCategories > 0 ? nCategories : 1, sizeof *s->categories);
    for (i = 0; s->categories != NULL && i < nCategories; ++i) {
        int declared = keys == NULL; /* a slave without log_categories: take the host's word */
        const char *name = categories[i];
        if (name == NULL) continue;
        if (keys != NULL) {
            Py_ssize_t n = py.PyList_Size(keys);
            for (k = 0; k < (size_t)(n > 0 ? n : 0); ++k) {
                const char *key = py.PyUnicode_AsUTF8(py.PyList_GetItem(keys, (Py_ssize_t)k));
                if (key != NULL && strcmp(key, name) == 0) declared = 1;
            }
            if (py.PyErr_Occurred() != NULL) py.PyErr_Clear();
        }
        if (!declared) {
            instance_logf(s, LAYER_WARNING, "%s: unknown log category '%s' ignored", function, name);
            status = LAYER_WARNING;
            continue;
        }
        if (strcmp(name, "logAll") == 0) s->all_categories = 1;
        s->categories[s->n_categories] = strdup(name);
        if (s->categories[s->n_categories] != NULL) s->n_categories++;
    }
    /* only unknown categories: let nothing but errors through, as the host asked for a filter */
    if (nCategories > 0 && s->n_categories == 0 && !s->all_categories) s->logging_on = 0;
    decref(keys);
    decref(known);
    LEAVE();
}

/* 1 if the instance is in phase; else 0, logged as the standard's illegal call sequence. */
static int phase_allows(Instance *s, const char *function, Phase phase)
{
    if (s->phase == (int)phase) return 1;
    instance_logf(s, LAYER_ERROR, "%s is not allowed now: the instance is %s, and this call needs it %s%s", function,
                  PHASE_NAMES[s->phase], PHASE_NAMES[phase], s->phase == PHASE_TERMINATED ? " (reset it to run again)" : "");
    return 0;
}

#define REQUIRE_PHASE(function, phase) \
    if (!phase_allows(s, function, phase)) { \
        status = LAYER_ERROR;                 \
        LEAVE();                              \
    }

LayerStatus layer_setup_experiment(void *c, const char *function, int toleranceDefined, double tolerance,
                                   double startTime, int stopTimeDefined, double stopTime)
{
    PyObject *args[3];
    ENTER(c, function, 0);
    REQUIRE_PHASE(function, PHASE_INSTANTIATED);
    s->stop_time_defined = stopTimeDefined ? 1 : 0;
    s->stop_time = stopTime;
    args[0] = py.PyFloat_FromDouble(startTime);
    args[1] = stopTimeDefined ? py.PyFloat_FromDouble(stopTime) : (py.Py_IncRef(py.None), py.None);
    args[2] = toleranceDefined ? py.PyFloat_FromDouble(tolerance) : (py.Py_IncRef(py.None), py.None);
    if (args[0] == NULL || args[1] == NULL || args[2] == NULL) {
        log_python_exception(s, function, "building the arguments");
        status = LAYER_ERROR;
    } else {
        status = finish_call(s, M_SETUP_EXPERIMENT, call_python(s->methods[M_SETUP_EXPERIMENT], args, 3), function);
    }
    decref(args[0]);
    decref(args[1]);
    decref(args[2]);
    s->last_successful_time = startTime;
    LEAVE();
}

/* The slave's method m, allowed in phase `from`; a success moves the instance to `to` (a
 * terminate, even a failed one: FMI 3.0 2.3.1, an error in any state ends in Terminated). */
static LayerStatus call_no_args(void *c, int m, const char *function, Phase from, Phase to)
{
    ENTER(c, function, 0);
    REQUIRE_PHASE(function, from);
    status = finish_call(s, m, call_python(s->methods[m], NULL, 0), function);
    if (status <= LAYER_WARNING || to == PHASE_TERMINATED) s->phase = to;
    LEAVE();
}

LayerStatus layer_enter_initialization(void *c, const char *function)
{
    return call_no_args(c, M_ENTER_INITIALIZATION, function, PHASE_INSTANTIATED, PHASE_INITIALIZATION);
}

LayerStatus layer_exit_initialization(void *c, const char *function)
{
    return call_no_args(c, M_EXIT_INITIALIZATION, function, PHASE_INITIALIZATION, PHASE_STEPPING);
}

LayerStatus layer_terminate(void *c, const char *function)
{
    return call_no_args(c, M_TERMINATE, function, PHASE_STEPPING, PHASE_TERMINATED);
}

/* Why every call fails after a failed reset ("<function> failed (why); ..."). */
static void set_unusable(Instance *s, const char *function, const char *why)
{
    size_t size;
    if (s->unusable != NULL) return;
    size = strlen(function) + strlen(why) + 16;
    s->unusable = malloc(size);
    if (s->unusable != NULL) snprintf(s->unusable, size, "%s failed %s", function, why);
}

LayerStatus layer_reset(void *c, const char *function)
{
    PyObject *fresh;
    ENTER(c, function, 1);
    /* pythonfmu's reset: a new slave object from the class, with the same arguments */
    fresh = construct_slave(s);
    if (fresh == NULL) {
        log_python_exception(s, function, "the slave's constructor");
        set_unusable(s, function, "(the slave's constructor raised); reset again or free the instance");
        status = LAYER_ERROR;
        LEAVE();
    }
    drain_log_queue(s);
    clear_methods(s);
    decref(s->slave);
    s->slave = fresh;
    if (bind_methods(s) != 0) {
        log_python_exception(s, function, "looking up the slave's methods");
        set_unusable(s, function, "(the new slave has no FMI methods)");
        status = LAYER_ERROR;
        LEAVE();
    }
    drain_log_queue(s);
    free(s->unusable);
    s->unusable = NULL;
    s->last_successful_time = 0.0;
    s->last_step_status = LAYER_OK;
    s->terminated = 0;
    s->phase = PHASE_INSTANTIATED;
    s->stop_time_defined = 0;
    LEAVE();
}

/* Reference-FMUs' isClose (src/cosimulation.c): a step that ends this near stopTime ends on it.
 * (No fmax: the layer links no libm, and a C host need not have loaded it.) */
static int is_close(double a, double b)
{
    double d = a > b ? a - b : b - a, magnitude = a > -a ? a : -a, other = b > -b ? b : -b;
    if (other > magnitude) magnitude = other;
    return d <= 1e-5 || d <= 1e-5 * magnitude;
}

LayerStatus layer_do_step(void *c, const char *function, double currentCommunicationPoint,
                          double communicationStepSize)
{
    PyObject *args[2];
    double end = currentCommunicationPoint + communicationStepSize;
    ENTER(c, function, 0);
    /* before initialization the slave refuses the step itself, saying why (a failed one) */
    if (s->phase == PHASE_TERMINATED) REQUIRE_PHASE(function, PHASE_STEPPING);
    if (s->stop_time_defined && end > s->stop_time && !is_close(end, s->stop_time)) {
        /* FMI 3.0 2.3.2 (fmi3EnterInitializationMode), FMI 2.0 2.1.6: an error past stopTime */
        instance_logf(s, LAYER_ERROR, "%s: the step from t = %.17g s by %.17g s ends past stopTime = %.17g s", function,
                      currentCommunicationPoint, communicationStepSize, s->stop_time);
        status = LAYER_ERROR;
        LEAVE();
    }
    args[0] = py.PyFloat_FromDouble(currentCommunicationPoint);
    args[1] = py.PyFloat_FromDouble(communicationStepSize);
    if (args[0] == NULL || args[1] == NULL) {
        log_python_exception(s, function, "building the arguments");
        status = LAYER_ERROR;
    } else {
        status = finish_call(s, M_DO_STEP, call_python(s->methods[M_DO_STEP], args, 2), function);
    }
    decref(args[0]);
    decref(args[1]);
    s->last_step_status = status;
    if (status <= LAYER_WARNING) s->last_successful_time = end;
    if (status == LAYER_DISCARD) s->terminated = 1;
    LEAVE();
}

LayerStatus layer_step_info(void *c, double *last_successful_time, LayerStatus *last_step_status, int *terminated)
{
    Instance *s = as_instance(c);
    if (s == NULL) return LAYER_ERROR;
    if (last_successful_time != NULL) *last_successful_time = s->last_successful_time;
    if (last_step_status != NULL) *last_step_status = s->last_step_status;
    if (terminated != NULL) *terminated = s->terminated;
    return LAYER_OK;
}

/* ---- getters: the slave returns a sequence (list or tuple) of nvr values ---------------- */
typedef int (*ConvertItem)(Instance *s, PyObject *item, void *values, size_t i);

static int convert_real(Instance *s, PyObject *item, void *values, size_t i)
{
    (void)s;
    ((double *)values)[i] = py.PyFloat_AsDouble(item);
    return 0;
}

static int convert_integer(Instance *s, PyObject *item, void *values, size_t i)
{
    long v = py.PyLong_AsLong(item);
    (void)s;
    if (v < INT_MIN || v > INT_MAX) return -1;
    ((int *)values)[i] = (int)v;
    return 0;
}

static int convert_boolean(Instance *s, PyObject *item, void *values, size_t i)
{
    int v = py.PyObject_IsTrue(item);
    (void)s;
    ((int *)values)[i] = v > 0 ? 1 : 0;
    return v < 0 ? -1 : 0;
}

static int convert_boolean_byte(Instance *s, PyObject *item, void *values, size_t i)
{
    int v = py.PyObject_IsTrue(item);
    (void)s;
    ((bool *)values)[i] = v > 0;
    return v < 0 ? -1 : 0;
}

static int convert_string(Instance *s, PyObject *item, void *values, size_t i)
{
    const char *utf8 = py.PyUnicode_AsUTF8(item);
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
    PyObject *type = py.PyObject_Type(reader);
    decref(type);
    if (type != py.TupleType || py.PyTuple_Size(reader) != 2) return 0;
    if (py.PyTuple_Size(py.PyTuple_GetItem(reader, 1)) != (Py_ssize_t)nvr) {
        py.PyErr_Clear(); /* names not a tuple: the plan is called, and fails saying so */
        return 0;
    }
    return 1;
}

static LayerStatus read_by_plan(Instance *s, PyObject *plan, size_t nvr, double value[], const char *function)
{
    PyObject *store = py.PyTuple_GetItem(plan, 0), *names = py.PyTuple_GetItem(plan, 1);
    size_t i;
    for (i = 0; i < nvr; ++i) {
        PyObject *name = py.PyTuple_GetItem(names, (Py_ssize_t)i);
        PyObject *item = py.PyDict_GetItemWithError(store, name); /* borrowed */
        if (item != NULL) value[i] = py.PyFloat_AsDouble(item);
        if (item == NULL || py.PyErr_Occurred() != NULL) {
            if (py.PyErr_Occurred() != NULL) {
                log_python_exception(s, function, "reading a value");
            } else {
                const char *text = py.PyUnicode_AsUTF8(name);
                if (text == NULL) py.PyErr_Clear();
                instance_logf(s, LAYER_ERROR, "%s: the slave holds no value of %s (reference %zu of the call)", function,
                              text != NULL ? text : "?", i);
            }
            return LAYER_ERROR;
        }
    }
    return LAYER_OK;
}

static LayerStatus get_values(Instance *s, int m, const LayerValueReference vr[], size_t nvr, void *values,
                             ConvertItem convert, const char *function)
{
    VrTuple *entry = vr_entry(s, vr, nvr);
    PyObject *result, *reader = NULL, *type;
    Py_ssize_t n;
    int is_tuple = 1;
    size_t i;
    if (entry == NULL) {
        log_python_exception(s, function, "building the value references");
        return LAYER_ERROR;
    }
    if (m == M_GET_REAL && s->real_reader_factory != NULL) {
        reader = real_callable(s, entry, 0);
        if (reader == NULL) {
            drain_log_queue(s);
            log_python_exception(s, function, "fmi2_real_reader");
            return LAYER_ERROR;
        }
        if (entry->reader_is_plan < 0) entry->reader_is_plan = is_reader_plan(reader, nvr);
        if (entry->reader_is_plan) return read_by_plan(s, reader, nvr, (double *)values, function);
        result = call_python(reader, NULL, 0);
    } else {
        result = call_python(s->methods[m], &entry->tuple, 1);
    }
    drain_log_queue(s);
    if (result == NULL) {
        log_python_exception(s, function, reader != NULL ? "the real reader" : METHODS[m].pythonfmu);
        return LAYER_ERROR;
    }
    type = py.PyObject_Type(result);
    decref(type); /* only compared: the result keeps its type alive */
    if (type == py.TupleType) {
        n = py.PyTuple_Size(result);
    } else if (type == py.ListType) {
        is_tuple = 0;
        n = py.PyList_Size(result);
    } else if (nvr == 1 && convert == convert_real && reader != NULL) {
        /* a reader of one Real returns the number itself (fmi2_real_reader: no tuple per call) */
        ((double *)values)[0] = py.PyFloat_AsDouble(result);
        decref(result);
        if (py.PyErr_Occurred() != NULL) {
            log_python_exception(s, function, "converting a value");
            return LAYER_ERROR;
        }
        return LAYER_OK;
    } else {
        n = -1;
    }
    if (n < 0 || (size_t)n != nvr) {
        if (n < 0) py.PyErr_Clear();
        instance_logf(s, LAYER_ERROR, "%s: the slave returned %s%zd values for %zu value references", function,
                      n < 0 ? "not a list or tuple of " : "", n < 0 ? (Py_ssize_t)0 : n, nvr);
        decref(result);
        return LAYER_ERROR;
    }
    for (i = 0; i < nvr; ++i) {
        PyObject *item = is_tuple ? py.PyTuple_GetItem(result, (Py_ssize_t)i) : py.PyList_GetItem(result, (Py_ssize_t)i);
        if (item == NULL || convert(s, item, values, i) != 0 || py.PyErr_Occurred() != NULL) {
            if (py.PyErr_Occurred() != NULL) {
                log_python_exception(s, function, "converting a value");
            } else {
                instance_logf(s, LAYER_ERROR, "%s: value of reference %u out of range", function, vr[i]);
            }
            decref(result);
            return LAYER_ERROR;
        }
    }
    decref(result);
    return LAYER_OK;
}

/* ---- setters: the slave gets (value references, values) as two tuples ------------------- */
typedef PyObject *(*MakeItem)(const void *values, size_t i);

static PyObject *make_real(const void *values, size_t i) { return py.PyFloat_FromDouble(((const double *)values)[i]); }
static PyObject *make_integer(const void *values, size_t i) { return py.PyLong_FromLong(((const int *)values)[i]); }
static PyObject *make_boolean(const void *values, size_t i) { return py.PyBool_FromLong(((const int *)values)[i] != 0); }
static PyObject *make_boolean_byte(const void *values, size_t i) { return py.PyBool_FromLong(((const bool *)values)[i]); }
static PyObject *make_string(const void *values, size_t i)
{
    const char *v = ((const char *const *)values)[i];
    return v != NULL ? py.PyUnicode_FromString(v) : NULL;
}

/* A writer given as a plan (store, names, fallback, changed) (adapter.py, fmi2_real_writer):
 * finite values are stored here, store[names[i]] = value[i], then changed() is called if it is
 * not None; a set with a NaN or an infinity goes to fallback(values), which says why it is
 * rejected. No Python frame for the common case: about 0.4 us of a 0.8 us fmi2SetReal.
 * Returns 1 and sets *status if the plan handled the call, 0 if the values must go to fallback. */
static int store_by_plan(Instance *s, PyObject *plan, size_t nvr, const double value[], const char *function,
                         LayerStatus *status)
{
    PyObject *store = py.PyTuple_GetItem(plan, 0), *names = py.PyTuple_GetItem(plan, 1);
    PyObject *changed = py.PyTuple_GetItem(plan, 3), *result;
    size_t i;
    for (i = 0; i < nvr; ++i) {
        if (!isfinite(value[i])) return 0;
    }
    for (i = 0; i < nvr; ++i) {
        PyObject *item = py.PyFloat_FromDouble(value[i]);
        int failed = item == NULL || py.PyDict_SetItem(store, py.PyTuple_GetItem(names, (Py_ssize_t)i), item) != 0;
        decref(item);
        if (failed) {
            log_python_exception(s, function, "storing a value");
            *status = LAYER_ERROR;
            return 1;
        }
    }
    if (changed == py.None) {
        *status = LAYER_OK;
        return 1;
    }
    result = call_python(changed, NULL, 0);
    *status = drain_log_queue(s);
    if (result == NULL) {
        log_python_exception(s, function, "the writer's changed()");
        *status = LAYER_ERROR;
    }
    decref(result);
    return 1;
}

/* A writer plan is a 4-tuple whose names are as many as the value references (checked once,
 * where the plan is made: see real_callable). */
static int is_writer_plan(PyObject *writer, size_t nvr)
{
    PyObject *type = py.PyObject_Type(writer);
    decref(type);
    if (type != py.TupleType || py.PyTuple_Size(writer) != 4) return 0;
    if (py.PyTuple_Size(py.PyTuple_GetItem(writer, 1)) != (Py_ssize_t)nvr) {
        py.PyErr_Clear(); /* names not a tuple: the plan is called, and fails saying so */
        return 0;
    }
    return 1;
}

static LayerStatus set_values(Instance *s, int m, const LayerValueReference vr[], size_t nvr, const void *values,
                             MakeItem make, const char *function)
{
    PyObject *args[2], *writer = NULL;
    VrTuple *entry = vr_entry(s, vr, nvr);
    size_t i;
    LayerStatus status;
    if (entry == NULL) {
        log_python_exception(s, function, "building the value references");
        return LAYER_ERROR;
    }
    args[0] = entry->tuple;
    if (m == M_SET_REAL && s->real_writer_factory != NULL) {
        writer = real_callable(s, entry, 1);
        if (writer == NULL) {
            drain_log_queue(s);
            log_python_exception(s, function, "fmi2_real_writer");
            return LAYER_ERROR;
        }
        if (entry->writer_is_plan < 0) entry->writer_is_plan = is_writer_plan(writer, nvr);
        if (entry->writer_is_plan) {
            if (store_by_plan(s, writer, nvr, (const double *)values, function, &status)) return status;
            writer = py.PyTuple_GetItem(writer, 2); /* the fallback, for non-finite values */
        }
    }
    args[1] = py.PyTuple_New((Py_ssize_t)nvr);
    if (args[1] == NULL) {
        log_python_exception(s, function, "building the values");
        return LAYER_ERROR;
    }
    for (i = 0; i < nvr; ++i) {
        PyObject *item = make(values, i);
        if (item == NULL || py.PyTuple_SetItem(args[1], (Py_ssize_t)i, item) != 0) {
            if (py.PyErr_Occurred() != NULL) {
                log_python_exception(s, function, "building the values");
            } else {
                instance_logf(s, LAYER_ERROR, "%s: NULL string for value reference %u", function, vr[i]);
            }
            decref(args[1]);
            return LAYER_ERROR;
        }
    }
    if (writer != NULL) {
        status = finish_result(s, m, call_python(writer, &args[1], 1), function, 1);
    } else {
        status = finish_call(s, m, call_python(s->methods[m], args, 2), function);
    }
    decref(args[1]);
    return status;
}


static const struct {
    int get, set; /* METHODS */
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
        instance_logf(s, LAYER_ERROR, "%s: out of memory", function);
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
        free_strings(s);
        s->strings = calloc(nvr > 0 ? nvr : 1, sizeof *s->strings);
        if (s->strings == NULL) {
            instance_logf(s, LAYER_ERROR, "%s: out of memory", function);
            status = LAYER_ERROR;
            LEAVE();
        }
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
        instance_logf(s, LAYER_ERROR, "%s: %s (value reference %u) is the independent variable: it cannot be set "
                      "(%.17g rejected; nothing set)", function, s->time_name, vr[t], ((const double *)values)[t]);
        status = LAYER_ERROR;
        LEAVE();
    }
    status = set_values(s, VALUE_TYPES[type].set, vr, nvr, values, VALUE_TYPES[type].make, function);
    LEAVE();
}

/* ------------------------------------------------------------------------------------------ */
/* FMU states: a table of slots, handles that are numbers (see LayerState)                    */
/* ------------------------------------------------------------------------------------------ */
static LayerStateHandle state_handle(const Instance *s, uint32_t slot)
{
    uint64_t word = ((uint64_t)s->serial << (64 - STATE_SERIAL_BITS)) |
                    ((uint64_t)s->slots[slot].generation << (STATE_SLOT_BITS + STATE_TAG_BITS)) |
                    ((uint64_t)slot << STATE_TAG_BITS) | STATE_TAG;
    return (LayerStateHandle)(uintptr_t)word;
}

typedef enum {
    HANDLE_FOREIGN, /* not a handle of this instance: another instance's, or any other value */
    HANDLE_FREED,   /* a handle of this instance whose state was freed */
    HANDLE_LIVE
} HandleKind;

/* What handle is, from its value alone (it is never read through); *slot for HANDLE_LIVE. */
static HandleKind handle_kind(const Instance *s, const void *handle, uint32_t *slot)
{
    uint64_t word = (uint64_t)(uintptr_t)handle;
    uint32_t k = (uint32_t)(word >> STATE_TAG_BITS) & (MAX_LIVE_STATES - 1);
    uint32_t generation = (uint32_t)(word >> (STATE_SLOT_BITS + STATE_TAG_BITS)) & ((1u << STATE_GENERATION_BITS) - 1);
    if ((word & ((1u << STATE_TAG_BITS) - 1)) != STATE_TAG || (uint32_t)(word >> (64 - STATE_SERIAL_BITS)) != s->serial ||
        k >= s->n_slots)
        return HANDLE_FOREIGN;
    if (s->slots[k].state == NULL || s->slots[k].generation != generation) return HANDLE_FREED;
    if (slot != NULL) *slot = k;
    return HANDLE_LIVE;
}

/* Could p be the address of the host's FMU-state variable? Such a variable is pointer-aligned;
 * our handles, and other misaligned values, are not: those are never read through. */
static int may_be_state_variable(const void *p)
{
    return ((uintptr_t)p & ((1u << STATE_TAG_BITS) - 1)) == 0;
}

/* Logs why handle is no live state of this instance. */
static void log_not_live(const Instance *s, const char *function, const void *handle, HandleKind kind)
{
    if (kind == HANDLE_FREED) {
        instance_logf(s, LAYER_ERROR, "%s: %p is not an FMU state of this FMU instance any more: it was freed",
                      function, handle);
    } else {
        instance_logf(s, LAYER_ERROR,
                      "%s: %p is not an FMU state of this FMU instance (another instance's, or no state at all)",
                      function, handle);
    }
}

static LayerState *live_state(Instance *s, LayerStateHandle handle, const char *function)
{
    uint32_t k;
    HandleKind kind = handle_kind(s, handle, &k);
    if (kind != HANDLE_LIVE) {
        log_not_live(s, function, handle, kind);
        return NULL;
    }
    return &s->slots[k];
}

/* Frees the state of slot k: its old handles now say "freed" (the generation moves on). */
static void forget_state(Instance *s, uint32_t k)
{
    LayerState *st = &s->slots[k];
    decref(st->state);
    decref(st->serialized);
    st->state = st->serialized = NULL;
    st->generation = (st->generation + 1) & ((1u << STATE_GENERATION_BITS) - 1);
    st->next_free = s->first_free;
    s->first_free = k;
}

/* A free slot, the table grown if none is; NO_FREE_SLOT when MAX_LIVE_STATES are live or memory
 * is out (logged). */
static uint32_t take_free_slot(Instance *s, const char *function)
{
    uint32_t k;
    if (s->first_free == NO_FREE_SLOT) {
        if (s->n_slots == MAX_LIVE_STATES) {
            instance_logf(s, LAYER_ERROR, "%s: this FMU instance already holds %u live FMU states, its most; free "
                          "some first", function, MAX_LIVE_STATES);
            return NO_FREE_SLOT;
        }
        if (s->n_slots == s->slots_capacity) {
            uint32_t capacity = s->slots_capacity ? 2 * s->slots_capacity : 8;
            LayerState *grown = realloc(s->slots, capacity * sizeof *grown);
            if (grown == NULL) {
                instance_logf(s, LAYER_ERROR, "%s: out of memory", function);
                return NO_FREE_SLOT;
            }
            s->slots = grown;
            s->slots_capacity = capacity;
        }
        memset(&s->slots[s->n_slots], 0, sizeof *s->slots);
        s->slots[s->n_slots].next_free = NO_FREE_SLOT;
        s->first_free = s->n_slots++;
    }
    k = s->first_free;
    s->first_free = s->slots[k].next_free;
    return k;
}

/* *target = a new state holding object (consumed) taken at time in phase, or the live state already there
 * reused (FMI 2.0 and 3.0: a non-NULL *FMUstate is overwritten). target is read only when it may
 * be the address of the host's state variable (may_be_state_variable). */
static LayerStatus store_state(Instance *s, LayerStateHandle *target, PyObject *object, double time, int phase,
                               const char *function)
{
    LayerState *st;
    uint32_t k;
    HandleKind kind = handle_kind(s, target, NULL);
    if (!may_be_state_variable(target)) {
        if (kind == HANDLE_LIVE) { /* the host passed a state where the address of its state variable belongs */
            instance_logf(s, LAYER_ERROR, "%s: given the FMU state %p itself where the address of an FMU state "
                          "variable belongs (pass &state)", function, (void *)target);
        } else {
            instance_logf(s, LAYER_ERROR, "%s: %p is not the address of an FMU state variable (%s; pass &state)",
                          function, (void *)target, kind == HANDLE_FREED ? "a freed FMU state of this instance"
                                                                         : "misaligned for one");
        }
        decref(object);
        return LAYER_ERROR;
    }
    if (*target != NULL) {
        st = live_state(s, *target, function);
        if (st == NULL) {
            instance_logf(s, LAYER_ERROR, "%s: *FMUstate must be NULL or a live FMU state of this instance", function);
            decref(object);
            return LAYER_ERROR;
        }
    } else {
        k = take_free_slot(s, function);
        if (k == NO_FREE_SLOT) {
            decref(object);
            return LAYER_ERROR;
        }
        st = &s->slots[k];
        *target = state_handle(s, k);
    }
    decref(st->state);
    decref(st->serialized);
    st->state = object;
    st->serialized = NULL;
    st->time = time;
    st->phase = phase;
    return LAYER_OK;
}

LayerStatus layer_get_state(void *c, const char *function, LayerStateHandle *state)
{
    PyObject *object;
    ENTER(c, function, 0);
    if (state == NULL) {
        instance_logf(s, LAYER_ERROR, "%s: NULL FMUstate pointer", function);
        status = LAYER_ERROR;
        LEAVE();
    }
    object = call_python(s->methods[M_GET_STATE], NULL, 0);
    drain_log_queue(s);
    if (object == NULL) {
        log_python_exception(s, function, METHODS[M_GET_STATE].protocol);
        status = LAYER_ERROR;
        LEAVE();
    }
    status = store_state(s, state, object, s->last_successful_time, s->phase, function);
    LEAVE();
}

LayerStatus layer_set_state(void *c, const char *function, LayerStateHandle state)
{
    LayerState *st;
    ENTER(c, function, 0);
    st = live_state(s, state, function);
    if (st == NULL) {
        status = LAYER_ERROR;
        LEAVE();
    }
    status = finish_call(s, M_SET_STATE, call_python(s->methods[M_SET_STATE], &st->state, 1), function);
    if (status <= LAYER_WARNING) {
        s->terminated = 0;
        s->last_successful_time = st->time; /* the time is part of the state (fmi3GetFloat64 of time) */
        s->phase = st->phase;
    }
    LEAVE();
}

LayerStatus layer_free_state(void *c, const char *function, LayerStateHandle *state)
{
    uint32_t k;
    HandleKind kind;
    ENTER(c, function, 1);
    if (state == NULL) LEAVE(); /* nothing to free */
    if (!may_be_state_variable(state)) {
        kind = handle_kind(s, state, &k);
        if (kind == HANDLE_LIVE) {
            /* The host passed the state, not its address: plainly a mistake with one meaning. Free
             * it (its variable cannot be set to NULL: the host still holds a copy, which now says
             * "freed"), and say so whatever the debug-logging settings: a bug of the host's to fix. */
            char warning[512];
            snprintf(warning, sizeof warning, "%s: given the FMU state %p itself instead of its address; freed it, "
                     "but the host's variable still holds the freed handle (pass &state)", function, (void *)state);
            host_log(s, LAYER_WARNING, "logStatusWarning", warning);
            forget_state(s, k);
            status = LAYER_WARNING;
        } else {
            instance_logf(s, LAYER_ERROR, "%s: %p is not the address of an FMU state variable (%s; pass &state); "
                          "nothing freed", function, (void *)state,
                          kind == HANDLE_FREED ? "a freed FMU state of this instance" : "misaligned for one");
            status = LAYER_ERROR;
        }
        LEAVE();
    }
    if (*state == NULL) LEAVE(); /* nothing to free */
    kind = handle_kind(s, *state, &k);
    if (kind != HANDLE_LIVE) {
        log_not_live(s, function, *state, kind);
        status = LAYER_ERROR;
        LEAVE();
    }
    forget_state(s, k);
    *state = NULL;
    LEAVE();
}

/* A serialized state is a header, the state's time (a double) and Phase (an int64), in this
 * machine's byte order (a state is for the same FMU on the same platform), then the slave's bytes. */
#define SERIALIZED_HEADER_BYTES (sizeof(double) + sizeof(int64_t))

/* The slave's serialized bytes of a state, computed once per state (size, then serialize). Borrowed. */
static PyObject *serialized(Instance *s, LayerState *st, const char *function, char **data, Py_ssize_t *size)
{
    if (st->serialized == NULL) {
        PyObject *bytes = call_python(s->methods[M_STATE_TO_BYTES], &st->state, 1);
        drain_log_queue(s);
        if (bytes == NULL) {
            log_python_exception(s, function, METHODS[M_STATE_TO_BYTES].protocol);
            return NULL;
        }
        st->serialized = bytes;
    }
    if (py.PyBytes_AsStringAndSize(st->serialized, data, size) != 0) {
        log_python_exception(s, function, "reading the serialized state (bytes expected)");
        decref(st->serialized);
        st->serialized = NULL;
        return NULL;
    }
    return st->serialized;
}

LayerStatus layer_serialized_state_size(void *c, const char *function, LayerStateHandle state, size_t *size)
{
    LayerState *st;
    char *data;
    Py_ssize_t n;
    ENTER(c, function, 0);
    st = live_state(s, state, function);
    if (st != NULL && size == NULL) instance_logf(s, LAYER_ERROR, "%s: NULL size pointer", function);
    if (st == NULL || size == NULL || serialized(s, st, function, &data, &n) == NULL) {
        status = LAYER_ERROR;
        LEAVE();
    }
    *size = SERIALIZED_HEADER_BYTES + (size_t)n;
    LEAVE();
}

LayerStatus layer_serialize_state(void *c, const char *function, LayerStateHandle state, char buffer[], size_t size)
{
    LayerState *st;
    char *data;
    Py_ssize_t n;
    ENTER(c, function, 0);
    st = live_state(s, state, function);
    if (st == NULL || serialized(s, st, function, &data, &n) == NULL) {
        status = LAYER_ERROR;
        LEAVE();
    }
    if (buffer == NULL || size < SERIALIZED_HEADER_BYTES + (size_t)n) {
        instance_logf(s, LAYER_ERROR, "%s: buffer of %zu bytes for a state of %zu bytes", function, size,
                      SERIALIZED_HEADER_BYTES + (size_t)n);
        status = LAYER_ERROR;
        LEAVE();
    }
    {
        int64_t phase = st->phase;
        memcpy(buffer, &st->time, sizeof st->time);
        memcpy(buffer + sizeof st->time, &phase, sizeof phase);
    }
    memcpy(buffer + SERIALIZED_HEADER_BYTES, data, (size_t)n);
    LEAVE();
}

LayerStatus layer_deserialize_state(void *c, const char *function, const char buffer[], size_t size,
                                    LayerStateHandle *state)
{
    PyObject *bytes, *object;
    double time = 0.0;
    int64_t phase = -1;
    ENTER(c, function, 0);
    if (state == NULL || buffer == NULL || size > (size_t)SSIZE_MAX) {
        instance_logf(s, LAYER_ERROR, "%s: NULL state pointer or bad buffer", function);
        status = LAYER_ERROR;
        LEAVE();
    }
    if (size >= SERIALIZED_HEADER_BYTES) {
        memcpy(&time, buffer, sizeof time);
        memcpy(&phase, buffer + sizeof time, sizeof phase);
    }
    if (size < SERIALIZED_HEADER_BYTES || !isfinite(time) || phase < PHASE_INSTANTIATED || phase > PHASE_TERMINATED) {
        instance_logf(s, LAYER_ERROR, "%s: %zu bytes are no serialized FMU state of this FMU (a header of %zu bytes "
                      "first: a finite time and a state-machine state)", function, size, SERIALIZED_HEADER_BYTES);
        status = LAYER_ERROR;
        LEAVE();
    }
    bytes = py.PyBytes_FromStringAndSize(buffer + SERIALIZED_HEADER_BYTES, (Py_ssize_t)(size - SERIALIZED_HEADER_BYTES));
    object = bytes != NULL ? call_python(s->methods[M_STATE_FROM_BYTES], &bytes, 1) : NULL;
    drain_log_queue(s);
    decref(bytes);
    if (object == NULL) {
        log_python_exception(s, function, METHODS[M_STATE_FROM_BYTES].protocol);
        status = LAYER_ERROR;
        LEAVE();
    }
    status = store_state(s, state, object, time, (int)phase, function);
    LEAVE();
}

LayerStatus layer_unsupported(void *c, const char *function, const char *why)
{
    Instance *s = as_instance(c);
    if (s == NULL) return LAYER_ERROR;
    instance_logf(s, LAYER_ERROR, "%s is not supported: %s", function, why);
    return LAYER_ERROR;
}
