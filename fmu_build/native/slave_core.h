/*
 * slave_core.h -- the shared core of our native FMI layers: the Python runtime, the calls into
 * the Python slave, logging, and the FMU-state store with its handle checks.
 *
 * Each FMI version has a thin entry-point file over this core (fmi2_functions.c,
 * fmi3_functions.c) that translates the standard's calls and statuses and nothing else, as the
 * Reference-FMUs do with src/fmi2Functions.c and src/fmi3Functions.c over one model. One
 * library is built per version: the core, one entry file and python_runtime.c
 * (fmu_build/native_shim.py). The core is slave_*.c, one job a file, over slave_internal.h, which
 * says which file does what; this header is all that the entry files see of it.
 *
 * Every layer_* function taking an instance checks it, holds the GIL for the call (the host
 * may call from any thread, one call at a time per instance) and returns a LayerStatus, whose
 * values are those of fmi2Status and of fmi3Status (OK 0, Warning 1, Discard 2, Error 3,
 * Fatal 4). `function` is the FMI function's name, used in every message the call logs.
 */
#ifndef HYDROARM_SLAVE_CORE_H
#define HYDROARM_SLAVE_CORE_H

#include <stddef.h>

/* The entry files' exported functions: the DLL's export table on Windows (the x86_64-windows
 * build), default visibility over -fvisibility=hidden elsewhere. */
#ifdef _WIN32
#define LAYER_EXPORT __declspec(dllexport)
#else
#define LAYER_EXPORT __attribute__((visibility("default")))
#endif

/* A string kept in the binary although nothing references it (fmu_build finds it there):
 * `retain` stops a linker that collects unused sections (zig cc's) from dropping it. */
#if defined(__has_attribute)
#if __has_attribute(retain)
#define LAYER_MARKER_ATTRIBUTES __attribute__((used, retain))
#endif
#endif
#ifndef LAYER_MARKER_ATTRIBUTES
#define LAYER_MARKER_ATTRIBUTES __attribute__((used))
#endif

typedef enum { LAYER_OK, LAYER_WARNING, LAYER_DISCARD, LAYER_ERROR, LAYER_FATAL } LayerStatus;

/* fmi2ValueReference and fmi3ValueReference are both 32-bit unsigned. */
typedef unsigned int LayerValueReference;

/* An FMU state as the host holds it: an opaque pointer (fmi2FMUstate, fmi3FMUState). */
typedef void *LayerStateHandle;

/* How the values of a get/set call are laid out in the host's array. */
typedef enum {
    LAYER_FLOAT64,      /* double: fmi2Real, fmi3Float64 */
    LAYER_INT32,        /* int: fmi2Integer, fmi3Int32 */
    LAYER_BOOLEAN_INT,  /* int: fmi2Boolean */
    LAYER_BOOLEAN_BYTE, /* bool: fmi3Boolean */
    LAYER_STRING        /* const char *: fmi2String, fmi3String (valid until the next get of strings) */
} LayerValueType;

/* The host's logger as the entry file wraps it: the text is the message itself, never a
 * format. host is what the entry file gave layer_instantiate (freed with free()). */
typedef void (*LayerHostLogger)(void *host, const char *instance_name, LayerStatus status, const char *category,
                                const char *message);

typedef struct {
    const char *function;          /* fmi2Instantiate, fmi3InstantiateCoSimulation */
    const char *instance_name;
    const char *resource_location; /* the host's argument, as it gave it */
    const char *resource_argument; /* its name in the standard, for the message saying it is bad */
    int resource_location_is_path; /* 1: a file path (FMI 3.0) or a file URI; 0: a file URI or a path (FMI 2.0) */
    int visible;
    int logging_on;
    LayerHostLogger logger;
    void *host; /* owned by the instance from here on, even when instantiation fails */
    /* FMI 3.0: the file in resources/ naming the independent variable ("<valueReference> <name>",
     * written by fmu_build/fmi3_build.py), which the layer serves itself: a Float64 get of it
     * gives the current time (the start time, then the end of the last successful step, or the
     * time of the FMU state set last), a set of it is an error. NULL (FMI 2.0): none. */
    const char *independent_variable_file;
    /* 1: the host instantiates for Model Exchange (the slave must offer it: fmi2_me_plan), 0:
     * for co-simulation (refused for a slave that is model_exchange_only) */
    int model_exchange;
} LayerInstantiation;

