/*
 * fmi2_functions.c -- the FMI 2.0 API of our FMUs, co-simulation and (for a slave that offers it)
 * Model Exchange: every function translates the call and its status onto the shared core
 * (slave_core.h), and does nothing else.
 *
 * Built with the core's slave_*.c and python_runtime.c into binaries/linux64/<modelIdentifier>.so
 * (fmu_build/native_shim.py). The FMI 2.0 types are declared here as the standard's
 * fmi2TypesPlatform.h and fmi2FunctionTypes.h define them (the layer needs no headers).
 */
#include <stdio.h>
#include <stdlib.h>

#include "slave_core.h"

/* Found in the binary by fmu_build/native_shim.py (installing twice is a no-op). */
LAYER_MARKER_ATTRIBUTES static const char LAYER_MARKER[] = "hydroarm-fmi2-slave-layer 1";

/* ------------------------------------------------------------------------------------------ */
/* FMI 2.0 types (fmi2TypesPlatform.h, fmi2FunctionTypes.h)                                    */
/* ------------------------------------------------------------------------------------------ */
typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;
typedef char fmi2Byte;

typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef enum { fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated } fmi2StatusKind;

typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef struct {
    fmi2CallbackLogger logger;
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

/* The core's statuses are numbered as fmi2Status (fmi2Pending is never returned). */
static fmi2Status status2(LayerStatus status) { return (fmi2Status)status; }

/* ------------------------------------------------------------------------------------------ */
/* Logging: the host's fmi2CallbackLogger takes a printf format                               */
/* ------------------------------------------------------------------------------------------ */
static void host_log(void *host, const char *instance_name, LayerStatus status, const char *category,
                     const char *message)
{
    const fmi2CallbackFunctions *cb = host;
    if (cb == NULL || cb->logger == NULL) {
        fprintf(stderr, "[fmi2_slave_layer] %s: %s\n", instance_name ? instance_name : "", message);
        return;
    }
    /* The text is always an argument, never the format: Python messages may contain '%'. */
    cb->logger(cb->componentEnvironment, instance_name != NULL ? instance_name : "", status2(status),
               category != NULL ? category : "", "%s", message != NULL ? message : "");
}

/* ------------------------------------------------------------------------------------------ */
/* Exported FMI 2.0 API                                                                       */
/* ------------------------------------------------------------------------------------------ */
LAYER_EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
LAYER_EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

LAYER_EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                           fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                                           fmi2Boolean visible, fmi2Boolean loggingOn)
{
    LayerInstantiation args;
    fmi2CallbackFunctions *host;
    (void)fmuGUID; /* pythonfmu's GUIDs are per build; the host checks them against the XML */

    if (functions == NULL || functions->logger == NULL) {
        host_log(NULL, instanceName, LAYER_ERROR, "logStatusError", "fmi2Instantiate: no callback functions / logger given");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation && fmuType != fmi2ModelExchange) {
        host_log((void *)functions, instanceName, LAYER_ERROR, "logStatusError",
                 "fmi2Instantiate: fmuType is neither fmi2ModelExchange nor fmi2CoSimulation");
        return NULL;
    }
    host = malloc(sizeof *host);
    if (host == NULL) {
        host_log((void *)functions, instanceName, LAYER_ERROR, "logStatusError", "fmi2Instantiate: out of memory");
        return NULL;
    }
    *host = *functions;
    args.function = "fmi2Instantiate";
    args.instance_name = instanceName;
    args.resource_location = fmuResourceLocation;
    args.resource_argument = "fmuResourceLocation";
    args.resource_location_is_path = 0;
    args.visible = visible;
    args.logging_on = loggingOn;
    args.logger = host_log;
    args.host = host;
    args.independent_variable_file = NULL; /* FMI 2.0 declares none */
    args.model_exchange = fmuType == fmi2ModelExchange; /* the core refuses what the slave does not offer */
    return layer_instantiate(&args);
}

LAYER_EXPORT void fmi2FreeInstance(fmi2Component c) { layer_free_instance(c); }

LAYER_EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                                            const fmi2String categories[])
{
    return status2(layer_set_debug_logging(c, "fmi2SetDebugLogging", loggingOn, nCategories, categories));
}

LAYER_EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                                            fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    return status2(layer_setup_experiment(c, "fmi2SetupExperiment", toleranceDefined, tolerance, startTime,
                                          stopTimeDefined, stopTime));
}

