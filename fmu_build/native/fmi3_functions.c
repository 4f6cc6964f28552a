/*
 * fmi3_functions.c -- the FMI 3.0 API of our FMUs, co-simulation and (for a slave that offers it)
 * Model Exchange: every function translates the call and its status onto the shared core
 * (slave_core.h), and does nothing else.
 *
 * Built with the core's slave_*.c and python_runtime.c into binaries/x86_64-linux/<modelIdentifier>.so
 * (fmu_build/native_shim.py, fmu_build/fmi3_build.py), against the standard's own headers
 * (fmi3Functions.h, as the fmpy package ships them): the compiler checks every signature here
 * against the standard's.
 *
 * What the modelDescription declares, and so what is served: co-simulation (or, in
 * HydraulicArmME.fmu, Model Exchange with its event mode: the calls below whose instance was
 * instantiated for it go to the core's layer_me_*), co-simulation without event
 * mode (hasEventMode="false": fmi3InstantiateCoSimulation refuses eventModeUsed), early return
 * or intermediate update (DoStep never returns early), scalar variables of the types the slaves
 * use (Float64, Int32, Boolean, String; a call of another type names its value reference),
 * FMU state get/set/serialize, and the independent variable `time`, which the core serves
 * (fmi3GetFloat64 gives the current time; resources/INDEPENDENT_VARIABLE_FILE names it).
 * docs/interop.md, "FMI 3.0 calls checked against the standard", says what each call does.
 */
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>

#include "fmi3Functions.h"
#include "slave_core.h"

/* Found in the binary by fmu_build (the FMI 3.0 layer is installed). */
LAYER_MARKER_ATTRIBUTES static const char LAYER_MARKER[] = "hydroarm-fmi3-slave-layer 1";

/* The file in resources/ that names the independent variable (time), which the core serves:
 * fmu_build/fmi3_build.py's INDEPENDENT_VARIABLE_FILE writes it. */
#define INDEPENDENT_VARIABLE_FILE "fmi3_independent_variable.txt"

/* The core's statuses are numbered as fmi3Status. */
static fmi3Status status3(LayerStatus status) { return (fmi3Status)status; }

/* ------------------------------------------------------------------------------------------ */
/* Logging: fmi3LogMessageCallback takes the message itself (no format, no instance name)      */
/* ------------------------------------------------------------------------------------------ */
typedef struct {
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback log_message;
} Host;

static void host_log(void *data, const char *instance_name, LayerStatus status, const char *category,
                     const char *message)
{
    const Host *host = data;
    if (host == NULL || host->log_message == NULL) {
        fprintf(stderr, "[fmi3_slave_layer] %s: %s\n", instance_name ? instance_name : "", message);
        return;
    }
    host->log_message(host->environment, status3(status), category, message);
}

/* ------------------------------------------------------------------------------------------ */
/* Instances                                                                                  */
/* ------------------------------------------------------------------------------------------ */
FMI3_Export const char *fmi3GetVersion(void) { return fmi3Version; }

/* The host record an instance logs through, or NULL (out_of_memory logged) without memory. */
static Host *new_host(fmi3String instanceName, fmi3InstanceEnvironment instanceEnvironment,
                      fmi3LogMessageCallback logMessage, const char *out_of_memory)
{
    Host *host = malloc(sizeof *host);
    if (host == NULL) {
        Host stack_host = {instanceEnvironment, logMessage};
        host_log(&stack_host, instanceName, LAYER_ERROR, "logStatusError", out_of_memory);
        return NULL;
    }
    host->environment = instanceEnvironment;
    host->log_message = logMessage;
    return host;
}

/* Both interfaces' instantiation through the layer; model_exchange: the core refuses a slave
   that does not offer the interface asked for. */
static fmi3Instance instantiate_interface(Host *host, const char *function, fmi3String instanceName,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          int model_exchange)
{
    LayerInstantiation args;
    args.function = function;
    args.instance_name = instanceName;
    args.resource_location = resourcePath;
    args.resource_argument = "resourcePath";
    args.resource_location_is_path = 1;
    args.visible = visible;
    args.logging_on = loggingOn;
    args.logger = host_log;
    args.host = host;
    args.independent_variable_file = INDEPENDENT_VARIABLE_FILE;
    args.model_exchange = model_exchange;
    return layer_instantiate(&args);
}

