/*
 * fmi2_python_shim.c -- FMI 2.0 co-simulation forwarding shim for pythonfmu FMUs.
 *
 * Installed as binaries/linux64/<modelIdentifier>.so; pythonfmu's original
 * library is shipped next to it as binaries/linux64/<modelIdentifier>_pythonfmu.so.
 *
 * Why: pythonfmu's libpythonfmu-export.so does not link libpython.  Inside a
 * Python process that is fine, but a C/C++ importer that dlopens the FMU with
 * RTLD_LOCAL gets "undefined symbol: _Py_NoneStruct".  This shim
 *   1. on first fmi2Instantiate makes sure a CPython runtime is loaded
 *      (RTLD_GLOBAL, so CPython's own extension modules can resolve their
 *      symbols too) and initialised: the host's own Python if it has one, else
 *      one found at run time (python_runtime.c: $HYDROARM_PYTHON, the building
 *      interpreter, python3 on PATH, libpython3.1x.so.1.0; CPython 3.10..3.13),
 *   2. dlopens the inner pythonfmu library (RTLD_NOW|RTLD_LOCAL) found next to
 *      this shim (via dladdr) and forwards every fmi2 call to it,
 *   3. wraps the host's logger and maps "fmi2Error logged during a call that
 *      returned OK/Warning/Discard" to fmi2Error (pythonfmu itself can only
 *      return OK/Discard/Fatal).
 * If no usable Python is found, fmi2Instantiate logs every candidate tried
 * (fmi2Error) and returns NULL.
 *
 * Compile-time defines: those of python_runtime.c (the building interpreter), and
 *   SHIM_INNER_SUFFIX      suffix of the inner library (default "_pythonfmu.so")
 *
 * Not thread-safe (FMI 2.0 does not require it).  Only the C library and
 * libdl are used; the FMI 2.0 types are declared below.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "python_runtime.h"

#ifndef SHIM_INNER_SUFFIX
#define SHIM_INNER_SUFFIX "_pythonfmu.so"
#endif

#define SHIM_EXPORT __attribute__((visibility("default")))

/* ------------------------------------------------------------------------- */
/* FMI 2.0 types (fmi2TypesPlatform.h / fmi2FunctionTypes.h)                  */
/* ------------------------------------------------------------------------- */
typedef void* fmi2Component;
typedef void* fmi2ComponentEnvironment;
typedef void* fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char* fmi2String;
typedef char fmi2Byte;

#define fmi2True 1
#define fmi2False 0

typedef enum {
    fmi2OK,
    fmi2Warning,
    fmi2Discard,
    fmi2Error,
    fmi2Fatal,
    fmi2Pending
} fmi2Status;

typedef enum {
    fmi2ModelExchange,
    fmi2CoSimulation
} fmi2Type;

typedef enum {
    fmi2DoStepStatus,
    fmi2PendingStatus,
    fmi2LastSuccessfulTime,
    fmi2Terminated
} fmi2StatusKind;

typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef void* (*fmi2CallbackAllocateMemory)(size_t, size_t);
typedef void (*fmi2CallbackFreeMemory)(void*);
typedef void (*fmi2StepFinished)(fmi2ComponentEnvironment, fmi2Status);

