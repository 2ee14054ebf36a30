/*
 * fmu_core.c: the version-independent co-simulation core (static file; see
 * fmu_core.h for the rules). Every entry point checks the instance pointer and
 * the state machine first; every refusal is explained through the logger and
 * leaves the instance in the error state.
 */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "config.h"
#include "fmu_core.h"

#define INSTANCE_MAGIC 0x4D424443u /* "MBDC" */
#define SAVED_MAGIC 0x4D424453u    /* "MBDS" */

const char* const FMU_CATEGORIES[FMU_N_CATEGORIES] = {"logEvents", "logStatusWarning", "logStatusError", "logAll"};

struct fmu_saved {
    unsigned int magic;
    fmu_saved_t* next; /* the instance's list of FMU states */
    fmu_state_t state;
    double time;
    model_data_t* data;
};

struct fmu_instance {
    unsigned int magic;
    char name[128];
    fmu_callbacks_t cb;
    void* env; /* the adapter's blob (copy), passed to the logger */
    fmu_state_t state;
    unsigned int log_mask; /* bit i: category i on */
    double time;
    model_data_t* data;
    fmu_saved_t* saved; /* FMU states owned by this instance (freed with it) */
};

/* how far a communication point may be from the FMU's time (and a step's end from the tick grid) */
static double time_tolerance(double t) { return FMU_TIME_TOL * (1.0 + fabs(t)); }

/* ---- logging ---------------------------------------------------------------------------- */

static void vlog(fmu_instance_t* inst, fmu_status_t status, int category, const char* fmt, va_list ap)
{
    char buf[512];
    if (!inst->cb.logger) return;
    if (!(inst->log_mask & (1u << category)) && !(inst->log_mask & (1u << FMU_CAT_ALL))) return;
    vsnprintf(buf, sizeof buf, fmt, ap);
    inst->cb.logger(inst->env, inst->name, status, FMU_CATEGORIES[category], buf);
}

void fmu_log(fmu_instance_t* inst, fmu_status_t status, int category, const char* fmt, ...)
{
    va_list ap;
    if (!inst) return;
    va_start(ap, fmt);
    vlog(inst, status, category, fmt, ap);
    va_end(ap);
}

fmu_status_t fmu_fail(fmu_instance_t* inst, const char* fn, const char* fmt, ...)
{
    char buf[400];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    fmu_log(inst, FMU_ERROR, FMU_CAT_ERROR, "%s: %s", fn, buf);
    inst->state = FMU_S_ERROR;
    return FMU_ERROR;
}

/* before an instance exists: straight to the importer's logger */
static void early_error(const fmu_callbacks_t* cb, const void* env, const char* name, const char* fn,
                        const char* fmt, const char* a, const char* b)
{
    char buf[512], msg[400];
    if (!cb || !cb->logger) return;
    snprintf(msg, sizeof msg, fmt, a, b);
    snprintf(buf, sizeof buf, "%s: %s", fn, msg);
    cb->logger(env, name ? name : "?", FMU_ERROR, FMU_CATEGORIES[FMU_CAT_ERROR], buf);
}

static const char* state_name(fmu_state_t s)
{
    switch (s) {
    case FMU_S_INSTANTIATED: return "instantiated";
    case FMU_S_INIT_MODE: return "initialization mode";
    case FMU_S_STEP_MODE: return "step mode";
    case FMU_S_TERMINATED: return "terminated";
    case FMU_S_ERROR: return "error";
    default: return "?";
    }
}

/* ---- instance --------------------------------------------------------------------------- */

