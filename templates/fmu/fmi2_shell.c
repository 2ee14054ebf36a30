/*
 * fmi2_shell.c: FMI 2.0 Co-Simulation shell (static file, in the manner of the
 * Modelica Reference-FMUs). Every call checks the instance, the state machine
 * and its arguments; misuse returns fmi2Error with a message through the
 * importer's logger; a failed step moves the instance to the error state, from
 * which only fmi2Reset, fmi2Terminate and fmi2FreeInstance are accepted.
 * The model-specific part is in model.c (generated) behind fmu_model.h.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"
#include "config.h"
#include "fmu_model.h"

typedef enum {
    S_INSTANTIATED = 1 << 0,
    S_INIT_MODE = 1 << 1,
    S_STEP_COMPLETE = 1 << 2,
    S_TERMINATED = 1 << 3,
    S_ERROR = 1 << 4
} State;

#define S_ANY (S_INSTANTIATED | S_INIT_MODE | S_STEP_COMPLETE | S_TERMINATED | S_ERROR)
#define S_ALIVE (S_INSTANTIATED | S_INIT_MODE | S_STEP_COMPLETE | S_TERMINATED)

/* log categories (the same list is in modelDescription.xml) */
static const char* const CATEGORIES[] = {"logEvents", "logStatusWarning", "logStatusError", "logAll"};
#define N_CATEGORIES 4
#define CAT_EVENTS 0
#define CAT_WARNING 1
#define CAT_ERROR 2

typedef struct {
    char name[128];
    fmi2CallbackFunctions cb;
    State state;
    unsigned int log_mask;   /* bit i: category i on */
    double time;
    model_data_t* data;
    unsigned int magic;
} Instance;

#define MAGIC 0x4D424446u

static void log_msg(Instance* inst, fmi2Status status, int category, const char* fmt, ...)
{
    char buf[512];
    va_list ap;
    if (!inst || !inst->cb.logger) return;
    if (!(inst->log_mask & (1u << category)) && !(inst->log_mask & (1u << 3))) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    inst->cb.logger(inst->cb.componentEnvironment, inst->name, status, CATEGORIES[category], "%s", buf);
}

static fmi2Status fail(Instance* inst, const char* fn, const char* fmt, const char* detail)
{
    char buf[400];
    snprintf(buf, sizeof buf, fmt, detail ? detail : "");
    log_msg(inst, fmi2Error, CAT_ERROR, "%s: %s", fn, buf);
    return fmi2Error;
}

/* checks the pointer and the state; NULL-safe */
static Instance* checked(fmi2Component c, const char* fn, unsigned int allowed, fmi2Status* status)
{
    Instance* inst = (Instance*)c;
    *status = fmi2OK;
    if (!inst || inst->magic != MAGIC) {
        *status = fmi2Error;
        return NULL;
    }
    if (!(inst->state & allowed)) {
        static const char* const names[] = {"instantiated", "initialization mode", "step complete", "terminated",
                                            "error"};
        unsigned int i = 0;
        while (i < 5 && !(inst->state & (1u << i))) i++;
        fail(inst, fn, "not allowed in state '%s'", i < 5 ? names[i] : "?");
        *status = fmi2Error;
        return NULL;
    }
    return inst;
}

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char* fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    fmi2Status st;
    Instance* inst = checked(c, "fmi2SetDebugLogging", S_ANY, &st);
    size_t i;
    unsigned int mask = 0;
    if (!inst) return st;
    if (nCategories > 0 && !categories) return fail(inst, "fmi2SetDebugLogging", "categories is NULL%s", "");
    for (i = 0; i < nCategories; ++i) {
        int k, found = -1;
        if (!categories[i]) return fail(inst, "fmi2SetDebugLogging", "category %s is NULL", "");
        for (k = 0; k < N_CATEGORIES; ++k) {
            if (strcmp(categories[i], CATEGORIES[k]) == 0) found = k;
        }
        if (found < 0) return fail(inst, "fmi2SetDebugLogging", "unknown log category '%s'", categories[i]);
        mask |= 1u << found;
    }
    if (!loggingOn) inst->log_mask = 0;
    else inst->log_mask = nCategories ? mask : ((1u << N_CATEGORIES) - 1u);
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions* functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    Instance* inst;
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions || !functions->logger) return NULL; /* nobody to tell */
    if (!functions->allocateMemory || !functions->freeMemory) {
        functions->logger(functions->componentEnvironment, instanceName ? instanceName : "?", fmi2Error,
                          "logStatusError", "fmi2Instantiate: allocateMemory and freeMemory are required");
        return NULL;
    }
    if (!instanceName || !instanceName[0]) {
        functions->logger(functions->componentEnvironment, "?", fmi2Error, "logStatusError",
                          "fmi2Instantiate: missing instance name");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                          "fmi2Instantiate: this FMU supports Co-Simulation only");
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                          "fmi2Instantiate: GUID '%s' does not match '%s'", fmuGUID ? fmuGUID : "(null)",
                          MODEL_GUID);
        return NULL;
    }
    inst = (Instance*)functions->allocateMemory(1, sizeof(Instance));
    if (!inst) return NULL;
    memset(inst, 0, sizeof *inst);
    inst->data = (model_data_t*)functions->allocateMemory(1, model_data_size());
    if (!inst->data) {
        functions->freeMemory(inst);
        return NULL;
    }
    snprintf(inst->name, sizeof inst->name, "%s", instanceName);
    inst->cb = *functions;
    inst->state = S_INSTANTIATED;
    inst->log_mask = loggingOn ? ((1u << N_CATEGORIES) - 1u) : (1u << CAT_ERROR);
    inst->magic = MAGIC;
    model_defaults(inst->data);
    log_msg(inst, fmi2OK, CAT_EVENTS, "instantiated %s (%s)", MODEL_IDENTIFIER, MODEL_GUID);
    return inst;
}

