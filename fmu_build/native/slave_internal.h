/*
 * slave_internal.h -- the inside of the shared core of our native FMI layers, whose interface is
 * slave_core.h: the structures and the functions that the core's files share. The core implements
 * the FMI calls directly on the Python slave object through the CPython C API, for the thin
 * entry-point files fmi2_functions.c (FMI 2.0) and fmi3_functions.c (FMI 3.0); one job a file:
 *   slave_api.c        the CPython C API, looked up by name (slave_py), and calling into Python;
 *   slave_logging.c    messages to the host's logger, the slave's log queue, Python exceptions,
 *                      SetDebugLogging;
 *   slave_calls.c      the slave object: constructing it, binding its methods, a call's status,
 *                      the cache of value-reference tuples with their Real readers and writers;
 *   slave_instance.c   an instance: finding the slave's module and class, instantiate, free;
 *   slave_lifecycle.c  the standard's state machine: setup, initialization, doStep, terminate,
 *                      reset, the step's status;
 *   slave_values.c     get and set of every value type, and FMI 3.0's independent variable;
 *   slave_states.c     the FMU states: a table of slots, handles that are numbers, serialization;
 *   slave_model_exchange.c  Model Exchange: states, derivatives, event indicators, the modes.
 * Every one of them includes this header first (it defines _GNU_SOURCE).
 *
 * Installed as binaries/<platform>/<modelIdentifier>.so in place of pythonfmu 0.7.0's C++
 * library (fmu_build/native_shim.py), for x86-64 and aarch64 Linux and (as <id>.dll) x86-64
 * Windows, in the platform folders each FMI version names (native_shim.PLATFORM_FOLDERS). The
 * few _WIN32 parts: exports (slave_core.h); own file name, pinning, resource URI (slave_instance.c).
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
#ifndef HYDROARM_SLAVE_INTERNAL_H
#define HYDROARM_SLAVE_INTERNAL_H

#define _GNU_SOURCE /* before any system header */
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

#include "slave_core.h"

/* ------------------------------------------------------------------------------------------ */
/* The CPython C API, by name                                                                 */
/* ------------------------------------------------------------------------------------------ */
typedef struct _object PyObject;
typedef ssize_t Py_ssize_t;
typedef int PyGILState_STATE; /* an enum in Python.h: int-sized */

typedef struct {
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
    void *(*PyLong_AsVoidPtr)(PyObject *);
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
} SlavePythonApi;
extern SlavePythonApi slave_py; /* filled by slave_resolve_python_api */

/* slave_api.c */
int slave_resolve_python_api(char *message, size_t size);
PyObject *slave_call_python(PyObject *callable, PyObject *const *args, size_t nargs);

