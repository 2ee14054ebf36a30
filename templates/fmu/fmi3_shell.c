/*
 * fmi3_shell.c: FMI 3.0 Co-Simulation shell (static file, in the manner of the
 * Modelica Reference-FMUs). Same rules as fmi2_shell.c: every call checks the
 * instance, the state machine and its arguments (including nValues against the
 * number of value references); misuse returns fmi3Error with a message through
 * logMessage; a failed step moves the instance to the error state. Functions
 * of other interface types or variable types are present and answer fmi3Error.
 * The model-specific part is in model.c (generated) behind fmu_model.h.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "config.h"
#include "fmu_model.h"

typedef enum {
    S_INSTANTIATED = 1 << 0,
    S_INIT_MODE = 1 << 1,
    S_STEP_MODE = 1 << 2,
    S_TERMINATED = 1 << 3,
    S_ERROR = 1 << 4
} State;

#define S_ANY (S_INSTANTIATED | S_INIT_MODE | S_STEP_MODE | S_TERMINATED | S_ERROR)
#define S_ALIVE (S_INSTANTIATED | S_INIT_MODE | S_STEP_MODE | S_TERMINATED)

static const char* const CATEGORIES[] = {"logEvents", "logStatusWarning", "logStatusError", "logAll"};
#define N_CATEGORIES 4
#define CAT_EVENTS 0
#define CAT_ERROR 2

typedef struct {
    char name[128];
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    State state;
    unsigned int log_mask;
    double time;
    model_data_t* data;
    unsigned int magic;
} Instance;

#define MAGIC 0x4D424433u

static void log_msg(Instance* inst, fmi3Status status, int category, const char* fmt, ...)
{
    char buf[512];
    va_list ap;
    if (!inst || !inst->log) return;
    if (!(inst->log_mask & (1u << category)) && !(inst->log_mask & (1u << 3))) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    inst->log(inst->env, status, CATEGORIES[category], buf);
}

static fmi3Status fail(Instance* inst, const char* fn, const char* fmt, const char* detail)
{
    char buf[400];
    snprintf(buf, sizeof buf, fmt, detail ? detail : "");
    log_msg(inst, fmi3Error, CAT_ERROR, "%s: %s", fn, buf);
    return fmi3Error;
}

static Instance* checked(fmi3Instance c, const char* fn, unsigned int allowed, fmi3Status* status)
{
    Instance* inst = (Instance*)c;
    *status = fmi3OK;
    if (!inst || inst->magic != MAGIC) {
        *status = fmi3Error;
        return NULL;
    }
    if (!(inst->state & allowed)) {
        static const char* const names[] = {"instantiated", "initialization mode", "step mode", "terminated",
                                            "error"};
        unsigned int i = 0;
        while (i < 5 && !(inst->state & (1u << i))) i++;
        fail(inst, fn, "not allowed in state '%s'", i < 5 ? names[i] : "?");
        *status = fmi3Error;
        return NULL;
    }
    return inst;
}

static fmi3Status unsupported(fmi3Instance c, const char* fn)
{
    fmi3Status st;
    Instance* inst = checked(c, fn, S_ANY, &st);
    if (!inst) return st;
    return fail(inst, fn, "not supported by this FMU%s", "");
}

const char* fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    fmi3Status st;
    size_t i;
    unsigned int mask = 0;
    Instance* inst = checked(instance, "fmi3SetDebugLogging", S_ANY, &st);
    if (!inst) return st;
    if (nCategories > 0 && !categories) return fail(inst, "fmi3SetDebugLogging", "categories is NULL%s", "");
    for (i = 0; i < nCategories; ++i) {
        int k, found = -1;
        if (!categories[i]) return fail(inst, "fmi3SetDebugLogging", "category %s is NULL", "");
        for (k = 0; k < N_CATEGORIES; ++k) {
            if (strcmp(categories[i], CATEGORIES[k]) == 0) found = k;
        }
        if (found < 0) return fail(inst, "fmi3SetDebugLogging", "unknown log category '%s'", categories[i]);
        mask |= 1u << found;
    }
    if (!loggingOn) inst->log_mask = 0;
    else inst->log_mask = nCategories ? mask : ((1u << N_CATEGORIES) - 1u);
    return fmi3OK;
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
    Instance* inst;
    (void)resourcePath;
    (void)visible;
    (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    if (!instanceName || !instanceName[0]) {
        if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                                   "fmi3InstantiateCoSimulation: missing instance name");
        return NULL;
    }
    if (!instantiationToken || strcmp(instantiationToken, MODEL_GUID) != 0) {
        if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                                   "fmi3InstantiateCoSimulation: instantiation token does not match");
        return NULL;
    }
    if (eventModeUsed || nRequiredIntermediateVariables > 0) {
        if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                                   "fmi3InstantiateCoSimulation: event mode and intermediate variables are not "
                                   "supported");
        return NULL;
    }
    inst = (Instance*)calloc(1, sizeof(Instance));
    if (!inst) return NULL;
    inst->data = (model_data_t*)calloc(1, model_data_size());
    if (!inst->data) {
        free(inst);
        return NULL;
    }
    snprintf(inst->name, sizeof inst->name, "%s", instanceName);
    inst->env = instanceEnvironment;
    inst->log = logMessage; /* may be NULL: then nothing is logged */
    inst->state = S_INSTANTIATED;
    inst->log_mask = loggingOn ? ((1u << N_CATEGORIES) - 1u) : (1u << CAT_ERROR);
    inst->magic = MAGIC;
    model_defaults(inst->data);
    log_msg(inst, fmi3OK, CAT_EVENTS, "instantiated %s (%s)", MODEL_IDENTIFIER, MODEL_GUID);
    return inst;
}

