/*
 * fmi3_shell.c: FMI 3.0 Co-Simulation adapter (static file, in the manner of
 * the Modelica Reference-FMUs). It maps the FMI 3.0 API onto the shared core
 * (fmu_core.c: instance, state machine, checks, logging, get/set, doStep,
 * FMU state); see fmu_core.h for the rules, including the error state.
 * What is FMI 3.0 only lives here: types and status codes, logMessage, the
 * doStep output arguments, and the many functions of other interface types,
 * variable types, clocks and events, which are present and answer fmi3Error
 * (get/set of a type without variables: a no-op for zero value references).
 */
#include <stdlib.h>

#include "fmi3Functions.h"
#include "config.h"
#include "fmu_core.h"

typedef char vr_size_check[(sizeof(fmi3ValueReference) == sizeof(fmu_vr_t)) ? 1 : -1];

/* the importer's logger, kept in the instance (the core's environment blob) */
typedef struct {
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
} Env3;

static fmi3Status map(fmu_status_t st)
{
    switch (st) {
    case FMU_OK: return fmi3OK;
    case FMU_WARNING: return fmi3Warning;
    case FMU_DISCARD: return fmi3Discard;
    case FMU_ERROR: return fmi3Error;
    default: return fmi3Fatal;
    }
}

static void logger3(const void* env, const char* name, fmu_status_t status, const char* category, const char* message)
{
    const Env3* e = (const Env3*)env;
    (void)name;
    if (e && e->log) e->log(e->env, map(status), category, message);
}

static void* alloc3(size_t n, size_t size) { return calloc(n, size); }
static void free3(void* p) { free(p); }

const char* fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    return map(fmu_set_debug_logging(instance, "fmi3SetDebugLogging", loggingOn != fmi3False, nCategories,
                                     categories));
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate)
{
    fmu_callbacks_t cb;
    Env3 env;
    (void)resourcePath;
    (void)visible;
    (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    env.env = instanceEnvironment;
    env.log = logMessage; /* may be NULL: then nothing is logged */
    cb.logger = logMessage ? logger3 : NULL;
    cb.alloc = alloc3;
    cb.free = free3;
    if (eventModeUsed || nRequiredIntermediateVariables > 0) {
        if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                                   "fmi3InstantiateCoSimulation: event mode and intermediate variables are not "
                                   "supported");
        return NULL;
    }
    return fmu_instantiate("fmi3InstantiateCoSimulation", instanceName, instantiationToken, &cb, &env, sizeof env,
                           loggingOn != fmi3False);
}

void fmi3FreeInstance(fmi3Instance instance) { fmu_free_instance(instance); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    fmu_status_t st;
    (void)toleranceDefined;
    (void)tolerance;
    st = fmu_setup_experiment(instance, "fmi3EnterInitializationMode", startTime, stopTimeDefined != fmi3False,
                              stopTime);
    if (st != FMU_OK) return map(st);
    return map(fmu_enter_initialization_mode(instance, "fmi3EnterInitializationMode"));
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    return map(fmu_exit_initialization_mode(instance, "fmi3ExitInitializationMode"));
}

fmi3Status fmi3Terminate(fmi3Instance instance) { return map(fmu_terminate(instance, "fmi3Terminate")); }
fmi3Status fmi3Reset(fmi3Instance instance) { return map(fmu_reset(instance, "fmi3Reset")); }

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues)
{
    return map(fmu_get_float64(instance, "fmi3GetFloat64", (const fmu_vr_t*)valueReferences, nValueReferences,
                               values, nValues));
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues)
{
    return map(fmu_set_float64(instance, "fmi3SetFloat64", (const fmu_vr_t*)valueReferences, nValueReferences,
                               values, nValues));
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean* eventHandlingNeeded, fmi3Boolean* terminateSimulation, fmi3Boolean* earlyReturn,
                      fmi3Float64* lastSuccessfulTime)
{
    fmu_status_t st;
    fmu_instance_t* inst = fmu_checked(instance, "fmi3DoStep", FMU_S_STEP_MODE, &st);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!inst) return map(st);
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime) {
        return map(fmu_fail(inst, "fmi3DoStep", "an output argument is NULL"));
    }
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    return map(fmu_do_step(instance, "fmi3DoStep", currentCommunicationPoint, communicationStepSize,
                           lastSuccessfulTime));
}