fmu_instance_t* fmu_instantiate(const char* fn, const char* name, const char* token, const fmu_callbacks_t* cb,
                                const void* env, size_t env_size, int logging_on)
{
    fmu_instance_t* inst;
    if (!cb) return NULL;
    if (!cb->alloc || !cb->free) {
        early_error(cb, env, name, fn, "memory allocation callbacks are required%s%s", "", "");
        return NULL;
    }
    if (!name || !name[0]) {
        early_error(cb, env, name, fn, "missing instance name%s%s", "", "");
        return NULL;
    }
    if (!token || strcmp(token, MODEL_GUID) != 0) {
        early_error(cb, env, name, fn, "GUID / instantiation token '%s' does not match '%s'",
                    token ? token : "(null)", MODEL_GUID);
        return NULL;
    }
    inst = (fmu_instance_t*)cb->alloc(1, sizeof *inst);
    if (!inst) return NULL;
    memset(inst, 0, sizeof *inst);
    inst->data = (model_data_t*)cb->alloc(1, model_data_size());
    if (env_size > 0) inst->env = cb->alloc(1, env_size);
    if (!inst->data || (env_size > 0 && !inst->env)) {
        if (inst->data) cb->free(inst->data);
        if (inst->env) cb->free(inst->env);
        cb->free(inst);
        return NULL;
    }
    if (env_size > 0) memcpy(inst->env, env, env_size);
    snprintf(inst->name, sizeof inst->name, "%s", name);
    inst->cb = *cb;
    inst->state = FMU_S_INSTANTIATED;
    inst->log_mask = logging_on ? ((1u << FMU_N_CATEGORIES) - 1u) : (1u << FMU_CAT_ERROR);
    inst->magic = INSTANCE_MAGIC;
    model_defaults(inst->data);
    fmu_log(inst, FMU_OK, FMU_CAT_EVENTS, "instantiated %s (%s)", MODEL_IDENTIFIER, MODEL_GUID);
    return inst;
}

void fmu_free_instance(void* c)
{
    fmu_instance_t* inst = (fmu_instance_t*)c;
    fmu_free_t free_memory;
    if (!inst || inst->magic != INSTANCE_MAGIC) return;
    free_memory = inst->cb.free;
    while (inst->saved) {
        fmu_saved_t* s = inst->saved;
        inst->saved = s->next;
        s->magic = 0;
        free_memory(s->data);
        free_memory(s);
    }
    inst->magic = 0;
    free_memory(inst->data);
    if (inst->env) free_memory(inst->env);
    free_memory(inst);
}

fmu_instance_t* fmu_checked(void* c, const char* fn, unsigned int allowed, fmu_status_t* status)
{
    fmu_instance_t* inst = (fmu_instance_t*)c;
    *status = FMU_OK;
    if (!inst || inst->magic != INSTANCE_MAGIC) {
        *status = FMU_ERROR;
        return NULL;
    }
    if (!(inst->state & allowed)) {
        *status = fmu_fail(inst, fn, "not allowed in state '%s'", state_name(inst->state));
        return NULL;
    }
    return inst;
}

fmu_state_t fmu_state(const fmu_instance_t* inst) { return inst->state; }
double fmu_time(const fmu_instance_t* inst) { return inst->time; }
const void* fmu_env(const fmu_instance_t* inst) { return inst->env; }

fmu_status_t fmu_set_debug_logging(void* c, const char* fn, int logging_on, size_t n, const char* const categories[])
{
    fmu_status_t st;
    size_t i;
    unsigned int mask = 0;
    fmu_instance_t* inst = fmu_checked(c, fn, FMU_S_ALIVE, &st);
    if (!inst) return st;
    if (n > 0 && !categories) return fmu_fail(inst, fn, "categories is NULL");
    for (i = 0; i < n; ++i) {
        int k, found = -1;
        if (!categories[i]) return fmu_fail(inst, fn, "category %zu is NULL", i);
        for (k = 0; k < FMU_N_CATEGORIES; ++k) {
            if (strcmp(categories[i], FMU_CATEGORIES[k]) == 0) found = k;
        }
        if (found < 0) return fmu_fail(inst, fn, "unknown log category '%s'", categories[i]);
        mask |= 1u << found;
    }
    if (!logging_on) inst->log_mask = 0;
    else inst->log_mask = n ? mask : ((1u << FMU_N_CATEGORIES) - 1u);
    return FMU_OK;
}

/* ---- state machine ---------------------------------------------------------------------- */