typedef struct {
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory allocateMemory;
    fmi2CallbackFreeMemory freeMemory;
    fmi2StepFinished stepFinished;
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

/* Function pointer types of the inner library. */
typedef const char* (*fp_GetTypesPlatform)(void);
typedef const char* (*fp_GetVersion)(void);
typedef fmi2Status (*fp_SetDebugLogging)(fmi2Component, fmi2Boolean, size_t, const fmi2String[]);
typedef fmi2Component (*fp_Instantiate)(fmi2String, fmi2Type, fmi2String, fmi2String, const fmi2CallbackFunctions*, fmi2Boolean, fmi2Boolean);
typedef void (*fp_FreeInstance)(fmi2Component);
typedef fmi2Status (*fp_SetupExperiment)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real);
typedef fmi2Status (*fp_Component)(fmi2Component);
typedef fmi2Status (*fp_GetReal)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Real[]);
typedef fmi2Status (*fp_GetInteger)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Integer[]);
typedef fmi2Status (*fp_GetBoolean)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Boolean[]);
typedef fmi2Status (*fp_GetString)(fmi2Component, const fmi2ValueReference[], size_t, fmi2String[]);
typedef fmi2Status (*fp_SetReal)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Real[]);
typedef fmi2Status (*fp_SetInteger)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Integer[]);
typedef fmi2Status (*fp_SetBoolean)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Boolean[]);
typedef fmi2Status (*fp_SetString)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2String[]);
typedef fmi2Status (*fp_GetFMUstate)(fmi2Component, fmi2FMUstate*);
typedef fmi2Status (*fp_SetFMUstate)(fmi2Component, fmi2FMUstate);
typedef fmi2Status (*fp_FreeFMUstate)(fmi2Component, fmi2FMUstate*);
typedef fmi2Status (*fp_SerializedFMUstateSize)(fmi2Component, fmi2FMUstate, size_t*);
typedef fmi2Status (*fp_SerializeFMUstate)(fmi2Component, fmi2FMUstate, fmi2Byte[], size_t);
typedef fmi2Status (*fp_DeSerializeFMUstate)(fmi2Component, const fmi2Byte[], size_t, fmi2FMUstate*);
typedef fmi2Status (*fp_GetDirectionalDerivative)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2ValueReference[], size_t, const fmi2Real[], fmi2Real[]);
typedef fmi2Status (*fp_SetRealInputDerivatives)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Integer[], const fmi2Real[]);
typedef fmi2Status (*fp_GetRealOutputDerivatives)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Integer[], fmi2Real[]);
typedef fmi2Status (*fp_DoStep)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
typedef fmi2Status (*fp_GetStatus)(fmi2Component, const fmi2StatusKind, fmi2Status*);
typedef fmi2Status (*fp_GetRealStatus)(fmi2Component, const fmi2StatusKind, fmi2Real*);
typedef fmi2Status (*fp_GetIntegerStatus)(fmi2Component, const fmi2StatusKind, fmi2Integer*);
typedef fmi2Status (*fp_GetBooleanStatus)(fmi2Component, const fmi2StatusKind, fmi2Boolean*);
typedef fmi2Status (*fp_GetStringStatus)(fmi2Component, const fmi2StatusKind, fmi2String*);

/* ------------------------------------------------------------------------- */
/* Inner library (one per shim copy, i.e. per FMU)                           */
/* ------------------------------------------------------------------------- */
typedef struct {
    void* handle;
    fp_GetTypesPlatform GetTypesPlatform;
    fp_GetVersion GetVersion;
    fp_SetDebugLogging SetDebugLogging;
    fp_Instantiate Instantiate;
    fp_FreeInstance FreeInstance;
    fp_SetupExperiment SetupExperiment;
    fp_Component EnterInitializationMode;
    fp_Component ExitInitializationMode;
    fp_Component Terminate;
    fp_Component Reset;
    fp_GetReal GetReal;
    fp_GetInteger GetInteger;
    fp_GetBoolean GetBoolean;
    fp_GetString GetString;
    fp_SetReal SetReal;
    fp_SetInteger SetInteger;
    fp_SetBoolean SetBoolean;
    fp_SetString SetString;
    fp_GetFMUstate GetFMUstate;
    fp_SetFMUstate SetFMUstate;
    fp_FreeFMUstate FreeFMUstate;
    fp_SerializedFMUstateSize SerializedFMUstateSize;
    fp_SerializeFMUstate SerializeFMUstate;
    fp_DeSerializeFMUstate DeSerializeFMUstate;
    fp_GetDirectionalDerivative GetDirectionalDerivative;
    fp_SetRealInputDerivatives SetRealInputDerivatives;
    fp_GetRealOutputDerivatives GetRealOutputDerivatives;
    fp_DoStep DoStep;
    fp_Component CancelStep;
    fp_GetStatus GetStatus;
    fp_GetRealStatus GetRealStatus;
    fp_GetIntegerStatus GetIntegerStatus;
    fp_GetBooleanStatus GetBooleanStatus;
    fp_GetStringStatus GetStringStatus;
} InnerApi;

static InnerApi g_inner;              /* all NULL until loaded */
static char g_error[8448];             /* last load error, for the logger */

/* ------------------------------------------------------------------------- */
/* Per-instance state: the pointer handed to the host as fmi2Component.      */
/* ------------------------------------------------------------------------- */
#define SHIM_MAGIC 0x53484d32u /* "SHM2" */
#define SHIM_MAX_CATEGORIES 16
#define SHIM_CATEGORY_LEN 64