static inline void slave_decref(PyObject *o)
{
    if (o != NULL) slave_py.Py_DecRef(o);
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
/* The names of each method (SLAVE_METHODS, in slave_calls.c: one per M_*). */
typedef struct {
    const char *protocol;  /* returns a status (RESULT_STATUS/STEP) or a value */
    const char *pythonfmu; /* returns None, a bool (do_step) or a value */
    ResultKind kind;
} SlaveMethod;
extern const SlaveMethod SLAVE_METHODS[M_COUNT];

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
 * calls move it (an instance stays usable after an error: this header's first comment), so after
 * an error the slave's own message says what is wrong (a doStep after a failed initialization). */
typedef enum {
    PHASE_INSTANTIATED,   /* instantiated or reset: setup and enter initialization */
    PHASE_INITIALIZATION, /* initialization mode: exit it */
    PHASE_STEPPING,       /* initialized (step mode): doStep, terminate */
    PHASE_TERMINATED      /* terminated: values, states, reset, free */
} Phase;

/* The FMU states of an instance: a table of slots, and handles that are numbers, not addresses.
 *
 * A handle the host holds is (instance serial, slot generation, slot index, tag) packed into a
 * pointer-sized word (state_handle, in slave_states.c with everything else of the states). It
 * points nowhere, so nothing is ever read through it: a handle is decoded and compared with its
 * slot's generation, and freeing a state bumps that generation, so every copy of a freed handle
 * stays recognisable ("it was freed") for as long as its instance lives, while a freed slot is
 * reused for the next state. The memory is the table alone: as many slots as the most states
 * live at once (at most MAX_LIVE_STATES), whatever the number of states freed. The tag's low bits
 * (0b101) make every handle misaligned for a pointer variable, so a handle given where the
 * address of the host's state variable belongs is told from such an address by its value,
 * without reading it (layer_get_state, layer_free_state).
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

/* Model Exchange (slave_model_exchange.c): the mode of an initialized instance. */
typedef enum { ME_NOT_INITIALIZED, ME_EVENT_MODE, ME_CONTINUOUS_TIME } MeMode;
struct MePlan; /* slave_model_exchange.c, and its ctypes twin in slave_support/model_exchange.py */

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
    /* Model Exchange: instantiated for it, the slave's plan from the exit of initialization
     * (NULL before), the objects it lives in, the mode, and whether the slave's outputs must be
     * brought up to the states and inputs before a get (slave_me_publish) */
    int model_exchange;
    struct MePlan *me_plan;
    PyObject *me_plan_owner, *me_store, *me_input_names;
    char **me_state_names;
    size_t me_n_state_names;
    int me_mode;
    int me_outputs_stale;
} Instance;

/* ------------------------------------------------------------------------------------------ */
/* What the files call across (each defined, and described, in the file named)                */
/* ------------------------------------------------------------------------------------------ */
/* slave_logging.c */
void slave_host_log(const Instance *s, LayerStatus status, const char *category, const char *message);
void slave_instance_logf(const Instance *s, LayerStatus status, const char *fmt, ...);
void slave_log_python_exception(const Instance *s, const char *function, const char *what);
LayerStatus slave_drain_log_queue(Instance *s);
void slave_free_categories(Instance *s);

/* slave_calls.c */
LayerStatus slave_finish_result(Instance *s, int m, PyObject *result, const char *function, int protocol);
LayerStatus slave_finish_call(Instance *s, int m, PyObject *result, const char *function);
VrTuple *slave_vr_entry(Instance *s, const LayerValueReference vr[], size_t nvr);
void slave_clear_methods(Instance *s);
int slave_bind_methods(Instance *s);
PyObject *slave_real_callable(Instance *s, VrTuple *entry, int writer);
PyObject *slave_construct_slave(Instance *s);

/* slave_model_exchange.c */
LayerStatus slave_me_fetch_plan(Instance *s, const char *function);
LayerStatus slave_me_publish(Instance *s, const char *function);
void slave_me_clear(Instance *s);

/* slave_values.c */
void slave_free_strings(Instance *s);

/* ------------------------------------------------------------------------------------------ */
/* Entry and exit of every FMI call                                                           */
/* ------------------------------------------------------------------------------------------ */
static inline Instance *slave_as_instance(void *c)
{
    Instance *s = (Instance *)c;
    return (s != NULL && s->magic == INSTANCE_MAGIC) ? s : NULL;
}

/* Takes the GIL; returns from the calling function with the status to give (logged) if the
 * call may not go on. */
#define ENTER(c, function, allow_unusable)                                                         \
    Instance *s = slave_as_instance(c);                                                            \
    PyGILState_STATE gil;                                                                          \
    LayerStatus status = LAYER_OK;                                                                 \
    if (s == NULL) return LAYER_ERROR;                                                             \
    if (!slave_py.Py_IsInitialized()) {                                                            \
        char fatal_[512];                                                                          \
        snprintf(fatal_, sizeof fatal_, "%s: the Python interpreter of this process is no longer running", function); \
        slave_host_log(s, LAYER_FATAL, "logStatusFatal", fatal_);                                  \
        return LAYER_FATAL;                                                                        \
    }                                                                                              \
    if (!(allow_unusable) && s->unusable != NULL) {                                                \
        slave_instance_logf(s, LAYER_ERROR, "%s refused: %s", function, s->unusable);              \
        return LAYER_ERROR;                                                                        \
    }                                                                                              \
    gil = slave_py.PyGILState_Ensure()

#define LEAVE()                 \
    do {                        \
        slave_py.PyGILState_Release(gil); \
        return status;          \
    } while (0)

#endif