FMI3_Export fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                                     fmi3String resourcePath, fmi3Boolean visible,
                                                     fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                                     fmi3Boolean earlyReturnAllowed,
                                                     const fmi3ValueReference requiredIntermediateVariables[],
                                                     size_t nRequiredIntermediateVariables,
                                                     fmi3InstanceEnvironment instanceEnvironment,
                                                     fmi3LogMessageCallback logMessage,
                                                     fmi3IntermediateUpdateCallback intermediateUpdate)
{
    Host *host;
    (void)instantiationToken; /* pythonfmu's GUIDs are per build; the host checks them against the XML */
    (void)earlyReturnAllowed; /* allowed, never done: DoStep always completes its step */
    (void)requiredIntermediateVariables, (void)nRequiredIntermediateVariables, (void)intermediateUpdate;

    host = new_host(instanceName, instanceEnvironment, logMessage, "fmi3InstantiateCoSimulation: out of memory");
    if (host == NULL)
        return NULL;
    if (eventModeUsed) {
        host_log(host, instanceName, LAYER_ERROR, "logStatusError",
                 "fmi3InstantiateCoSimulation: eventModeUsed must be false (this FMU has hasEventMode=\"false\")");
        free(host);
        return NULL;
    }
    return instantiate_interface(host, "fmi3InstantiateCoSimulation", instanceName, resourcePath, visible, loggingOn, 0);
}

FMI3_Export fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                                      fmi3String resourcePath, fmi3Boolean visible,
                                                      fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                                      fmi3LogMessageCallback logMessage)
{
    Host *host;
    (void)instantiationToken; /* pythonfmu's GUIDs are per build; the host checks them against the XML */
    host = new_host(instanceName, instanceEnvironment, logMessage, "fmi3InstantiateModelExchange: out of memory");
    if (host == NULL)
        return NULL;
    return instantiate_interface(host, "fmi3InstantiateModelExchange", instanceName, resourcePath, visible, loggingOn, 1);
}

FMI3_Export fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                                           fmi3String resourcePath, fmi3Boolean visible,
                                                           fmi3Boolean loggingOn,
                                                           fmi3InstanceEnvironment instanceEnvironment,
                                                           fmi3LogMessageCallback logMessage,
                                                           fmi3ClockUpdateCallback clockUpdate,
                                                           fmi3LockPreemptionCallback lockPreemption,
                                                           fmi3UnlockPreemptionCallback unlockPreemption)
{
    Host host = {instanceEnvironment, logMessage};
    (void)instantiationToken, (void)resourcePath, (void)visible, (void)loggingOn;
    (void)clockUpdate, (void)lockPreemption, (void)unlockPreemption;
    host_log(&host, instanceName, LAYER_ERROR, "logStatusError",
             "fmi3InstantiateScheduledExecution: this FMU supports co-simulation only");
    return NULL;
}

FMI3_Export void fmi3FreeInstance(fmi3Instance instance) { layer_free_instance(instance); }

FMI3_Export fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                                           const fmi3String categories[])
{
    return status3(layer_set_debug_logging(instance, "fmi3SetDebugLogging", loggingOn, nCategories, categories));
}

/* FMI 3.0 hands the experiment over with the entry into initialization (FMI 2.0's
 * fmi2SetupExperiment + fmi2EnterInitializationMode). */
FMI3_Export fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                                   fmi3Float64 tolerance, fmi3Float64 startTime,
                                                   fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    const char *function = "fmi3EnterInitializationMode";
    LayerStatus setup = layer_setup_experiment(instance, function, toleranceDefined, tolerance, startTime,
                                               stopTimeDefined, stopTime);
    LayerStatus enter;
    if (setup > LAYER_WARNING) return status3(setup);
    enter = layer_enter_initialization(instance, function);
    return status3(enter > setup ? enter : setup);
}

FMI3_Export fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    return status3(layer_exit_initialization(instance, "fmi3ExitInitializationMode"));
}

FMI3_Export fmi3Status fmi3Terminate(fmi3Instance instance) { return status3(layer_terminate(instance, "fmi3Terminate")); }