typedef struct {
    unsigned int magic;
    fmi2Component inner;               /* component returned by pythonfmu */
    fmi2CallbackFunctions host;        /* copy of the host's callbacks */
    fmi2CallbackFunctions innerCallbacks; /* what pythonfmu keeps a pointer to */
    char* instanceName;
    int errorLogged;                   /* fmi2Error messages seen in the current call */
    /* host's debug-logging settings (the inner FMU always logs everything
       to us so that error messages are never filtered away) */
    int hostLoggingOn;
    size_t nCategories;
    char categories[SHIM_MAX_CATEGORIES][SHIM_CATEGORY_LEN];
    int allCategories;                 /* more categories than we store: pass all */
} ShimInstance;

static void host_log(const fmi2CallbackFunctions* cb, fmi2String instanceName, fmi2Status status, fmi2String category, const char* msg)
{
    if (cb != NULL && cb->logger != NULL) {
        cb->logger(cb->componentEnvironment, instanceName != NULL ? instanceName : "", status,
                   category != NULL ? category : "", "%s", msg != NULL ? msg : "");
    }
}

static int category_enabled(const ShimInstance* s, fmi2String category)
{
    size_t i;
    if (s->allCategories || s->nCategories == 0) return 1;
    if (category == NULL) return 0;
    for (i = 0; i < s->nCategories; ++i) {
        if (strncmp(s->categories[i], category, SHIM_CATEGORY_LEN) == 0) return 1;
    }
    return 0;
}

/*
 * Logger handed to the inner pythonfmu library.  pythonfmu calls
 * logger(env, instanceName, status, category, message.c_str()) with *no*
 * variadic arguments, i.e. the Python message text is in the format
 * position.  Running it through vsnprintf would be undefined behaviour for
 * any message containing '%' (e.g. "%s" in a Python f-string), so the text
 * is treated as a literal and re-emitted to the host as ("%s", text).
 */
static void shim_logger(fmi2ComponentEnvironment env, fmi2String instanceName, fmi2Status status,
                        fmi2String category, fmi2String message, ...)
{
    ShimInstance* s = (ShimInstance*)env;
    if (s == NULL || s->magic != SHIM_MAGIC) return;
    if (status == fmi2Error) s->errorLogged++;
    /* Error/Fatal messages are always passed on; the rest honours the host's
       loggingOn flag and category filter (what pythonfmu would have done). */
    if (status >= fmi2Error || (s->hostLoggingOn && category_enabled(s, category))) {
        host_log(&s->host, instanceName != NULL ? instanceName : s->instanceName, status, category, message);
    }
}

static void shim_fail(const fmi2CallbackFunctions* cb, fmi2String instanceName, const char* fmt, ...)
{
    char buf[8448];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    if (cb != NULL && cb->logger != NULL) {
        host_log(cb, instanceName, fmi2Error, "logStatusError", buf);
    } else {
        fprintf(stderr, "[fmi2_python_shim] %s\n", buf);
    }
}

/* Returns 0 on success, sets g_error otherwise. */
static int ensure_python(void)
{
    static const char prefix[] = "fmi2_python_shim: ";
    memcpy(g_error, prefix, sizeof prefix);
    return hydroarm_python_ensure(g_error + sizeof prefix - 1, sizeof g_error - (sizeof prefix - 1));
}

#define RESOLVE(field, name)                                                      \
    do {                                                                          \
        *(void**)(&api.field) = dlsym(api.handle, name);                          \
        if (api.field == NULL) {                                                  \
            snprintf(g_error, sizeof g_error,                                     \
                     "fmi2_python_shim: symbol %s missing in %s", name, innerPath); \
            dlclose(api.handle);                                                  \
            return -1;                                                            \
        }                                                                         \
    } while (0)