/* NULL after logging why (through args->logger). */
void *layer_instantiate(const LayerInstantiation *args);
void layer_free_instance(void *instance);
/* 1 if instance is one of ours and alive. */
int layer_is_instance(void *instance);
/* 1 if instance is one of ours, instantiated for Model Exchange. */
int layer_is_model_exchange(void *instance);
/* A message of the entry file's own (a bad argument it found): errors always reach the host,
 * the rest follow the debug-logging settings. */
void layer_logf(void *instance, LayerStatus status, const char *format, ...) __attribute__((format(printf, 3, 4)));

LayerStatus layer_set_debug_logging(void *instance, const char *function, int logging_on, size_t n_categories,
                                    const char *const categories[]);
LayerStatus layer_setup_experiment(void *instance, const char *function, int tolerance_defined, double tolerance,
                                   double start_time, int stop_time_defined, double stop_time);
LayerStatus layer_enter_initialization(void *instance, const char *function);
LayerStatus layer_exit_initialization(void *instance, const char *function);
LayerStatus layer_terminate(void *instance, const char *function);
LayerStatus layer_reset(void *instance, const char *function);
LayerStatus layer_do_step(void *instance, const char *function, double current_time, double step_size);
/* What the last steps left: the end of the last successful one (the start time before any),
 * the last step's status, and whether the slave asked to stop (a step returned Discard).
 * LAYER_ERROR if instance is not ours. */
LayerStatus layer_step_info(void *instance, double *last_successful_time, LayerStatus *last_step_status,
                            int *terminated);

LayerStatus layer_get(void *instance, const char *function, LayerValueType type, const LayerValueReference vr[],
                      size_t nvr, void *values);
LayerStatus layer_set(void *instance, const char *function, LayerValueType type, const LayerValueReference vr[],
                      size_t nvr, const void *values);

/* FMU states. A handle is a number naming a slot of its instance's table and the slot's
 * generation, never an address (slave_internal.h, LayerState): every call below decodes the host's
 * handle by value, so a freed state (and every copy of it, for the instance's life), another
 * instance's state or any other value is an error with a log line, never a dereference. Where
 * the address of the host's state variable belongs (get, free, deserialize), a pointer is read
 * only if it is pointer-aligned, which no handle is; a state passed there instead is told by
 * its value. A state carries the layer's current time (the independent variable of FMI 3.0),
 * and so does its serialized form. */
LayerStatus layer_get_state(void *instance, const char *function, LayerStateHandle *state);
LayerStatus layer_set_state(void *instance, const char *function, LayerStateHandle state);
LayerStatus layer_free_state(void *instance, const char *function, LayerStateHandle *state);
LayerStatus layer_serialized_state_size(void *instance, const char *function, LayerStateHandle state, size_t *size);
LayerStatus layer_serialize_state(void *instance, const char *function, LayerStateHandle state, char buffer[],
                                  size_t size);
LayerStatus layer_deserialize_state(void *instance, const char *function, const char buffer[], size_t size,
                                    LayerStateHandle *state);

/* Model Exchange (slave_model_exchange.c), on an instance instantiated for it and initialized:
 * the time, the continuous states, their nominals and derivatives, the event indicators, and the
 * modes (event mode, continuous-time mode). Sizes that are not the FMU's are an error. */
LayerStatus layer_me_set_time(void *instance, const char *function, double time);
LayerStatus layer_me_set_states(void *instance, const char *function, const double x[], size_t nx);
LayerStatus layer_me_get_states(void *instance, const char *function, double x[], size_t nx);
LayerStatus layer_me_get_nominals(void *instance, const char *function, double x[], size_t nx);
LayerStatus layer_me_get_derivatives(void *instance, const char *function, double dx[], size_t nx);
LayerStatus layer_me_get_event_indicators(void *instance, const char *function, double z[], size_t nz);
LayerStatus layer_me_enter_event_mode(void *instance, const char *function);
LayerStatus layer_me_enter_continuous_time_mode(void *instance, const char *function);
LayerStatus layer_me_update_discrete_states(void *instance, const char *function, int *states_changed);
LayerStatus layer_me_completed_integrator_step(void *instance, const char *function, int *enter_event_mode,
                                               int *terminate);
LayerStatus layer_me_sizes(void *instance, const char *function, size_t *n_states, size_t *n_indicators);

/* A function the modelDescription says this FMU does not provide: LAYER_ERROR, saying why. */
LayerStatus layer_unsupported(void *instance, const char *function, const char *why);

#endif