FMI3_Export fmi3Status fmi3Reset(fmi3Instance instance) { return status3(layer_reset(instance, "fmi3Reset")); }

FMI3_Export fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                                  fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                  fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                                  fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    LayerStatus status;
    double last_time;
    int terminated;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!layer_is_instance(instance)) return fmi3Error;
    if (eventHandlingNeeded == NULL || terminateSimulation == NULL || earlyReturn == NULL || lastSuccessfulTime == NULL) {
        layer_logf(instance, LAYER_ERROR, "fmi3DoStep: NULL eventHandlingNeeded, terminateSimulation, earlyReturn "
                   "or lastSuccessfulTime pointer");
        return fmi3Error;
    }
    if (!(communicationStepSize > 0.0)) { /* FMI 3.0 4.2.1: "must be > 0.0" */
        layer_logf(instance, LAYER_ERROR, "fmi3DoStep: communicationStepSize = %.17g s at t = %.17g s: it must be "
                   "larger than 0", communicationStepSize, currentCommunicationPoint);
        return fmi3Error;
    }
    status = layer_do_step(instance, "fmi3DoStep", currentCommunicationPoint, communicationStepSize);
    layer_step_info(instance, &last_time, NULL, &terminated);
    *eventHandlingNeeded = fmi3False; /* no event mode */
    *earlyReturn = fmi3False;         /* every step is completed or refused whole */
    *terminateSimulation = terminated ? fmi3True : fmi3False;
    *lastSuccessfulTime = last_time;
    return status3(status);
}

/* ---- values -------------------------------------------------------------------------------- */
/* Every variable is a scalar: as many values as value references. */
#define CHECK_SCALARS(function)                                                                              \
    if (nValues != nValueReferences) {                                                                       \
        if (!layer_is_instance(instance)) return fmi3Error;                                                  \
        layer_logf(instance, LAYER_ERROR, "%s: nValues = %zu for %zu value references (every variable of this " \
                   "FMU is a scalar)", function, nValues, nValueReferences);                                 \
        return fmi3Error;                                                                                    \
    }

#define GET_SET(Name, Type, Kind)                                                                             \
    FMI3_Export fmi3Status fmi3Get##Name(fmi3Instance instance, const fmi3ValueReference valueReferences[],   \
                                         size_t nValueReferences, Type values[], size_t nValues)              \
    {                                                                                                         \
        CHECK_SCALARS("fmi3Get" #Name);                                                                       \
        return status3(layer_get(instance, "fmi3Get" #Name, Kind, valueReferences, nValueReferences, (void *)values)); \
    }                                                                                                         \
    FMI3_Export fmi3Status fmi3Set##Name(fmi3Instance instance, const fmi3ValueReference valueReferences[],   \
                                         size_t nValueReferences, const Type values[], size_t nValues)        \
    {                                                                                                         \
        CHECK_SCALARS("fmi3Set" #Name);                                                                       \
        return status3(layer_set(instance, "fmi3Set" #Name, Kind, valueReferences, nValueReferences,          \
                                 (const void *)values));                                                      \
    }

GET_SET(Float64, fmi3Float64, LAYER_FLOAT64)
GET_SET(Int32, fmi3Int32, LAYER_INT32)
GET_SET(Boolean, fmi3Boolean, LAYER_BOOLEAN_BYTE)
GET_SET(String, fmi3String, LAYER_STRING)

/* The types no variable of this FMU has: any value reference given is not one of its. */
static fmi3Status no_such_type(fmi3Instance instance, const char *function, const fmi3ValueReference vr[], size_t nvr)
{
    if (!layer_is_instance(instance)) return fmi3Error;
    if (nvr == 0) return fmi3OK;
    if (vr == NULL) {
        layer_logf(instance, LAYER_ERROR, "%s: NULL array for %zu value references", function, nvr);
    } else {
        layer_logf(instance, LAYER_ERROR, "%s: value reference %u is not a variable of this type (this FMU has "
                   "Float64, Int32, Boolean and String variables only)", function, (unsigned)vr[0]);
    }
    return fmi3Error;
}

#define NO_SUCH_TYPE(Name, Type)                                                                              \
    FMI3_Export fmi3Status fmi3Get##Name(fmi3Instance instance, const fmi3ValueReference valueReferences[],   \
                                         size_t nValueReferences, Type values[], size_t nValues)              \
    {                                                                                                         \
        (void)values, (void)nValues;                                                                          \
        return no_such_type(instance, "fmi3Get" #Name, valueReferences, nValueReferences);                   \
    }                                                                                                         \
    FMI3_Export fmi3Status fmi3Set##Name(fmi3Instance instance, const fmi3ValueReference valueReferences[],   \
                                         size_t nValueReferences, const Type values[], size_t nValues)        \
    {                                                                                                         \
        (void)values, (void)nValues;                                                                          \
        return no_such_type(instance, "fmi3Set" #Name, valueReferences, nValueReferences);                   \
    }

NO_SUCH_TYPE(Float32, fmi3Float32)
NO_SUCH_TYPE(Int8, fmi3Int8)
NO_SUCH_TYPE(UInt8, fmi3UInt8)
NO_SUCH_TYPE(Int16, fmi3Int16)
NO_SUCH_TYPE(UInt16, fmi3UInt16)
NO_SUCH_TYPE(UInt32, fmi3UInt32)
NO_SUCH_TYPE(Int64, fmi3Int64)
NO_SUCH_TYPE(UInt64, fmi3UInt64)

FMI3_Export fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                     size_t nValueReferences, size_t valueSizes[], fmi3Binary values[], size_t nValues)
{
    (void)valueSizes, (void)values, (void)nValues;
    return no_such_type(instance, "fmi3GetBinary", valueReferences, nValueReferences);
}

FMI3_Export fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                     size_t nValueReferences, const size_t valueSizes[], const fmi3Binary values[],
                                     size_t nValues)
{
    (void)valueSizes, (void)values, (void)nValues;
    return no_such_type(instance, "fmi3SetBinary", valueReferences, nValueReferences);
}

FMI3_Export fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, fmi3Clock values[])
{
    (void)values;
    return no_such_type(instance, "fmi3GetClock", valueReferences, nValueReferences);
}

