/*
 * fmu_core.h: the version-independent co-simulation core of the FMUs (static
 * file, in the manner of the Modelica Reference-FMUs). fmi2_shell.c and
 * fmi3_shell.c are thin adapters that map the FMI 2.0 / 3.0 API onto it.
 *
 * The core owns the instance (name, callbacks as plain function pointers,
 * state, log mask, time, model data), the state machine and its checks,
 * logging with categories, value-reference and range checks of the Float64
 * get/set, initialization, doStep, reset, terminate, free, and the FMU state
 * (get/set/free/serialize/deserialize).
 *
 * Error state: every call that returns FMU_ERROR (misuse: bad arguments, a
 * call not allowed in the current state, an unknown value reference, an
 * out-of-range or non-finite value, a fixed parameter after initialization,
 * ...; or a failed step) moves the instance to FMU_S_ERROR. From there every
 * call returns FMU_ERROR except fmu_free_instance, fmu_reset (back to
 * instantiated), fmu_terminate (accepted, the instance stays in the error
 * state), fmu_set_fmu_state with a state saved before (restores it, as the
 * standard allows), and fmu_free_fmu_state / fmu_deserialize_fmu_state (so
 * that saved states can be restored or released).
 *
 * The model-specific part is in model.c (generated) behind fmu_model.h.
 */
#ifndef FMU_CORE_H
#define FMU_CORE_H

#include <stddef.h>

#include "fmu_model.h"

/* same order and values as fmi2Status / fmi3Status */
typedef enum { FMU_OK = 0, FMU_WARNING = 1, FMU_DISCARD = 2, FMU_ERROR = 3, FMU_FATAL = 4 } fmu_status_t;

typedef enum {
    FMU_S_INSTANTIATED = 1 << 0,
    FMU_S_INIT_MODE = 1 << 1,
    FMU_S_STEP_MODE = 1 << 2, /* FMI 2.0: stepComplete */
    FMU_S_TERMINATED = 1 << 3,
    FMU_S_ERROR = 1 << 4
} fmu_state_t;

#define FMU_S_ANY (FMU_S_INSTANTIATED | FMU_S_INIT_MODE | FMU_S_STEP_MODE | FMU_S_TERMINATED | FMU_S_ERROR)
#define FMU_S_ALIVE (FMU_S_INSTANTIATED | FMU_S_INIT_MODE | FMU_S_STEP_MODE | FMU_S_TERMINATED)

/* log categories (the same list is in modelDescription.xml) */
#define FMU_CAT_EVENTS 0
#define FMU_CAT_WARNING 1
#define FMU_CAT_ERROR 2
#define FMU_CAT_ALL 3
#define FMU_N_CATEGORIES 4
extern const char* const FMU_CATEGORIES[FMU_N_CATEGORIES];

/* Version-neutral logger: env is the core's copy of the adapter's environment
 * blob (see fmu_instantiate), so an adapter can keep its importer's callbacks there. */
typedef void (*fmu_logger_t)(const void* env, const char* instance_name, fmu_status_t status, const char* category,
                             const char* message);
typedef void* (*fmu_alloc_t)(size_t n, size_t size); /* zero-filled, like calloc */
typedef void (*fmu_free_t)(void* p);

typedef struct {
    fmu_logger_t logger; /* may be NULL: nothing is logged */
    fmu_alloc_t alloc;   /* required */
    fmu_free_t free;     /* required */
} fmu_callbacks_t;

typedef struct fmu_instance fmu_instance_t;
typedef struct fmu_saved fmu_saved_t; /* an FMU state (FMI 2.0 fmi2FMUstate, FMI 3.0 fmi3FMUState) */

typedef unsigned int fmu_vr_t;

/* Creates an instance, or returns NULL (after a message through cb->logger, called with the
 * caller's env) if the name is missing, the token differs from MODEL_GUID or memory is short.
 * env/env_size: a blob copied into the instance and passed to the logger (may be NULL/0). */
fmu_instance_t* fmu_instantiate(const char* fn, const char* name, const char* token, const fmu_callbacks_t* cb,
                                const void* env, size_t env_size, int logging_on);
/* Frees the instance, its model data and every FMU state it still owns. NULL-safe. */
void fmu_free_instance(void* c);

/* The instance behind c if c is one and its state is in `allowed`; else NULL with *status set
 * (and, for a live instance in a wrong state, a message and the error state). */
fmu_instance_t* fmu_checked(void* c, const char* fn, unsigned int allowed, fmu_status_t* status);
/* Logs "fn: message" in logStatusError, moves the instance to the error state, returns FMU_ERROR. */
fmu_status_t fmu_fail(fmu_instance_t* inst, const char* fn, const char* fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;
/* Logs in a category (respecting the log mask), no change of state. */
void fmu_log(fmu_instance_t* inst, fmu_status_t status, int category, const char* fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;
fmu_state_t fmu_state(const fmu_instance_t* inst);
double fmu_time(const fmu_instance_t* inst);
const void* fmu_env(const fmu_instance_t* inst);

/* Each of the following checks the instance and its state first (c may be anything). */
fmu_status_t fmu_set_debug_logging(void* c, const char* fn, int logging_on, size_t n, const char* const categories[]);
fmu_status_t fmu_setup_experiment(void* c, const char* fn, double start, int stop_defined, double stop);
fmu_status_t fmu_enter_initialization_mode(void* c, const char* fn);
fmu_status_t fmu_exit_initialization_mode(void* c, const char* fn);
fmu_status_t fmu_terminate(void* c, const char* fn);
fmu_status_t fmu_reset(void* c, const char* fn);
fmu_status_t fmu_get_float64(void* c, const char* fn, const fmu_vr_t vr[], size_t nvr, double values[],
                             size_t n_values);
fmu_status_t fmu_set_float64(void* c, const char* fn, const fmu_vr_t vr[], size_t nvr, const double values[],
                             size_t n_values);
/* Get/set of a variable type this FMU has none of: nvr == 0 is a no-op, else an unknown value reference. */
fmu_status_t fmu_other_type(void* c, const char* fn, size_t nvr);
/* last_time may be NULL; it receives the time reached (also after a refused step). */
fmu_status_t fmu_do_step(void* c, const char* fn, double t, double h, double* last_time);
/* A function this FMU does not provide (capability flag false): an error. */
fmu_status_t fmu_unsupported(void* c, const char* fn);

/* FMU state: a copy of the model data, time and mode, owned by the instance. */
fmu_status_t fmu_get_fmu_state(void* c, const char* fn, void** state);
fmu_status_t fmu_set_fmu_state(void* c, const char* fn, void* state);
fmu_status_t fmu_free_fmu_state(void* c, const char* fn, void** state);
fmu_status_t fmu_serialized_size(void* c, const char* fn, void* state, size_t* size);
fmu_status_t fmu_serialize(void* c, const char* fn, void* state, unsigned char buffer[], size_t size);
fmu_status_t fmu_deserialize(void* c, const char* fn, const unsigned char buffer[], size_t size, void** state);

#endif