fmu_status_t fmu_setup_experiment(void* c, const char* fn, double start, int stop_defined, double stop)
{
    fmu_status_t st;
    fmu_instance_t* inst = fmu_checked(c, fn, FMU_S_INSTANTIATED, &st);
    if (!inst) return st;
    if (!isfinite(start)) return fmu_fail(inst, fn, "start time is not finite");
    if (fabs(start) > FMU_MAX_TIME_S) {
        return fmu_fail(inst, fn, "start time %.17g s is beyond the simulated times of this FMU (+-%g s)", start,
                        FMU_MAX_TIME_S);
    }
    if (stop_defined && !(stop >= start)) return fmu_fail(inst, fn, "stop time before start time");
    inst->time = start;
    return FMU_OK;
}

fmu_status_t fmu_enter_initialization_mode(void* c, const char* fn)
{
    fmu_status_t st;
    fmu_instance_t* inst = fmu_checked(c, fn, FMU_S_INSTANTIATED, &st);
    if (!inst) return st;
    inst->state = FMU_S_INIT_MODE;
    return FMU_OK;
}

fmu_status_t fmu_exit_initialization_mode(void* c, const char* fn)
{
    fmu_status_t st;
    const char* msg = "";
    fmu_instance_t* inst = fmu_checked(c, fn, FMU_S_INIT_MODE, &st);
    if (!inst) return st;
    if (model_initialize(inst->data, inst->time, &msg) != 0) return fmu_fail(inst, fn, "%s", msg);
    inst->state = FMU_S_STEP_MODE;
    return FMU_OK;
}

fmu_status_t fmu_terminate(void* c, const char* fn)
{
    fmu_status_t st;
    fmu_instance_t* inst = fmu_checked(c, fn, FMU_S_STEP_MODE | FMU_S_ERROR, &st);
    if (!inst) return st;
    if (inst->state == FMU_S_STEP_MODE) inst->state = FMU_S_TERMINATED; /* an error state stays */
    return FMU_OK;
}

fmu_status_t fmu_reset(void* c, const char* fn)
{
    fmu_status_t st;
    fmu_instance_t* inst = fmu_checked(c, fn, FMU_S_ANY, &st);
    if (!inst) return st;
    model_defaults(inst->data);
    inst->time = 0.0;
    inst->state = FMU_S_INSTANTIATED;
    return FMU_OK;
}

/* ---- values ----------------------------------------------------------------------------- */

static fmu_status_t check_vrs(fmu_instance_t* inst, const char* fn, const fmu_vr_t vr[], size_t nvr,
                              const void* values, size_t n_values)
{
    size_t i;
    if (n_values != nvr) {
        return fmu_fail(inst, fn, "%zu values for %zu value references (all variables are scalars)", n_values, nvr);
    }
    if (nvr == 0) return FMU_OK;
    if (!vr || !values) return fmu_fail(inst, fn, "value reference or value array is NULL");
    for (i = 0; i < nvr; ++i) {
        if (vr[i] >= MODEL_N_VARS) return fmu_fail(inst, fn, "unknown value reference %u", vr[i]);
    }
    return FMU_OK;
}

fmu_status_t fmu_get_float64(void* c, const char* fn, const fmu_vr_t vr[], size_t nvr, double values[],
                             size_t n_values)
{
    fmu_status_t st;
    size_t i;
    fmu_instance_t* inst = fmu_checked(c, fn, FMU_S_ALIVE, &st);
    if (!inst) return st;
    if ((st = check_vrs(inst, fn, vr, nvr, values, n_values)) != FMU_OK) return st;
    for (i = 0; i < nvr; ++i) values[i] = model_get(inst->data, vr[i]);
    return FMU_OK;
}