/* Returns 0 on success, sets g_error otherwise. */
static int ensure_inner(void)
{
    Dl_info info;
    char innerPath[4096];
    InnerApi api;
    size_t len;
    const char* dot;
    const char* slash;

    if (g_inner.handle != NULL) return 0;

    memset(&info, 0, sizeof info);
    if (dladdr((const void*)&g_inner, &info) == 0 || info.dli_fname == NULL) {
        snprintf(g_error, sizeof g_error, "fmi2_python_shim: dladdr failed, cannot locate the shim library");
        return -1;
    }
    /* <dir>/<modelIdentifier>.so -> <dir>/<modelIdentifier>_pythonfmu.so */
    len = strlen(info.dli_fname);
    slash = strrchr(info.dli_fname, '/');
    dot = strrchr(info.dli_fname, '.');
    if (dot == NULL || (slash != NULL && dot < slash)) dot = info.dli_fname + len;
    if ((size_t)(dot - info.dli_fname) + strlen(SHIM_INNER_SUFFIX) + 1 > sizeof innerPath) {
        snprintf(g_error, sizeof g_error, "fmi2_python_shim: path too long: %s", info.dli_fname);
        return -1;
    }
    memcpy(innerPath, info.dli_fname, (size_t)(dot - info.dli_fname));
    strcpy(innerPath + (dot - info.dli_fname), SHIM_INNER_SUFFIX);

    memset(&api, 0, sizeof api);
    api.handle = dlopen(innerPath, RTLD_NOW | RTLD_LOCAL);
    if (api.handle == NULL) {
        snprintf(g_error, sizeof g_error, "fmi2_python_shim: cannot load inner pythonfmu library %s: %s",
                 innerPath, dlerror());
        return -1;
    }
    RESOLVE(GetTypesPlatform, "fmi2GetTypesPlatform");
    RESOLVE(GetVersion, "fmi2GetVersion");
    RESOLVE(SetDebugLogging, "fmi2SetDebugLogging");
    RESOLVE(Instantiate, "fmi2Instantiate");
    RESOLVE(FreeInstance, "fmi2FreeInstance");
    RESOLVE(SetupExperiment, "fmi2SetupExperiment");
    RESOLVE(EnterInitializationMode, "fmi2EnterInitializationMode");
    RESOLVE(ExitInitializationMode, "fmi2ExitInitializationMode");
    RESOLVE(Terminate, "fmi2Terminate");
    RESOLVE(Reset, "fmi2Reset");
    RESOLVE(GetReal, "fmi2GetReal");
    RESOLVE(GetInteger, "fmi2GetInteger");
    RESOLVE(GetBoolean, "fmi2GetBoolean");
    RESOLVE(GetString, "fmi2GetString");
    RESOLVE(SetReal, "fmi2SetReal");
    RESOLVE(SetInteger, "fmi2SetInteger");
    RESOLVE(SetBoolean, "fmi2SetBoolean");
    RESOLVE(SetString, "fmi2SetString");
    RESOLVE(GetFMUstate, "fmi2GetFMUstate");
    RESOLVE(SetFMUstate, "fmi2SetFMUstate");
    RESOLVE(FreeFMUstate, "fmi2FreeFMUstate");
    RESOLVE(SerializedFMUstateSize, "fmi2SerializedFMUstateSize");
    RESOLVE(SerializeFMUstate, "fmi2SerializeFMUstate");
    RESOLVE(DeSerializeFMUstate, "fmi2DeSerializeFMUstate");
    RESOLVE(GetDirectionalDerivative, "fmi2GetDirectionalDerivative");
    RESOLVE(SetRealInputDerivatives, "fmi2SetRealInputDerivatives");
    RESOLVE(GetRealOutputDerivatives, "fmi2GetRealOutputDerivatives");
    RESOLVE(DoStep, "fmi2DoStep");
    RESOLVE(CancelStep, "fmi2CancelStep");
    RESOLVE(GetStatus, "fmi2GetStatus");
    RESOLVE(GetRealStatus, "fmi2GetRealStatus");
    RESOLVE(GetIntegerStatus, "fmi2GetIntegerStatus");
    RESOLVE(GetBooleanStatus, "fmi2GetBooleanStatus");
    RESOLVE(GetStringStatus, "fmi2GetStringStatus");
    /* The inner library is deliberately never dlclose'd: pythonfmu finalizes
       the interpreter from its library destructor, which would pull Python
       out from under other (shimmed) FMUs still alive in the process. */
    g_inner = api;
    return 0;
}

/* Error-mapping protocol: see file header / begin_call + end_call. */
static ShimInstance* as_shim(fmi2Component c)
{
    ShimInstance* s = (ShimInstance*)c;
    if (s == NULL || s->magic != SHIM_MAGIC || g_inner.handle == NULL) return NULL;
    return s;
}