LAYER_EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    return status2(layer_enter_initialization(c, "fmi2EnterInitializationMode"));
}

LAYER_EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    return status2(layer_exit_initialization(c, "fmi2ExitInitializationMode"));
}

LAYER_EXPORT fmi2Status fmi2Terminate(fmi2Component c) { return status2(layer_terminate(c, "fmi2Terminate")); }

LAYER_EXPORT fmi2Status fmi2Reset(fmi2Component c) { return status2(layer_reset(c, "fmi2Reset")); }

LAYER_EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                                   fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    return status2(layer_do_step(c, "fmi2DoStep", currentCommunicationPoint, communicationStepSize));
}

/* ---- values ------------------------------------------------------------------------------ */
LAYER_EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    return status2(layer_get(c, "fmi2GetReal", LAYER_FLOAT64, vr, nvr, value));
}

LAYER_EXPORT fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    return status2(layer_get(c, "fmi2GetInteger", LAYER_INT32, vr, nvr, value));
}

LAYER_EXPORT fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    return status2(layer_get(c, "fmi2GetBoolean", LAYER_BOOLEAN_INT, vr, nvr, value));
}

LAYER_EXPORT fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    return status2(layer_get(c, "fmi2GetString", LAYER_STRING, vr, nvr, (void *)value));
}

LAYER_EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    return status2(layer_set(c, "fmi2SetReal", LAYER_FLOAT64, vr, nvr, value));
}

LAYER_EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer value[])
{
    return status2(layer_set(c, "fmi2SetInteger", LAYER_INT32, vr, nvr, value));
}

LAYER_EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Boolean value[])
{
    return status2(layer_set(c, "fmi2SetBoolean", LAYER_BOOLEAN_INT, vr, nvr, value));
}

LAYER_EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                      const fmi2String value[])
{
    return status2(layer_set(c, "fmi2SetString", LAYER_STRING, vr, nvr, (const void *)value));
}

/* ---- FMU state ----------------------------------------------------------------------------- */
LAYER_EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    return status2(layer_get_state(c, "fmi2GetFMUstate", state));
}

LAYER_EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    return status2(layer_set_state(c, "fmi2SetFMUstate", state));
}

LAYER_EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    return status2(layer_free_state(c, "fmi2FreeFMUstate", state));
}

LAYER_EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    return status2(layer_serialized_state_size(c, "fmi2SerializedFMUstateSize", state, size));
}

LAYER_EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte serializedState[],
                                              size_t size)
{
    return status2(layer_serialize_state(c, "fmi2SerializeFMUstate", state, serializedState, size));
}

LAYER_EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                                fmi2FMUstate *state)
{
    return status2(layer_deserialize_state(c, "fmi2DeSerializeFMUstate", serializedState, size, state));
}

/* ---- what this FMU does not do (its modelDescription says so) ------------------------- */
LAYER_EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                                     size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                                     size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    (void)vUnknown_ref, (void)nUnknown, (void)vKnown_ref, (void)nKnown, (void)dvKnown, (void)dvUnknown;
    return status2(layer_unsupported(c, "fmi2GetDirectionalDerivative", "providesDirectionalDerivative is false"));
}

LAYER_EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                                    const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr, (void)nvr, (void)order, (void)value;
    return status2(layer_unsupported(c, "fmi2SetRealInputDerivatives", "canInterpolateInputs is false"));
}

LAYER_EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                                     const fmi2Integer order[], fmi2Real value[])
{
    (void)vr, (void)nvr, (void)order, (void)value;
    return status2(layer_unsupported(c, "fmi2GetRealOutputDerivatives", "maxOutputDerivativeOrder is 0"));
}

LAYER_EXPORT fmi2Status fmi2CancelStep(fmi2Component c)
{
    return status2(layer_unsupported(c, "fmi2CancelStep",
                                     "fmi2DoStep never returns fmi2Pending (canRunAsynchronuously is false)"));
}

/* ---- Model Exchange (FMI 2.0 3.2) ---------------------------------------------------------- */
typedef struct {
    fmi2Boolean newDiscreteStatesNeeded;
    fmi2Boolean terminateSimulation;
    fmi2Boolean nominalsOfContinuousStatesChanged;
    fmi2Boolean valuesOfContinuousStatesChanged;
    fmi2Boolean nextEventTimeDefined;
    fmi2Real nextEventTime;
} fmi2EventInfo;