fmu_status_t fmu_set_float64(void* c, const char* fn, const fmu_vr_t vr[], size_t nvr, const double values[],
                             size_t n_values)
{
    fmu_status_t st;
    size_t i;
    int parameter_changed = 0;
    fmu_instance_t* inst = fmu_checked(c, fn, FMU_S_INSTANTIATED | FMU_S_INIT_MODE | FMU_S_STEP_MODE, &st);
    if (!inst) return st;
    if ((st = check_vrs(inst, fn, vr, nvr, values, n_values)) != FMU_OK) return st;
    /* check everything first: a refused call changes no value */
    for (i = 0; i < nvr; ++i) {
        const model_var_t* v = &MODEL_VARS[vr[i]];
        if (v->causality == CAUSALITY_OUTPUT || v->causality == CAUSALITY_INDEPENDENT) {
            return fmu_fail(inst, fn, "'%s' is not settable (output or time)", v->name);
        }
        if (v->causality == CAUSALITY_PARAMETER && v->variability == VARIABILITY_FIXED &&
            inst->state == FMU_S_STEP_MODE) {
            return fmu_fail(inst, fn, "fixed parameter '%s' cannot change after initialization", v->name);
        }
        if (!isfinite(values[i])) return fmu_fail(inst, fn, "value of '%s' is not finite", v->name);
        if (!(values[i] >= v->lo && values[i] <= v->hi)) {
            return fmu_fail(inst, fn, "value of '%s' is outside its range", v->name);
        }
    }
    for (i = 0; i < nvr; ++i) {
        model_set(inst->data, vr[i], values[i]);
        if (MODEL_VARS[vr[i]].causality == CAUSALITY_PARAMETER) parameter_changed = 1;
    }
    if (parameter_changed && inst->state == FMU_S_STEP_MODE) {
        const char* msg = "";
        if (model_update_parameters(inst->data, &msg) != 0) return fmu_fail(inst, fn, "%s", msg);
    }
    return FMU_OK;
}

fmu_status_t fmu_other_type(void* c, const char* fn, size_t nvr)
{
    fmu_status_t st;
    fmu_instance_t* inst = fmu_checked(c, fn, FMU_S_ALIVE, &st);
    if (!inst) return st;
    if (nvr == 0) return FMU_OK;
    return fmu_fail(inst, fn, "this FMU has no variables of this type (unknown value reference)");
}

fmu_status_t fmu_unsupported(void* c, const char* fn)
{
    fmu_status_t st;
    fmu_instance_t* inst = fmu_checked(c, fn, FMU_S_ANY, &st);
    if (!inst) return st;
    return fmu_fail(inst, fn, "not supported by this FMU");
}

/* ---- stepping --------------------------------------------------------------------------- */

fmu_status_t fmu_do_step(void* c, const char* fn, double t, double h, double* last_time)
{
    fmu_status_t st;
    const char* msg = "";
    fmu_instance_t* inst = fmu_checked(c, fn, FMU_S_STEP_MODE, &st);
    if (!inst) return st;
    if (last_time) *last_time = inst->time;
    if (!(h > 0.0) || !isfinite(h)) return fmu_fail(inst, fn, "communication step size must be positive and finite");
    if (h > FMU_MAX_STEP_S) {
        return fmu_fail(inst, fn, "communication step size %.17g s exceeds the maximum of %g s", h, FMU_MAX_STEP_S);
    }
    if (!(fabs(t - inst->time) <= time_tolerance(inst->time))) {
        return fmu_fail(inst, fn, "communication point %.17g (expected %.17g)", t, inst->time);
    }
    if (!(t + h <= FMU_MAX_TIME_S)) {
        return fmu_fail(inst, fn, "the step would end at %.17g s, after the latest time this FMU simulates (%g s)",
                        t + h, FMU_MAX_TIME_S);
    }
    if (model_step(inst->data, t + h, time_tolerance(t + h), &msg) != 0) return fmu_fail(inst, fn, "%s", msg);
    inst->time = t + h;
    if (last_time) *last_time = inst->time;
    return FMU_OK;
}

/* ---- FMU state -------------------------------------------------------------------------- */

/* serialized layout (native byte order): magic u32, format u32, GUID hash u32, mode u32,
 * model data size u64, time f64, checksum u64 (FNV-1a over the bytes before it and the data),
 * then the model data */
#define SER_FORMAT 1u
#define SER_OFF_MAGIC 0
#define SER_OFF_FORMAT 4
#define SER_OFF_GUID 8
#define SER_OFF_MODE 12
#define SER_OFF_SIZE 16
#define SER_OFF_TIME 24
#define SER_OFF_SUM 32
#define SER_HEADER 40

static uint64_t fnv1a(uint64_t h, const unsigned char* p, size_t n)
{
    size_t i;
    for (i = 0; i < n; ++i) {
        h ^= p[i];
        h *= 1099511628211ull;
    }
    return h;
}

