/*
 * fmu_model.h: the interface between the static FMI shell (the shared core
 * fmu_core.c behind the FMI 2.0 / 3.0 adapters fmi2_shell.c, fmi3_shell.c) and
 * the generated model part (model.c). Static file.
 *
 * Every variable is a Float64/Real scalar; its value reference is its index
 * in MODEL_VARS, which the generator writes from the model's one signal table
 * (the same one that names the C struct fields and the modelDescription.xml).
 */
#ifndef FMU_MODEL_H
#define FMU_MODEL_H

#include <stddef.h>

typedef enum { CAUSALITY_PARAMETER, CAUSALITY_INPUT, CAUSALITY_OUTPUT, CAUSALITY_INDEPENDENT } model_causality_t;
typedef enum { VARIABILITY_FIXED, VARIABILITY_TUNABLE, VARIABILITY_DISCRETE, VARIABILITY_CONTINUOUS } model_variability_t;

typedef struct {
    const char* name;
    model_causality_t causality;
    model_variability_t variability;
    double lo, hi;          /* accepted values (inputs and parameters); +-HUGE_VAL: only finite */
} model_var_t;

extern const model_var_t MODEL_VARS[];
extern const unsigned int MODEL_N_VARS;

/* All of the model's state is this one plain struct (the work pointers inside the generated
 * C are set before each use, none must survive a call): the FMU state is a copy of its
 * model_data_size() bytes. */
typedef struct model_data model_data_t;

size_t model_data_size(void);
/* start values of every variable, model reset */
void model_defaults(model_data_t* m);
/* store a value (the shell has checked reference, state and range) */
void model_set(model_data_t* m, unsigned int vr, double value);
/* read a value; outputs are computed from the current state and inputs */
double model_get(model_data_t* m, unsigned int vr);
/* leave initialization at the start time (tick 0): apply parameters; 0 on success, else *message says why */
int model_initialize(model_data_t* m, double start, const char** message);
/* apply tunable parameters changed during the simulation; 0 on success */
int model_update_parameters(model_data_t* m, const char** message);
/* advance to the absolute time t_end [s]: to the tick nearest to it, which must be within tolerance [s]
 * of it and not before the ticks already run (0 ticks: a step shorter than the tolerance); 0 on success */
int model_step(model_data_t* m, double t_end, double tolerance, const char** message);

#endif