void fmi3FreeInstance(fmi3Instance instance)
{
    Instance* inst = (Instance*)instance;
    if (!inst || inst->magic != MAGIC) return;
    inst->magic = 0;
    free(inst->data);
    free(inst);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    fmi3Status st;
    Instance* inst = checked(instance, "fmi3EnterInitializationMode", S_INSTANTIATED, &st);
    (void)toleranceDefined;
    (void)tolerance;
    if (!inst) return st;
    if (!isfinite(startTime)) return fail(inst, "fmi3EnterInitializationMode", "start time is not finite%s", "");
    if (stopTimeDefined && !(stopTime >= startTime)) {
        return fail(inst, "fmi3EnterInitializationMode", "stop time before start time%s", "");
    }
    inst->time = startTime;
    inst->state = S_INIT_MODE;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    fmi3Status st;
    const char* msg = NULL;
    Instance* inst = checked(instance, "fmi3ExitInitializationMode", S_INIT_MODE, &st);
    if (!inst) return st;
    if (model_initialize(inst->data, &msg) != 0) {
        inst->state = S_ERROR;
        return fail(inst, "fmi3ExitInitializationMode", "%s", msg);
    }
    inst->state = S_STEP_MODE;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    fmi3Status st;
    Instance* inst = checked(instance, "fmi3Terminate", S_STEP_MODE | S_ERROR, &st);
    if (!inst) return st;
    inst->state = S_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    fmi3Status st;
    Instance* inst = checked(instance, "fmi3Reset", S_ANY, &st);
    if (!inst) return st;
    model_defaults(inst->data);
    inst->time = 0.0;
    inst->state = S_INSTANTIATED;
    return fmi3OK;
}