static uint32_t guid_hash(void)
{
    return (uint32_t)fnv1a(14695981039346656037ull, (const unsigned char*)MODEL_GUID, strlen(MODEL_GUID));
}

static uint64_t checksum(const unsigned char* header, const unsigned char* data, size_t n)
{
    return fnv1a(fnv1a(14695981039346656037ull, header, SER_OFF_SUM), data, n);
}

static fmu_saved_t* owned(fmu_instance_t* inst, const void* state)
{
    fmu_saved_t* s;
    for (s = inst->saved; s; s = s->next) {
        if ((const void*)s == state) return s->magic == SAVED_MAGIC ? s : NULL;
    }
    return NULL;
}

static fmu_saved_t* new_saved(fmu_instance_t* inst)
{
    fmu_saved_t* s = (fmu_saved_t*)inst->cb.alloc(1, sizeof *s);
    if (!s) return NULL;
    memset(s, 0, sizeof *s);
    s->data = (model_data_t*)inst->cb.alloc(1, model_data_size());
    if (!s->data) {
        inst->cb.free(s);
        return NULL;
    }
    s->magic = SAVED_MAGIC;
    s->next = inst->saved;
    inst->saved = s;
    return s;
}

static int is_live_mode(uint32_t mode)
{
    return mode == FMU_S_INSTANTIATED || mode == FMU_S_INIT_MODE || mode == FMU_S_STEP_MODE ||
           mode == FMU_S_TERMINATED;
}

fmu_status_t fmu_get_fmu_state(void* c, const char* fn, void** state)
{
    fmu_status_t st;
    fmu_saved_t* s;
    fmu_instance_t* inst = fmu_checked(c, fn, FMU_S_ALIVE, &st);
    if (!inst) return st;
    if (!state) return fmu_fail(inst, fn, "the FMU state argument is NULL");
    if (*state) {
        s = owned(inst, *state); /* reuse a state returned before */
        if (!s) return fmu_fail(inst, fn, "the FMU state to reuse was not made by this instance");
    } else {
        s = new_saved(inst);
        if (!s) return fmu_fail(inst, fn, "out of memory");
    }
    memcpy(s->data, inst->data, model_data_size());
    s->state = inst->state;
    s->time = inst->time;
    *state = s;
    return FMU_OK;
}

fmu_status_t fmu_set_fmu_state(void* c, const char* fn, void* state)
{
    fmu_status_t st;
    fmu_saved_t* s;
    fmu_instance_t* inst = fmu_checked(c, fn, FMU_S_ANY, &st); /* also restores from the error state */
    if (!inst) return st;
    s = state ? owned(inst, state) : NULL;
    if (!s) return fmu_fail(inst, fn, "not an FMU state of this instance");
    memcpy(inst->data, s->data, model_data_size());
    inst->state = s->state;
    inst->time = s->time;
    return FMU_OK;
}

fmu_status_t fmu_free_fmu_state(void* c, const char* fn, void** state)
{
    fmu_status_t st;
    fmu_saved_t *s, **p;
    fmu_instance_t* inst = fmu_checked(c, fn, FMU_S_ANY, &st);
    if (!inst) return st;
    if (!state) return fmu_fail(inst, fn, "the FMU state argument is NULL");
    if (!*state) return FMU_OK;
    s = owned(inst, *state);
    if (!s) return fmu_fail(inst, fn, "not an FMU state of this instance");
    for (p = &inst->saved; *p != s; p = &(*p)->next) {
    }
    *p = s->next;
    s->magic = 0;
    inst->cb.free(s->data);
    inst->cb.free(s);
    *state = NULL;
    return FMU_OK;
}

fmu_status_t fmu_serialized_size(void* c, const char* fn, void* state, size_t* size)
{
    fmu_status_t st;
    fmu_instance_t* inst = fmu_checked(c, fn, FMU_S_ALIVE, &st);
    if (!inst) return st;
    if (!size) return fmu_fail(inst, fn, "size is NULL");
    if (!state || !owned(inst, state)) return fmu_fail(inst, fn, "not an FMU state of this instance");
    *size = SER_HEADER + model_data_size();
    return FMU_OK;
}