static void begin_call(ShimInstance* s) { s->errorLogged = 0; }

static fmi2Status end_call(ShimInstance* s, fmi2Status st)
{
    if ((st == fmi2OK || st == fmi2Warning || st == fmi2Discard) && s->errorLogged > 0) st = fmi2Error;
    s->errorLogged = 0;
    return st;
}

#define FORWARD(c, call)                       \
    ShimInstance* s = as_shim(c);              \
    fmi2Status st;                             \
    if (s == NULL) return fmi2Error;           \
    begin_call(s);                             \
    st = call;                                 \
    return end_call(s, st)

/* ------------------------------------------------------------------------- */
/* Exported FMI 2.0 API                                                      */
/* ------------------------------------------------------------------------- */
SHIM_EXPORT const char* fmi2GetTypesPlatform(void) { return "default"; }

SHIM_EXPORT const char* fmi2GetVersion(void) { return "2.0"; }

SHIM_EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                          fmi2String fmuResourceLocation, const fmi2CallbackFunctions* functions,
                                          fmi2Boolean visible, fmi2Boolean loggingOn)
{
    ShimInstance* s;
    fmi2Component inner;

    if (ensure_python() != 0) {
        shim_fail(functions, instanceName, "%s", g_error);
        return NULL;
    }
    if (loggingOn && functions != NULL && functions->logger != NULL) {
        /* which Python runs this FMU: the first question when an FMU behaves differently elsewhere */
        host_log(functions, instanceName, fmi2OK, "logAll", g_error);
    }
    if (ensure_inner() != 0) {
        shim_fail(functions, instanceName, "%s", g_error);
        return NULL;
    }
    s = (ShimInstance*)calloc(1, sizeof *s);
    if (s == NULL) {
        shim_fail(functions, instanceName, "fmi2_python_shim: out of memory");
        return NULL;
    }
    s->magic = SHIM_MAGIC;
    if (functions != NULL) s->host = *functions;
    s->instanceName = strdup(instanceName != NULL ? instanceName : "");
    s->hostLoggingOn = loggingOn ? 1 : 0;
    s->innerCallbacks.logger = shim_logger;
    s->innerCallbacks.allocateMemory = s->host.allocateMemory != NULL ? s->host.allocateMemory : calloc;
    s->innerCallbacks.freeMemory = s->host.freeMemory != NULL ? s->host.freeMemory : free;
    s->innerCallbacks.stepFinished = NULL;
    s->innerCallbacks.componentEnvironment = s;

    /* loggingOn is always true for the inner FMU so that fmi2Error messages
       reach shim_logger; the host's setting is applied in shim_logger. */
    inner = g_inner.Instantiate(instanceName, fmuType, fmuGUID, fmuResourceLocation, &s->innerCallbacks, visible,
                                fmi2True);
    if (inner == NULL) {
        shim_fail(&s->host, instanceName, "fmi2_python_shim: inner pythonfmu fmi2Instantiate returned NULL");
        s->magic = 0;
        free(s->instanceName);
        free(s);
        return NULL;
    }
    s->inner = inner;
    s->errorLogged = 0;
    return (fmi2Component)s;
}

SHIM_EXPORT void fmi2FreeInstance(fmi2Component c)
{
    ShimInstance* s = as_shim(c);
    if (s == NULL) return;
    g_inner.FreeInstance(s->inner);
    s->magic = 0;
    free(s->instanceName);
    free(s);
}

SHIM_EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                                           const fmi2String categories[])
{
    size_t i;
    ShimInstance* s = as_shim(c);
    if (s == NULL) return fmi2Error;
    s->hostLoggingOn = loggingOn ? 1 : 0;
    s->nCategories = 0;
    s->allCategories = 0;
    if (nCategories > SHIM_MAX_CATEGORIES) {
        s->allCategories = 1;
    } else {
        for (i = 0; i < nCategories; ++i) {
            if (categories == NULL || categories[i] == NULL) continue;
            snprintf(s->categories[s->nCategories], SHIM_CATEGORY_LEN, "%s", categories[i]);
            s->nCategories++;
        }
        if (nCategories > 0 && s->nCategories == 0) s->allCategories = 1;
    }
    /* keep the inner logger fully on */
    begin_call(s);
    return end_call(s, g_inner.SetDebugLogging(s->inner, fmi2True, 0, NULL));
}