/* ---- FMU state (canGetAndSetFMUState, canSerializeFMUState) ---- */
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState* FMUState)
{
    return map(fmu_get_fmu_state(instance, "fmi3GetFMUState", FMUState));
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState)
{
    return map(fmu_set_fmu_state(instance, "fmi3SetFMUState", FMUState));
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState* FMUState)
{
    return map(fmu_free_fmu_state(instance, "fmi3FreeFMUState", FMUState));
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t* size)
{
    return map(fmu_serialized_size(instance, "fmi3SerializedFMUStateSize", FMUState, size));
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[], size_t size)
{
    return map(fmu_serialize(instance, "fmi3SerializeFMUState", FMUState, (unsigned char*)serializedState, size));
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size, fmi3FMUState* FMUState)
{
    return map(fmu_deserialize(instance, "fmi3DeserializeFMUState", (const unsigned char*)serializedState, size,
                               FMUState));
}

/* ---- everything else: present; types without variables answer as fmu_other_type, the rest with
 * fmi3Error (or NULL for other interface types) ---- */
fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment, fmi3LogMessageCallback logMessage)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn; (void)instanceEnvironment; (void)logMessage;
    return NULL; /* this FMU is Co-Simulation only */
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment, fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate, fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn; (void)instanceEnvironment; (void)logMessage; (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    return NULL; /* this FMU is Co-Simulation only */
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    return map(fmu_unsupported(instance, "fmi3EnterEventMode"));
}