void fmi2FreeInstance(fmi2Component c)
{
    Instance* inst = (Instance*)c;
    fmi2CallbackFreeMemory free_memory;
    if (!inst || inst->magic != MAGIC) return;
    free_memory = inst->cb.freeMemory;
    inst->magic = 0;
    free_memory(inst->data);
    free_memory(inst);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    fmi2Status st;
    Instance* inst = checked(c, "fmi2SetupExperiment", S_INSTANTIATED, &st);
    (void)toleranceDefined;
    (void)tolerance;
    if (!inst) return st;
    if (!isfinite(startTime)) return fail(inst, "fmi2SetupExperiment", "start time is not finite%s", "");
    if (stopTimeDefined && !(stopTime >= startTime)) {
        return fail(inst, "fmi2SetupExperiment", "stop time before start time%s", "");
    }
    inst->time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    fmi2Status st;
    Instance* inst = checked(c, "fmi2EnterInitializationMode", S_INSTANTIATED, &st);
    if (!inst) return st;
    inst->state = S_INIT_MODE;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    fmi2Status st;
    const char* msg = NULL;
    Instance* inst = checked(c, "fmi2ExitInitializationMode", S_INIT_MODE, &st);
    if (!inst) return st;
    if (model_initialize(inst->data, &msg) != 0) {
        inst->state = S_ERROR;
        return fail(inst, "fmi2ExitInitializationMode", "%s", msg);
    }
    inst->state = S_STEP_COMPLETE;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    fmi2Status st;
    Instance* inst = checked(c, "fmi2Terminate", S_STEP_COMPLETE | S_ERROR, &st);
    if (!inst) return st;
    inst->state = S_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    fmi2Status st;
    Instance* inst = checked(c, "fmi2Reset", S_ANY, &st);
    if (!inst) return st;
    model_defaults(inst->data);
    inst->time = 0.0;
    inst->state = S_INSTANTIATED;
    return fmi2OK;
}

static fmi2Status check_vrs(Instance* inst, const char* fn, const fmi2ValueReference vr[], size_t nvr,
                            const void* values)
{
    size_t i;
    if (nvr == 0) return fmi2OK;
    if (!vr || !values) return fail(inst, fn, "value reference or value array is NULL%s", "");
    for (i = 0; i < nvr; ++i) {
        if (vr[i] >= MODEL_N_VARS) {
            char num[32];
            snprintf(num, sizeof num, "%u", (unsigned int)vr[i]);
            return fail(inst, fn, "unknown value reference %s", num);
        }
    }
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    fmi2Status st;
    size_t i;
    Instance* inst = checked(c, "fmi2GetReal", S_ALIVE, &st);
    if (!inst) return st;
    if ((st = check_vrs(inst, "fmi2GetReal", vr, nvr, value)) != fmi2OK) return st;
    for (i = 0; i < nvr; ++i) value[i] = model_get(inst->data, vr[i]);
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    fmi2Status st;
    size_t i;
    int tunable_changed = 0;
    Instance* inst = checked(c, "fmi2SetReal", S_INSTANTIATED | S_INIT_MODE | S_STEP_COMPLETE, &st);
    if (!inst) return st;
    if ((st = check_vrs(inst, "fmi2SetReal", vr, nvr, value)) != fmi2OK) return st;
    /* check everything first: a refused call changes nothing */
    for (i = 0; i < nvr; ++i) {
        const model_var_t* v = &MODEL_VARS[vr[i]];
        if (v->causality == CAUSALITY_OUTPUT || v->causality == CAUSALITY_INDEPENDENT) {
            return fail(inst, "fmi2SetReal", "'%s' is not settable (output or time)", v->name);
        }
        if (v->causality == CAUSALITY_PARAMETER && v->variability == VARIABILITY_FIXED &&
            inst->state == S_STEP_COMPLETE) {
            return fail(inst, "fmi2SetReal", "fixed parameter '%s' cannot change after initialization", v->name);
        }
        if (!isfinite(value[i])) return fail(inst, "fmi2SetReal", "value of '%s' is not finite", v->name);
        if (!(value[i] >= v->lo && value[i] <= v->hi)) {
            return fail(inst, "fmi2SetReal", "value of '%s' is outside its range", v->name);
        }
    }
    for (i = 0; i < nvr; ++i) {
        model_set(inst->data, vr[i], value[i]);
        if (MODEL_VARS[vr[i]].causality == CAUSALITY_PARAMETER) tunable_changed = 1;
    }
    if (tunable_changed && inst->state == S_STEP_COMPLETE) {
        const char* msg = NULL;
        if (model_update_parameters(inst->data, &msg) != 0) return fail(inst, "fmi2SetReal", "%s", msg);
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    fmi2Status st;
    const char* msg = NULL;
    Instance* inst = checked(c, "fmi2DoStep", S_STEP_COMPLETE, &st);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!inst) return st;
    if (!(communicationStepSize > 0.0) || !isfinite(communicationStepSize)) {
        return fail(inst, "fmi2DoStep", "communication step size must be positive and finite%s", "");
    }
    if (fabs(currentCommunicationPoint - inst->time) > 1e-9 * (1.0 + fabs(inst->time))) {
        char buf[96];
        snprintf(buf, sizeof buf, "%.17g (expected %.17g)", currentCommunicationPoint, inst->time);
        return fail(inst, "fmi2DoStep", "communication point %s", buf);
    }
    if (model_step(inst->data, communicationStepSize, &msg) != 0) {
        inst->state = S_ERROR;
        return fail(inst, "fmi2DoStep", "%s", msg);
    }
    inst->time = currentCommunicationPoint + communicationStepSize;
    return fmi2OK;
}