static fmi3Status check_vrs(Instance* inst, const char* fn, const fmi3ValueReference vr[], size_t nvr,
                            const void* values, size_t nValues)
{
    size_t i;
    if (nValues != nvr) {
        char buf[80];
        snprintf(buf, sizeof buf, "%zu values for %zu value references", nValues, nvr);
        return fail(inst, fn, "%s (all variables are scalars)", buf);
    }
    if (nvr == 0) return fmi3OK;
    if (!vr || !values) return fail(inst, fn, "value reference or value array is NULL%s", "");
    for (i = 0; i < nvr; ++i) {
        if (vr[i] >= MODEL_N_VARS) {
            char num[32];
            snprintf(num, sizeof num, "%u", (unsigned int)vr[i]);
            return fail(inst, fn, "unknown value reference %s", num);
        }
    }
    return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues)
{
    fmi3Status st;
    size_t i;
    Instance* inst = checked(instance, "fmi3GetFloat64", S_ALIVE, &st);
    if (!inst) return st;
    if ((st = check_vrs(inst, "fmi3GetFloat64", valueReferences, nValueReferences, values, nValues)) != fmi3OK) {
        return st;
    }
    for (i = 0; i < nValueReferences; ++i) values[i] = model_get(inst->data, valueReferences[i]);
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues)
{
    fmi3Status st;
    size_t i;
    int tunable_changed = 0;
    Instance* inst = checked(instance, "fmi3SetFloat64", S_INSTANTIATED | S_INIT_MODE | S_STEP_MODE, &st);
    if (!inst) return st;
    if ((st = check_vrs(inst, "fmi3SetFloat64", valueReferences, nValueReferences, values, nValues)) != fmi3OK) {
        return st;
    }
    for (i = 0; i < nValueReferences; ++i) {
        const model_var_t* v = &MODEL_VARS[valueReferences[i]];
        if (v->causality == CAUSALITY_OUTPUT || v->causality == CAUSALITY_INDEPENDENT) {
            return fail(inst, "fmi3SetFloat64", "'%s' is not settable (output or time)", v->name);
        }
        if (v->causality == CAUSALITY_PARAMETER && v->variability == VARIABILITY_FIXED &&
            inst->state == S_STEP_MODE) {
            return fail(inst, "fmi3SetFloat64", "fixed parameter '%s' cannot change after initialization",
                        v->name);
        }
        if (!isfinite(values[i])) return fail(inst, "fmi3SetFloat64", "value of '%s' is not finite", v->name);
        if (!(values[i] >= v->lo && values[i] <= v->hi)) {
            return fail(inst, "fmi3SetFloat64", "value of '%s' is outside its range", v->name);
        }
    }
    for (i = 0; i < nValueReferences; ++i) {
        model_set(inst->data, valueReferences[i], values[i]);
        if (MODEL_VARS[valueReferences[i]].causality == CAUSALITY_PARAMETER) tunable_changed = 1;
    }
    if (tunable_changed && inst->state == S_STEP_MODE) {
        const char* msg = NULL;
        if (model_update_parameters(inst->data, &msg) != 0) return fail(inst, "fmi3SetFloat64", "%s", msg);
    }
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean* eventHandlingNeeded, fmi3Boolean* terminateSimulation, fmi3Boolean* earlyReturn,
                      fmi3Float64* lastSuccessfulTime)
{
    fmi3Status st;
    const char* msg = NULL;
    Instance* inst = checked(instance, "fmi3DoStep", S_STEP_MODE, &st);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!inst) return st;
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime) {
        return fail(inst, "fmi3DoStep", "an output argument is NULL%s", "");
    }
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = inst->time;
    if (!(communicationStepSize > 0.0) || !isfinite(communicationStepSize)) {
        return fail(inst, "fmi3DoStep", "communication step size must be positive and finite%s", "");
    }
    if (fabs(currentCommunicationPoint - inst->time) > 1e-9 * (1.0 + fabs(inst->time))) {
        char buf[96];
        snprintf(buf, sizeof buf, "%.17g (expected %.17g)", currentCommunicationPoint, inst->time);
        return fail(inst, "fmi3DoStep", "communication point %s", buf);
    }
    if (model_step(inst->data, communicationStepSize, &msg) != 0) {
        inst->state = S_ERROR;
        return fail(inst, "fmi3DoStep", "%s", msg);
    }
    inst->time = currentCommunicationPoint + communicationStepSize;
    *lastSuccessfulTime = inst->time;
    return fmi3OK;
}