FMI3_Export fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Clock values[])
{
    (void)values;
    return no_such_type(instance, "fmi3SetClock", valueReferences, nValueReferences);
}

/* ---- FMU state ----------------------------------------------------------------------------- */
FMI3_Export fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    return status3(layer_get_state(instance, "fmi3GetFMUState", FMUState));
}

FMI3_Export fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState)
{
    return status3(layer_set_state(instance, "fmi3SetFMUState", FMUState));
}

FMI3_Export fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    return status3(layer_free_state(instance, "fmi3FreeFMUState", FMUState));
}

FMI3_Export fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size)
{
    return status3(layer_serialized_state_size(instance, "fmi3SerializedFMUStateSize", FMUState, size));
}

FMI3_Export fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                             size_t size)
{
    return status3(layer_serialize_state(instance, "fmi3SerializeFMUState", FMUState, (char *)serializedState, size));
}

FMI3_Export fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                               fmi3FMUState *FMUState)
{
    return status3(layer_deserialize_state(instance, "fmi3DeserializeFMUState", (const char *)serializedState, size,
                                           FMUState));
}

/* ---- what this FMU does not do (its modelDescription says so) ------------------------- */
#define UNSUPPORTED(function, why) return status3(layer_unsupported(instance, function, why))

FMI3_Export fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    if (layer_is_model_exchange(instance)) return status3(layer_me_enter_event_mode(instance, "fmi3EnterEventMode"));
    UNSUPPORTED("fmi3EnterEventMode", "hasEventMode is false");
}

FMI3_Export fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{
    UNSUPPORTED("fmi3EnterStepMode", "there is no event mode to leave (hasEventMode is false)");
}

FMI3_Export fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
{
    UNSUPPORTED("fmi3EnterConfigurationMode", "this FMU has no structural parameters");
}

FMI3_Export fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
{
    UNSUPPORTED("fmi3ExitConfigurationMode", "this FMU has no structural parameters");
}

FMI3_Export fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                                           size_t *nDependencies)
{
    (void)valueReference, (void)nDependencies;
    UNSUPPORTED("fmi3GetNumberOfVariableDependencies", "providesPerElementDependencies is false");
}