/* ---- not supported by this FMU: answered with fmi2Error and a message ---- */
#define UNSUPPORTED(call) \
    do { \
        fmi2Status st_; \
        Instance* inst_ = checked(c, call, S_ANY, &st_); \
        if (!inst_) return st_; \
        return fail(inst_, call, "not supported by this FMU%s", ""); \
    } while (0)

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{ (void)vr; (void)value; if (nvr == 0 && c) return fmi2OK; UNSUPPORTED("fmi2GetInteger"); }
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{ (void)vr; (void)value; if (nvr == 0 && c) return fmi2OK; UNSUPPORTED("fmi2GetBoolean"); }
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{ (void)vr; (void)value; if (nvr == 0 && c) return fmi2OK; UNSUPPORTED("fmi2GetString"); }
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{ (void)vr; (void)value; if (nvr == 0 && c) return fmi2OK; UNSUPPORTED("fmi2SetInteger"); }
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{ (void)vr; (void)value; if (nvr == 0 && c) return fmi2OK; UNSUPPORTED("fmi2SetBoolean"); }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{ (void)vr; (void)value; if (nvr == 0 && c) return fmi2OK; UNSUPPORTED("fmi2SetString"); }
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate* s) { (void)s; UNSUPPORTED("fmi2GetFMUstate"); }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)s; UNSUPPORTED("fmi2SetFMUstate"); }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate* s) { (void)s; UNSUPPORTED("fmi2FreeFMUstate"); }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t* n)
{ (void)s; (void)n; UNSUPPORTED("fmi2SerializedFMUstateSize"); }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n)
{ (void)s; (void)b; (void)n; UNSUPPORTED("fmi2SerializeFMUstate"); }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate* s)
{ (void)s; (void)b; (void)n; UNSUPPORTED("fmi2DeSerializeFMUstate"); }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real du[], fmi2Real dz[])
{ (void)u; (void)nu; (void)z; (void)nz; (void)du; (void)dz; UNSUPPORTED("fmi2GetDirectionalDerivative"); }
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{ (void)vr; (void)nvr; (void)order; (void)value; UNSUPPORTED("fmi2SetRealInputDerivatives"); }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{ (void)vr; (void)nvr; (void)order; (void)value; UNSUPPORTED("fmi2GetRealOutputDerivatives"); }
fmi2Status fmi2CancelStep(fmi2Component c) { UNSUPPORTED("fmi2CancelStep"); }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status* v)
{ (void)s; (void)v; UNSUPPORTED("fmi2GetStatus"); }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real* v)
{
    fmi2Status st;
    Instance* inst = checked(c, "fmi2GetRealStatus", S_ALIVE, &st);
    if (!inst) return st;
    if (s != fmi2LastSuccessfulTime || !v) return fail(inst, "fmi2GetRealStatus", "unsupported status kind%s", "");
    *v = inst->time;
    return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer* v)
{ (void)s; (void)v; UNSUPPORTED("fmi2GetIntegerStatus"); }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean* v)
{ (void)s; (void)v; UNSUPPORTED("fmi2GetBooleanStatus"); }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String* v)
{ (void)s; (void)v; UNSUPPORTED("fmi2GetStringStatus"); }