/* ---- everything else: present, answered with fmi3Error (or NULL for other interface types) ---- */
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
    return unsupported(instance, "fmi3EnterEventMode");
}

fmi3Status fmi3GetFloat32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Float32 values[], size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return unsupported(instance, "fmi3GetFloat32");
}

fmi3Status fmi3GetInt8(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Int8 values[], size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return unsupported(instance, "fmi3GetInt8");
}

fmi3Status fmi3GetUInt8(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt8 values[], size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return unsupported(instance, "fmi3GetUInt8");
}

fmi3Status fmi3GetInt16(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Int16 values[], size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return unsupported(instance, "fmi3GetInt16");
}

fmi3Status fmi3GetUInt16(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt16 values[], size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return unsupported(instance, "fmi3GetUInt16");
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Int32 values[], size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return unsupported(instance, "fmi3GetInt32");
}

fmi3Status fmi3GetUInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt32 values[], size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return unsupported(instance, "fmi3GetUInt32");
}

fmi3Status fmi3GetInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Int64 values[], size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return unsupported(instance, "fmi3GetInt64");
}

fmi3Status fmi3GetUInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt64 values[], size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return unsupported(instance, "fmi3GetUInt64");
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Boolean values[], size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return unsupported(instance, "fmi3GetBoolean");
}

fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3String values[], size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return unsupported(instance, "fmi3GetString");
}

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, size_t valueSizes[], fmi3Binary values[], size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)valueSizes; (void)values; (void)nValues;
    return unsupported(instance, "fmi3GetBinary");
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Clock values[])
{
    (void)valueReferences; (void)nValueReferences; (void)values;
    return unsupported(instance, "fmi3GetClock");
}

fmi3Status fmi3SetFloat32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Float32 values[], size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return unsupported(instance, "fmi3SetFloat32");
}

fmi3Status fmi3SetInt8(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Int8 values[], size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return unsupported(instance, "fmi3SetInt8");
}

fmi3Status fmi3SetUInt8(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt8 values[], size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return unsupported(instance, "fmi3SetUInt8");
}

fmi3Status fmi3SetInt16(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Int16 values[], size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return unsupported(instance, "fmi3SetInt16");
}

fmi3Status fmi3SetUInt16(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt16 values[], size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return unsupported(instance, "fmi3SetUInt16");
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Int32 values[], size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return unsupported(instance, "fmi3SetInt32");
}

fmi3Status fmi3SetUInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt32 values[], size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return unsupported(instance, "fmi3SetUInt32");
}

fmi3Status fmi3SetInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Int64 values[], size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return unsupported(instance, "fmi3SetInt64");
}

fmi3Status fmi3SetUInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt64 values[], size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return unsupported(instance, "fmi3SetUInt64");
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Boolean values[], size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return unsupported(instance, "fmi3SetBoolean");
}

fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3String values[], size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return unsupported(instance, "fmi3SetString");
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const size_t valueSizes[], const fmi3Binary values[], size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)valueSizes; (void)values; (void)nValues;
    return unsupported(instance, "fmi3SetBinary");
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Clock values[])
{
    (void)valueReferences; (void)nValueReferences; (void)values;
    return unsupported(instance, "fmi3SetClock");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference, size_t* nDependencies)
{
    (void)valueReference; (void)nDependencies;
    return unsupported(instance, "fmi3GetNumberOfVariableDependencies");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent, size_t elementIndicesOfDependent[], fmi3ValueReference independents[], size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[], size_t nDependencies)
{
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents; (void)dependencyKinds; (void)nDependencies;
    return unsupported(instance, "fmi3GetVariableDependencies");
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState* FMUState)
{
    (void)FMUState;
    return unsupported(instance, "fmi3GetFMUState");
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState)
{
    (void)FMUState;
    return unsupported(instance, "fmi3SetFMUState");
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState* FMUState)
{
    (void)FMUState;
    return unsupported(instance, "fmi3FreeFMUState");
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t* size)
{
    (void)FMUState; (void)size;
    return unsupported(instance, "fmi3SerializedFMUStateSize");
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[], size_t size)
{
    (void)FMUState; (void)serializedState; (void)size;
    return unsupported(instance, "fmi3SerializeFMUState");
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size, fmi3FMUState* FMUState)
{
    (void)serializedState; (void)size; (void)FMUState;
    return unsupported(instance, "fmi3DeserializeFMUState");
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity; (void)nSensitivity;
    return unsupported(instance, "fmi3GetDirectionalDerivative");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity; (void)nSensitivity;
    return unsupported(instance, "fmi3GetAdjointDerivative");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EnterConfigurationMode");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3ExitConfigurationMode");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[])
{
    (void)valueReferences; (void)nValueReferences; (void)intervals; (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalDecimal");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions; (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalFraction");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Float64 shifts[])
{
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    return unsupported(instance, "fmi3GetShiftDecimal");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3GetShiftFraction");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Float64 intervals[])
{
    (void)valueReferences; (void)nValueReferences; (void)intervals;
    return unsupported(instance, "fmi3SetIntervalDecimal");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3SetIntervalFraction");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Float64 shifts[])
{
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    return unsupported(instance, "fmi3SetShiftDecimal");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3SetShiftFraction");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EvaluateDiscreteStates");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean* discreteStatesNeedUpdate, fmi3Boolean* terminateSimulation, fmi3Boolean* nominalsOfContinuousStatesChanged, fmi3Boolean* valuesOfContinuousStatesChanged, fmi3Boolean* nextEventTimeDefined, fmi3Float64* nextEventTime)
{
    (void)discreteStatesNeedUpdate; (void)terminateSimulation; (void)nominalsOfContinuousStatesChanged; (void)valuesOfContinuousStatesChanged; (void)nextEventTimeDefined; (void)nextEventTime;
    return unsupported(instance, "fmi3UpdateDiscreteStates");
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EnterContinuousTimeMode");
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean* enterEventMode, fmi3Boolean* terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    return unsupported(instance, "fmi3CompletedIntegratorStep");
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    (void)time;
    return unsupported(instance, "fmi3SetTime");
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[], size_t nContinuousStates)
{
    (void)continuousStates; (void)nContinuousStates;
    return unsupported(instance, "fmi3SetContinuousStates");
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[], size_t nContinuousStates)
{
    (void)derivatives; (void)nContinuousStates;
    return unsupported(instance, "fmi3GetContinuousStateDerivatives");
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators)
{
    (void)eventIndicators; (void)nEventIndicators;
    return unsupported(instance, "fmi3GetEventIndicators");
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates)
{
    (void)continuousStates; (void)nContinuousStates;
    return unsupported(instance, "fmi3GetContinuousStates");
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates)
{
    (void)nominals; (void)nContinuousStates;
    return unsupported(instance, "fmi3GetNominalsOfContinuousStates");
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t* nEventIndicators)
{
    (void)nEventIndicators;
    return unsupported(instance, "fmi3GetNumberOfEventIndicators");
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t* nContinuousStates)
{
    (void)nContinuousStates;
    return unsupported(instance, "fmi3GetNumberOfContinuousStates");
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EnterStepMode");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)orders; (void)values; (void)nValues;
    return unsupported(instance, "fmi3GetOutputDerivatives");
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference, fmi3Float64 activationTime)
{
    (void)clockReference; (void)activationTime;
    return unsupported(instance, "fmi3ActivateModelPartition");
}