FMI3_Export fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                                   size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                                   size_t elementIndicesOfIndependents[],
                                                   fmi3DependencyKind dependencyKinds[], size_t nDependencies)
{
    (void)dependent, (void)elementIndicesOfDependent, (void)independents, (void)elementIndicesOfIndependents;
    (void)dependencyKinds, (void)nDependencies;
    UNSUPPORTED("fmi3GetVariableDependencies", "providesPerElementDependencies is false");
}

FMI3_Export fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                                    size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
                                                    const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[],
                                                    size_t nSensitivity)
{
    (void)unknowns, (void)nUnknowns, (void)knowns, (void)nKnowns, (void)seed, (void)nSeed, (void)sensitivity;
    (void)nSensitivity;
    UNSUPPORTED("fmi3GetDirectionalDerivative", "providesDirectionalDerivatives is false");
}

FMI3_Export fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                                size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
                                                const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[],
                                                size_t nSensitivity)
{
    (void)unknowns, (void)nUnknowns, (void)knowns, (void)nKnowns, (void)seed, (void)nSeed, (void)sensitivity;
    (void)nSensitivity;
    UNSUPPORTED("fmi3GetAdjointDerivative", "providesAdjointDerivatives is false");
}

FMI3_Export fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                                size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                                size_t nValues)
{
    (void)valueReferences, (void)nValueReferences, (void)orders, (void)values, (void)nValues;
    UNSUPPORTED("fmi3GetOutputDerivatives", "maxOutputDerivativeOrder is 0");
}

/* Clocks: this FMU has none. */
FMI3_Export fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                              size_t nValueReferences, fmi3Float64 intervals[],
                                              fmi3IntervalQualifier qualifiers[])
{
    (void)intervals, (void)qualifiers;
    return no_such_type(instance, "fmi3GetIntervalDecimal", valueReferences, nValueReferences);
}

FMI3_Export fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                               size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                               fmi3IntervalQualifier qualifiers[])
{
    (void)counters, (void)resolutions, (void)qualifiers;
    return no_such_type(instance, "fmi3GetIntervalFraction", valueReferences, nValueReferences);
}

FMI3_Export fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                           size_t nValueReferences, fmi3Float64 shifts[])
{
    (void)shifts;
    return no_such_type(instance, "fmi3GetShiftDecimal", valueReferences, nValueReferences);
}

FMI3_Export fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                            size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[])
{
    (void)counters, (void)resolutions;
    return no_such_type(instance, "fmi3GetShiftFraction", valueReferences, nValueReferences);
}

FMI3_Export fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                              size_t nValueReferences, const fmi3Float64 intervals[])
{
    (void)intervals;
    return no_such_type(instance, "fmi3SetIntervalDecimal", valueReferences, nValueReferences);
}

FMI3_Export fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                               size_t nValueReferences, const fmi3UInt64 counters[],
                                               const fmi3UInt64 resolutions[])
{
    (void)counters, (void)resolutions;
    return no_such_type(instance, "fmi3SetIntervalFraction", valueReferences, nValueReferences);
}

FMI3_Export fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                           size_t nValueReferences, const fmi3Float64 shifts[])
{
    (void)shifts;
    return no_such_type(instance, "fmi3SetShiftDecimal", valueReferences, nValueReferences);
}

FMI3_Export fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                            size_t nValueReferences, const fmi3UInt64 counters[],
                                            const fmi3UInt64 resolutions[])
{
    (void)counters, (void)resolutions;
    return no_such_type(instance, "fmi3SetShiftFraction", valueReferences, nValueReferences);
}

FMI3_Export fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance)
{
    UNSUPPORTED("fmi3EvaluateDiscreteStates", "providesEvaluateDiscreteStates is false");
}

