/*
 * fmi2_shell.c: FMI 2.0 Co-Simulation adapter (static file, in the manner of
 * the Modelica Reference-FMUs). It maps the FMI 2.0 API onto the shared core
 * (fmu_core.c: instance, state machine, checks, logging, get/set, doStep,
 * FMU state); see fmu_core.h for the rules, including the error state.
 * What is FMI 2.0 only lives here: types and status codes, the callback
 * struct and its variadic logger, fmi2SetupExperiment, the status inquiries.
 */
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"
#include "config.h"
#include "fmu_core.h"

typedef char vr_size_check[(sizeof(fmi2ValueReference) == sizeof(fmu_vr_t)) ? 1 : -1];

static fmi2Status map(fmu_status_t st)
{
    switch (st) {
    case FMU_OK: return fmi2OK;
    case FMU_WARNING: return fmi2Warning;
    case FMU_DISCARD: return fmi2Discard;
    case FMU_ERROR: return fmi2Error;
    default: return fmi2Fatal;
    }
}

/* the core's logger: env is the instance's copy of the importer's callback struct */
static void logger2(const void* env, const char* name, fmu_status_t status, const char* category, const char* message)
{
    const fmi2CallbackFunctions* cb = (const fmi2CallbackFunctions*)env;
    if (cb && cb->logger) cb->logger(cb->componentEnvironment, name, map(status), category, "%s", message);
}

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char* fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    return map(fmu_set_debug_logging(c, "fmi2SetDebugLogging", loggingOn != fmi2False, nCategories, categories));
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions* functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    fmu_callbacks_t cb;
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions || !functions->logger) return NULL; /* nobody to tell */
    cb.logger = logger2;
    cb.alloc = functions->allocateMemory;
    cb.free = functions->freeMemory;
    if (fmuType != fmi2CoSimulation) {
        functions->logger(functions->componentEnvironment, instanceName ? instanceName : "?", fmi2Error,
                          "logStatusError", "fmi2Instantiate: this FMU supports Co-Simulation only");
        return NULL;
    }
    return fmu_instantiate("fmi2Instantiate", instanceName, fmuGUID, &cb, functions, sizeof *functions,
                           loggingOn != fmi2False);
}

void fmi2FreeInstance(fmi2Component c) { fmu_free_instance(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    (void)toleranceDefined;
    (void)tolerance;
    return map(fmu_setup_experiment(c, "fmi2SetupExperiment", startTime, stopTimeDefined != fmi2False, stopTime));
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    return map(fmu_enter_initialization_mode(c, "fmi2EnterInitializationMode"));
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    return map(fmu_exit_initialization_mode(c, "fmi2ExitInitializationMode"));
}

fmi2Status fmi2Terminate(fmi2Component c) { return map(fmu_terminate(c, "fmi2Terminate")); }
fmi2Status fmi2Reset(fmi2Component c) { return map(fmu_reset(c, "fmi2Reset")); }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    return map(fmu_get_float64(c, "fmi2GetReal", vr, nvr, value, nvr));
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    return map(fmu_set_float64(c, "fmi2SetReal", vr, nvr, value, nvr));
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    return map(fmu_do_step(c, "fmi2DoStep", currentCommunicationPoint, communicationStepSize, NULL));
}

/* ---- FMU state (canGetAndSetFMUstate, canSerializeFMUstate) ---- */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate* s) { return map(fmu_get_fmu_state(c, "fmi2GetFMUstate", s)); }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { return map(fmu_set_fmu_state(c, "fmi2SetFMUstate", s)); }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate* s)
{
    return map(fmu_free_fmu_state(c, "fmi2FreeFMUstate", s));
}
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t* n)
{
    return map(fmu_serialized_size(c, "fmi2SerializedFMUstateSize", s, n));
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n)
{
    return map(fmu_serialize(c, "fmi2SerializeFMUstate", s, (unsigned char*)(void*)b, n));
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate* s)
{
    return map(fmu_deserialize(c, "fmi2DeSerializeFMUstate", (const unsigned char*)(const void*)b, n, s));
}

/* ---- no variables of these types: nvr == 0 is a no-op, else an unknown value reference ---- */
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{ (void)vr; (void)value; return map(fmu_other_type(c, "fmi2GetInteger", nvr)); }
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{ (void)vr; (void)value; return map(fmu_other_type(c, "fmi2GetBoolean", nvr)); }
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{ (void)vr; (void)value; return map(fmu_other_type(c, "fmi2GetString", nvr)); }
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{ (void)vr; (void)value; return map(fmu_other_type(c, "fmi2SetInteger", nvr)); }
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{ (void)vr; (void)value; return map(fmu_other_type(c, "fmi2SetBoolean", nvr)); }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{ (void)vr; (void)value; return map(fmu_other_type(c, "fmi2SetString", nvr)); }

/* ---- not provided by this FMU (capability flags false): fmi2Error and a message ---- */
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real du[], fmi2Real dz[])
{ (void)u; (void)nu; (void)z; (void)nz; (void)du; (void)dz; return map(fmu_unsupported(c, "fmi2GetDirectionalDerivative")); }
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{ (void)vr; (void)nvr; (void)order; (void)value; return map(fmu_unsupported(c, "fmi2SetRealInputDerivatives")); }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{ (void)vr; (void)nvr; (void)order; (void)value; return map(fmu_unsupported(c, "fmi2GetRealOutputDerivatives")); }
fmi2Status fmi2CancelStep(fmi2Component c) { return map(fmu_unsupported(c, "fmi2CancelStep")); }

/* ---- status inquiries: only the last successful time is known; the others answer fmi2Discard
 * ("not able to return the required status information"), which is no misuse ---- */
static fmi2Status no_status(fmi2Component c, const char* fn, const void* value)
{
    fmu_status_t st;
    fmu_instance_t* inst = fmu_checked(c, fn, FMU_S_ALIVE, &st);
    if (!inst) return map(st);
    if (!value) return map(fmu_fail(inst, fn, "value is NULL"));
    fmu_log(inst, FMU_DISCARD, FMU_CAT_WARNING, "%s: this status is not available (no asynchronous steps)", fn);
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real* v)
{
    fmu_status_t st;
    fmu_instance_t* inst;
    if (s != fmi2LastSuccessfulTime) return no_status(c, "fmi2GetRealStatus", v);
    inst = fmu_checked(c, "fmi2GetRealStatus", FMU_S_ALIVE, &st);
    if (!inst) return map(st);
    if (!v) return map(fmu_fail(inst, "fmi2GetRealStatus", "value is NULL"));
    *v = fmu_time(inst);
    return fmi2OK;
}
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status* v)
{ (void)s; return no_status(c, "fmi2GetStatus", v); }
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer* v)
{ (void)s; return no_status(c, "fmi2GetIntegerStatus", v); }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean* v)
{ (void)s; return no_status(c, "fmi2GetBooleanStatus", v); }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String* v)
{ (void)s; return no_status(c, "fmi2GetStringStatus", v); }