/* get/set of the types this FMU has no variables of: a no-op for zero value references, else an error */
#define OTHER_GET(F, T) \
    fmi3Status F(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, \
                 T values[], size_t nValues) \
    { (void)valueReferences; (void)values; (void)nValues; return map(fmu_other_type(instance, #F, nValueReferences)); }
#define OTHER_SET(F, T) \
    fmi3Status F(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, \
                 const T values[], size_t nValues) \
    { (void)valueReferences; (void)values; (void)nValues; return map(fmu_other_type(instance, #F, nValueReferences)); }
#define OTHER_BINARY_GET(F) \
    fmi3Status F(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, \
                 size_t valueSizes[], fmi3Binary values[], size_t nValues) \
    { (void)valueReferences; (void)valueSizes; (void)values; (void)nValues; \
      return map(fmu_other_type(instance, #F, nValueReferences)); }
#define OTHER_BINARY_SET(F) \
    fmi3Status F(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, \
                 const size_t valueSizes[], const fmi3Binary values[], size_t nValues) \
    { (void)valueReferences; (void)valueSizes; (void)values; (void)nValues; \
      return map(fmu_other_type(instance, #F, nValueReferences)); }
#define OTHER_CLOCK_GET(F) \
    fmi3Status F(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, \
                 fmi3Clock values[]) \
    { (void)valueReferences; (void)values; return map(fmu_other_type(instance, #F, nValueReferences)); }
#define OTHER_CLOCK_SET(F) \
    fmi3Status F(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, \
                 const fmi3Clock values[]) \
    { (void)valueReferences; (void)values; return map(fmu_other_type(instance, #F, nValueReferences)); }

OTHER_GET(fmi3GetFloat32, fmi3Float32)
OTHER_GET(fmi3GetInt8, fmi3Int8)
OTHER_GET(fmi3GetUInt8, fmi3UInt8)
OTHER_GET(fmi3GetInt16, fmi3Int16)
OTHER_GET(fmi3GetUInt16, fmi3UInt16)
OTHER_GET(fmi3GetInt32, fmi3Int32)
OTHER_GET(fmi3GetUInt32, fmi3UInt32)
OTHER_GET(fmi3GetInt64, fmi3Int64)
OTHER_GET(fmi3GetUInt64, fmi3UInt64)
OTHER_GET(fmi3GetBoolean, fmi3Boolean)
OTHER_GET(fmi3GetString, fmi3String)
OTHER_BINARY_GET(fmi3GetBinary)
OTHER_CLOCK_GET(fmi3GetClock)
OTHER_SET(fmi3SetFloat32, fmi3Float32)
OTHER_SET(fmi3SetInt8, fmi3Int8)
OTHER_SET(fmi3SetUInt8, fmi3UInt8)
OTHER_SET(fmi3SetInt16, fmi3Int16)
OTHER_SET(fmi3SetUInt16, fmi3UInt16)
OTHER_SET(fmi3SetInt32, fmi3Int32)
OTHER_SET(fmi3SetUInt32, fmi3UInt32)
OTHER_SET(fmi3SetInt64, fmi3Int64)
OTHER_SET(fmi3SetUInt64, fmi3UInt64)
OTHER_SET(fmi3SetBoolean, fmi3Boolean)
OTHER_SET(fmi3SetString, fmi3String)
OTHER_BINARY_SET(fmi3SetBinary)
OTHER_CLOCK_SET(fmi3SetClock)
fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference, size_t* nDependencies)
{
    (void)valueReference; (void)nDependencies;
    return map(fmu_unsupported(instance, "fmi3GetNumberOfVariableDependencies"));
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent, size_t elementIndicesOfDependent[], fmi3ValueReference independents[], size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[], size_t nDependencies)
{
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents; (void)dependencyKinds; (void)nDependencies;
    return map(fmu_unsupported(instance, "fmi3GetVariableDependencies"));
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity; (void)nSensitivity;
    return map(fmu_unsupported(instance, "fmi3GetDirectionalDerivative"));
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity; (void)nSensitivity;
    return map(fmu_unsupported(instance, "fmi3GetAdjointDerivative"));
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
{
    return map(fmu_unsupported(instance, "fmi3EnterConfigurationMode"));
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
{
    return map(fmu_unsupported(instance, "fmi3ExitConfigurationMode"));
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[])
{
    (void)valueReferences; (void)nValueReferences; (void)intervals; (void)qualifiers;
    return map(fmu_unsupported(instance, "fmi3GetIntervalDecimal"));
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions; (void)qualifiers;
    return map(fmu_unsupported(instance, "fmi3GetIntervalFraction"));
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Float64 shifts[])
{
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    return map(fmu_unsupported(instance, "fmi3GetShiftDecimal"));
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return map(fmu_unsupported(instance, "fmi3GetShiftFraction"));
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Float64 intervals[])
{
    (void)valueReferences; (void)nValueReferences; (void)intervals;
    return map(fmu_unsupported(instance, "fmi3SetIntervalDecimal"));
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return map(fmu_unsupported(instance, "fmi3SetIntervalFraction"));
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Float64 shifts[])
{
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    return map(fmu_unsupported(instance, "fmi3SetShiftDecimal"));
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return map(fmu_unsupported(instance, "fmi3SetShiftFraction"));
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance)
{
    return map(fmu_unsupported(instance, "fmi3EvaluateDiscreteStates"));
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean* discreteStatesNeedUpdate, fmi3Boolean* terminateSimulation, fmi3Boolean* nominalsOfContinuousStatesChanged, fmi3Boolean* valuesOfContinuousStatesChanged, fmi3Boolean* nextEventTimeDefined, fmi3Float64* nextEventTime)
{
    (void)discreteStatesNeedUpdate; (void)terminateSimulation; (void)nominalsOfContinuousStatesChanged; (void)valuesOfContinuousStatesChanged; (void)nextEventTimeDefined; (void)nextEventTime;
    return map(fmu_unsupported(instance, "fmi3UpdateDiscreteStates"));
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance)
{
    return map(fmu_unsupported(instance, "fmi3EnterContinuousTimeMode"));
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean* enterEventMode, fmi3Boolean* terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    return map(fmu_unsupported(instance, "fmi3CompletedIntegratorStep"));
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    (void)time;
    return map(fmu_unsupported(instance, "fmi3SetTime"));
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[], size_t nContinuousStates)
{
    (void)continuousStates; (void)nContinuousStates;
    return map(fmu_unsupported(instance, "fmi3SetContinuousStates"));
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[], size_t nContinuousStates)
{
    (void)derivatives; (void)nContinuousStates;
    return map(fmu_unsupported(instance, "fmi3GetContinuousStateDerivatives"));
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators)
{
    (void)eventIndicators; (void)nEventIndicators;
    return map(fmu_unsupported(instance, "fmi3GetEventIndicators"));
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates)
{
    (void)continuousStates; (void)nContinuousStates;
    return map(fmu_unsupported(instance, "fmi3GetContinuousStates"));
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates)
{
    (void)nominals; (void)nContinuousStates;
    return map(fmu_unsupported(instance, "fmi3GetNominalsOfContinuousStates"));
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t* nEventIndicators)
{
    (void)nEventIndicators;
    return map(fmu_unsupported(instance, "fmi3GetNumberOfEventIndicators"));
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t* nContinuousStates)
{
    (void)nContinuousStates;
    return map(fmu_unsupported(instance, "fmi3GetNumberOfContinuousStates"));
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{
    return map(fmu_unsupported(instance, "fmi3EnterStepMode"));
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)orders; (void)values; (void)nValues;
    return map(fmu_unsupported(instance, "fmi3GetOutputDerivatives"));
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference, fmi3Float64 activationTime)
{
    (void)clockReference; (void)activationTime;
    return map(fmu_unsupported(instance, "fmi3ActivateModelPartition"));
}