fmu_status_t fmu_serialize(void* c, const char* fn, void* state, unsigned char buffer[], size_t size)
{
    fmu_status_t st;
    fmu_saved_t* s;
    uint32_t u32;
    uint64_t u64;
    const size_t n = model_data_size();
    fmu_instance_t* inst = fmu_checked(c, fn, FMU_S_ALIVE, &st);
    if (!inst) return st;
    s = state ? owned(inst, state) : NULL;
    if (!s) return fmu_fail(inst, fn, "not an FMU state of this instance");
    if (!buffer) return fmu_fail(inst, fn, "buffer is NULL");
    if (size != SER_HEADER + n) return fmu_fail(inst, fn, "buffer of %zu bytes, %zu needed", size, SER_HEADER + n);
    memset(buffer, 0, SER_HEADER);
    u32 = SAVED_MAGIC;
    memcpy(buffer + SER_OFF_MAGIC, &u32, 4);
    u32 = SER_FORMAT;
    memcpy(buffer + SER_OFF_FORMAT, &u32, 4);
    u32 = guid_hash();
    memcpy(buffer + SER_OFF_GUID, &u32, 4);
    u32 = (uint32_t)s->state;
    memcpy(buffer + SER_OFF_MODE, &u32, 4);
    u64 = (uint64_t)n;
    memcpy(buffer + SER_OFF_SIZE, &u64, 8);
    memcpy(buffer + SER_OFF_TIME, &s->time, 8);
    memcpy(buffer + SER_HEADER, s->data, n);
    u64 = checksum(buffer, buffer + SER_HEADER, n);
    memcpy(buffer + SER_OFF_SUM, &u64, 8);
    return FMU_OK;
}

fmu_status_t fmu_deserialize(void* c, const char* fn, const unsigned char buffer[], size_t size, void** state)
{
    fmu_status_t st;
    fmu_saved_t* s;
    uint32_t magic, format, guid, mode;
    uint64_t n, sum;
    double t;
    fmu_instance_t* inst = fmu_checked(c, fn, FMU_S_ANY, &st); /* a way back from the error state */
    if (!inst) return st;
    if (!buffer || !state) return fmu_fail(inst, fn, "buffer or FMU state argument is NULL");
    if (size < SER_HEADER) return fmu_fail(inst, fn, "buffer of %zu bytes is too short", size);
    memcpy(&magic, buffer + SER_OFF_MAGIC, 4);
    memcpy(&format, buffer + SER_OFF_FORMAT, 4);
    memcpy(&guid, buffer + SER_OFF_GUID, 4);
    memcpy(&mode, buffer + SER_OFF_MODE, 4);
    memcpy(&n, buffer + SER_OFF_SIZE, 8);
    memcpy(&t, buffer + SER_OFF_TIME, 8);
    memcpy(&sum, buffer + SER_OFF_SUM, 8);
    if (magic != SAVED_MAGIC || format != SER_FORMAT) return fmu_fail(inst, fn, "not a serialized FMU state");
    if (guid != guid_hash()) return fmu_fail(inst, fn, "the serialized FMU state is of another model");
    if (n != (uint64_t)model_data_size() || size != SER_HEADER + model_data_size()) {
        return fmu_fail(inst, fn, "serialized FMU state of %zu bytes, %zu expected", size,
                        SER_HEADER + model_data_size());
    }
    if (!is_live_mode(mode) || !isfinite(t) || sum != checksum(buffer, buffer + SER_HEADER, (size_t)n)) {
        return fmu_fail(inst, fn, "the serialized FMU state is corrupted (checksum or header)");
    }
    if (*state) {
        s = owned(inst, *state);
        if (!s) return fmu_fail(inst, fn, "the FMU state to reuse was not made by this instance");
    } else {
        s = new_saved(inst);
        if (!s) return fmu_fail(inst, fn, "out of memory");
    }
    memcpy(s->data, buffer + SER_HEADER, (size_t)n);
    s->state = (fmu_state_t)mode;
    s->time = t;
    *state = s;
    return FMU_OK;
}