LAYER_EXPORT fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time)
{
    return status2(layer_me_set_time(c, "fmi2SetTime", time));
}

LAYER_EXPORT fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    return status2(layer_me_set_states(c, "fmi2SetContinuousStates", x, nx));
}

LAYER_EXPORT fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    return status2(layer_me_get_states(c, "fmi2GetContinuousStates", x, nx));
}

LAYER_EXPORT fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx)
{
    return status2(layer_me_get_nominals(c, "fmi2GetNominalsOfContinuousStates", x_nominal, nx));
}

LAYER_EXPORT fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx)
{
    return status2(layer_me_get_derivatives(c, "fmi2GetDerivatives", derivatives, nx));
}

LAYER_EXPORT fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni)
{
    return status2(layer_me_get_event_indicators(c, "fmi2GetEventIndicators", eventIndicators, ni));
}

LAYER_EXPORT fmi2Status fmi2EnterEventMode(fmi2Component c)
{
    return status2(layer_me_enter_event_mode(c, "fmi2EnterEventMode"));
}

LAYER_EXPORT fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo)
{
    int changed = 0;
    LayerStatus status;
    if (eventInfo == NULL) {
        layer_logf(c, LAYER_ERROR, "fmi2NewDiscreteStates: NULL eventInfo");
        return fmi2Error;
    }
    status = layer_me_update_discrete_states(c, "fmi2NewDiscreteStates", &changed);
    /* One update settles every mode: no further iteration, no time event (the model is autonomous). */
    eventInfo->newDiscreteStatesNeeded = 0;
    eventInfo->terminateSimulation = 0;
    eventInfo->nominalsOfContinuousStatesChanged = 0;
    eventInfo->valuesOfContinuousStatesChanged = changed ? 1 : 0;
    eventInfo->nextEventTimeDefined = 0;
    eventInfo->nextEventTime = 0.0;
    return status2(status);
}

LAYER_EXPORT fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c)
{
    return status2(layer_me_enter_continuous_time_mode(c, "fmi2EnterContinuousTimeMode"));
}

LAYER_EXPORT fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                                    fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation)
{
    int enter = 0, terminate = 0;
    LayerStatus status;
    (void)noSetFMUStatePriorToCurrentPoint;
    status = layer_me_completed_integrator_step(c, "fmi2CompletedIntegratorStep", &enter, &terminate);
    if (enterEventMode != NULL) *enterEventMode = enter;
    if (terminateSimulation != NULL) *terminateSimulation = terminate;
    return status2(status);
}

/* ---- status queries (FMI 2.0 4.2.3: a status the slave cannot give is fmi2Discard) ---- */
static fmi2Status not_available(fmi2Component c, const char *function, fmi2StatusKind kind)
{
    layer_logf(c, LAYER_DISCARD, "%s: status kind %d is not available (steps are synchronous)", function, (int)kind);
    return fmi2Discard;
}

LAYER_EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Status *value)
{
    LayerStatus last_step_status;
    if (value == NULL || layer_step_info(c, NULL, &last_step_status, NULL) != LAYER_OK) return fmi2Error;
    if (kind != fmi2DoStepStatus) return not_available(c, "fmi2GetStatus", kind);
    *value = status2(last_step_status);
    return fmi2OK;
}

LAYER_EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Real *value)
{
    double last_successful_time;
    if (value == NULL || layer_step_info(c, &last_successful_time, NULL, NULL) != LAYER_OK) return fmi2Error;
    if (kind != fmi2LastSuccessfulTime) return not_available(c, "fmi2GetRealStatus", kind);
    *value = last_successful_time;
    return fmi2OK;
}

LAYER_EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Integer *value)
{
    if (value == NULL || !layer_is_instance(c)) return fmi2Error;
    return not_available(c, "fmi2GetIntegerStatus", kind);
}

LAYER_EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Boolean *value)
{
    int terminated;
    if (value == NULL || layer_step_info(c, NULL, NULL, &terminated) != LAYER_OK) return fmi2Error;
    if (kind != fmi2Terminated) return not_available(c, "fmi2GetBooleanStatus", kind);
    *value = terminated;
    return fmi2OK;
}

LAYER_EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind kind, fmi2String *value)
{
    if (value == NULL || !layer_is_instance(c)) return fmi2Error;
    return not_available(c, "fmi2GetStringStatus", kind);
}