FMI3_Export fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                                fmi3Boolean *terminateSimulation,
                                                fmi3Boolean *nominalsOfContinuousStatesChanged,
                                                fmi3Boolean *valuesOfContinuousStatesChanged,
                                                fmi3Boolean *nextEventTimeDefined, fmi3Float64 *nextEventTime)
{
    if (layer_is_model_exchange(instance)) {
        int changed = 0;
        LayerStatus status = layer_me_update_discrete_states(instance, "fmi3UpdateDiscreteStates", &changed);
        /* One update settles every mode; the model is autonomous (no time events). */
        if (discreteStatesNeedUpdate != NULL) *discreteStatesNeedUpdate = false;
        if (terminateSimulation != NULL) *terminateSimulation = false;
        if (nominalsOfContinuousStatesChanged != NULL) *nominalsOfContinuousStatesChanged = false;
        if (valuesOfContinuousStatesChanged != NULL) *valuesOfContinuousStatesChanged = changed != 0;
        if (nextEventTimeDefined != NULL) *nextEventTimeDefined = false;
        if (nextEventTime != NULL) *nextEventTime = 0.0;
        return status3(status);
    }
    (void)discreteStatesNeedUpdate, (void)terminateSimulation, (void)nominalsOfContinuousStatesChanged;
    (void)valuesOfContinuousStatesChanged, (void)nextEventTimeDefined, (void)nextEventTime;
    UNSUPPORTED("fmi3UpdateDiscreteStates", "hasEventMode is false");
}

/* Model Exchange: served for an instance instantiated for it (HydraulicArmME.fmu), else refused
 * as before. Scheduled execution: not this FMU's interface. */
#define CO_SIMULATION_ONLY(function) UNSUPPORTED(function, "this FMU supports co-simulation only")
#define MODEL_EXCHANGE(function, call)                                  \
    if (!layer_is_model_exchange(instance)) CO_SIMULATION_ONLY(function); \
    return status3(call)

FMI3_Export fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance)
{
    MODEL_EXCHANGE("fmi3EnterContinuousTimeMode", layer_me_enter_continuous_time_mode(instance, "fmi3EnterContinuousTimeMode"));
}

FMI3_Export fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                                   fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation)
{
    int enter = 0, terminate = 0;
    LayerStatus status;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!layer_is_model_exchange(instance)) CO_SIMULATION_ONLY("fmi3CompletedIntegratorStep");
    status = layer_me_completed_integrator_step(instance, "fmi3CompletedIntegratorStep", &enter, &terminate);
    if (enterEventMode != NULL) *enterEventMode = enter != 0;
    if (terminateSimulation != NULL) *terminateSimulation = terminate != 0;
    return status3(status);
}

FMI3_Export fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    MODEL_EXCHANGE("fmi3SetTime", layer_me_set_time(instance, "fmi3SetTime", time));
}

FMI3_Export fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                               size_t nContinuousStates)
{
    MODEL_EXCHANGE("fmi3SetContinuousStates",
                   layer_me_set_states(instance, "fmi3SetContinuousStates", continuousStates, nContinuousStates));
}

FMI3_Export fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                                         size_t nContinuousStates)
{
    MODEL_EXCHANGE("fmi3GetContinuousStateDerivatives",
                   layer_me_get_derivatives(instance, "fmi3GetContinuousStateDerivatives", derivatives, nContinuousStates));
}

FMI3_Export fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators)
{
    MODEL_EXCHANGE("fmi3GetEventIndicators",
                   layer_me_get_event_indicators(instance, "fmi3GetEventIndicators", eventIndicators, nEventIndicators));
}

FMI3_Export fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[],
                                               size_t nContinuousStates)
{
    MODEL_EXCHANGE("fmi3GetContinuousStates",
                   layer_me_get_states(instance, "fmi3GetContinuousStates", continuousStates, nContinuousStates));
}

FMI3_Export fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                                         size_t nContinuousStates)
{
    MODEL_EXCHANGE("fmi3GetNominalsOfContinuousStates",
                   layer_me_get_nominals(instance, "fmi3GetNominalsOfContinuousStates", nominals, nContinuousStates));
}

FMI3_Export fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators)
{
    MODEL_EXCHANGE("fmi3GetNumberOfEventIndicators",
                   layer_me_sizes(instance, "fmi3GetNumberOfEventIndicators", NULL, nEventIndicators));
}

FMI3_Export fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates)
{
    MODEL_EXCHANGE("fmi3GetNumberOfContinuousStates",
                   layer_me_sizes(instance, "fmi3GetNumberOfContinuousStates", nContinuousStates, NULL));
}

FMI3_Export fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                                  fmi3Float64 activationTime)
{
    (void)clockReference, (void)activationTime;
    CO_SIMULATION_ONLY("fmi3ActivateModelPartition");
}