SHIM_EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                                           fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    FORWARD(c, g_inner.SetupExperiment(s->inner, toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime));
}

SHIM_EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) { FORWARD(c, g_inner.EnterInitializationMode(s->inner)); }
SHIM_EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) { FORWARD(c, g_inner.ExitInitializationMode(s->inner)); }
SHIM_EXPORT fmi2Status fmi2Terminate(fmi2Component c) { FORWARD(c, g_inner.Terminate(s->inner)); }
SHIM_EXPORT fmi2Status fmi2Reset(fmi2Component c) { FORWARD(c, g_inner.Reset(s->inner)); }

SHIM_EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    FORWARD(c, g_inner.GetReal(s->inner, vr, nvr, value));
}
SHIM_EXPORT fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    FORWARD(c, g_inner.GetInteger(s->inner, vr, nvr, value));
}
SHIM_EXPORT fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    FORWARD(c, g_inner.GetBoolean(s->inner, vr, nvr, value));
}
SHIM_EXPORT fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    FORWARD(c, g_inner.GetString(s->inner, vr, nvr, value));
}
SHIM_EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    FORWARD(c, g_inner.SetReal(s->inner, vr, nvr, value));
}
SHIM_EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                      const fmi2Integer value[])
{
    FORWARD(c, g_inner.SetInteger(s->inner, vr, nvr, value));
}
SHIM_EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                      const fmi2Boolean value[])
{
    FORWARD(c, g_inner.SetBoolean(s->inner, vr, nvr, value));
}
SHIM_EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                     const fmi2String value[])
{
    FORWARD(c, g_inner.SetString(s->inner, vr, nvr, value));
}

SHIM_EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate* state) { FORWARD(c, g_inner.GetFMUstate(s->inner, state)); }
SHIM_EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) { FORWARD(c, g_inner.SetFMUstate(s->inner, state)); }
SHIM_EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate* state) { FORWARD(c, g_inner.FreeFMUstate(s->inner, state)); }
SHIM_EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t* size)
{
    FORWARD(c, g_inner.SerializedFMUstateSize(s->inner, state, size));
}
SHIM_EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte serializedState[], size_t size)
{
    FORWARD(c, g_inner.SerializeFMUstate(s->inner, state, serializedState, size));
}
SHIM_EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                               fmi2FMUstate* state)
{
    FORWARD(c, g_inner.DeSerializeFMUstate(s->inner, serializedState, size, state));
}

SHIM_EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                                    size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                                    size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    FORWARD(c, g_inner.GetDirectionalDerivative(s->inner, vUnknown_ref, nUnknown, vKnown_ref, nKnown, dvKnown, dvUnknown));
}

SHIM_EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                                   const fmi2Integer order[], const fmi2Real value[])
{
    FORWARD(c, g_inner.SetRealInputDerivatives(s->inner, vr, nvr, order, value));
}

SHIM_EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                                    const fmi2Integer order[], fmi2Real value[])
{
    FORWARD(c, g_inner.GetRealOutputDerivatives(s->inner, vr, nvr, order, value));
}

SHIM_EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                                  fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    FORWARD(c, g_inner.DoStep(s->inner, currentCommunicationPoint, communicationStepSize,
                              noSetFMUStatePriorToCurrentPoint));
}

SHIM_EXPORT fmi2Status fmi2CancelStep(fmi2Component c) { FORWARD(c, g_inner.CancelStep(s->inner)); }

SHIM_EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s_, fmi2Status* value)
{
    FORWARD(c, g_inner.GetStatus(s->inner, s_, value));
}
SHIM_EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s_, fmi2Real* value)
{
    FORWARD(c, g_inner.GetRealStatus(s->inner, s_, value));
}
SHIM_EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s_, fmi2Integer* value)
{
    FORWARD(c, g_inner.GetIntegerStatus(s->inner, s_, value));
}
SHIM_EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s_, fmi2Boolean* value)
{
    FORWARD(c, g_inner.GetBooleanStatus(s->inner, s_, value));
}
SHIM_EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s_, fmi2String* value)
{
    FORWARD(c, g_inner.GetStringStatus(s->inner, s_, value));
}
