/*
 * hil_plant.c: the truth plant on the host for the HIL loop (the generated
 * plant C, double), stepped by the host between the firmware's answers.
 * Generic by index: the plant's inputs, outputs and state are structs of
 * doubles, addressed as arrays in the description's order; the host passes
 * the wiring (from the loop layout) once. Per tick it does what the
 * generated rollout does (generated/host/rollout_*.c): sample the outputs on
 * a tick where a loop is due, log every log_every ticks, integrate one RK4
 * step with the commands held. Hand-written, not generated.
 */
#include <string.h>

#include "truth.h"

#define EXPORT __attribute__((visibility("default")))
#define N_X (sizeof(truth_state_t) / sizeof(double))
#define N_U (sizeof(truth_inputs_t) / sizeof(double))
#define N_Y (sizeof(truth_outputs_t) / sizeof(double))
#define MAX_MAP 64

static truth_t pl;
static truth_inputs_t pin;
static truth_outputs_t pout;
static const double* exo;       /* n_ticks rows of n_exo */
static int n_exo, n_cmd, n_ctrl_in, n_ctrl_out, log_every;
static int u_from_exo[MAX_MAP];  /* plant input i <- exo column (-1: a command) */
static int u_cmd[MAX_MAP];       /* command j -> plant input */
static int cin_src[MAX_MAP];     /* controller input i <- exo column c (c >= 0) or plant output -1 - c */

EXPORT int plant_init(const double* params, const double* x0, const double* exo_rows, int n_exo_cols,
                      const int* wiring, int n_cmd_, int n_ctrl_in_, int n_ctrl_out_, int log_every_);
EXPORT void plant_sense(long k, float* cin);
EXPORT void plant_advance(long k0, long k1, const double* cmds, const double* ctrl_out, double* log);
EXPORT int plant_sizes(int* x, int* u, int* y);

int plant_sizes(int* x, int* u, int* y)
{
    *x = (int)N_X;
    *u = (int)N_U;
    *y = (int)N_Y;
    return 0;
}

/* wiring: N_U entries u_from_exo, n_cmd entries u_cmd, n_ctrl_in entries cin_src */
int plant_init(const double* params, const double* x0, const double* exo_rows, int n_exo_cols,
               const int* wiring, int n_cmd_, int n_ctrl_in_, int n_ctrl_out_, int log_every_)
{
    truth_params_t p;
    int st;
    if ((int)N_U > MAX_MAP || n_cmd_ > MAX_MAP || n_ctrl_in_ > MAX_MAP) return -1;
    memcpy(&p, params, sizeof p);
    st = truth_init(&pl, &p);
    if (st) return st;
    memcpy(pl.x.v, x0, sizeof pl.x.v);
    memset(&pin, 0, sizeof pin);
    memset(&pout, 0, sizeof pout);
    exo = exo_rows;
    n_exo = n_exo_cols;
    n_cmd = n_cmd_;
    n_ctrl_in = n_ctrl_in_;
    n_ctrl_out = n_ctrl_out_;
    log_every = log_every_;
    memcpy(u_from_exo, wiring, N_U * sizeof(int));
    memcpy(u_cmd, wiring + N_U, (size_t)n_cmd * sizeof(int));
    memcpy(cin_src, wiring + N_U + n_cmd, (size_t)n_ctrl_in * sizeof(int));
    return 0;
}

static void exo_into_inputs(long k)
{
    double* u = (double*)(void*)&pin;
    const double* e = exo + k * n_exo;
    size_t i;
    for (i = 0; i < N_U; ++i)
        if (u_from_exo[i] >= 0) u[i] = e[u_from_exo[i]];
}

/* the sensors of tick k (a tick on which a loop is due) and the controller inputs, rounded to float
 * as the float controller takes them */
void plant_sense(long k, float* cin)
{
    const double* y = (const double*)(const void*)&pout;
    const double* e = exo + k * n_exo;
    int i;
    exo_into_inputs(k);
    truth_output(&pl, &pin, &pout);
    for (i = 0; i < n_ctrl_in; ++i)
        cin[i] = (float)(cin_src[i] >= 0 ? e[cin_src[i]] : y[-1 - cin_src[i]]);
}

/* ticks k0 .. k1-1 with the commands held (k0: the tick just answered); log rows for ticks on the log
 * grid: state, plant outputs, controller outputs (as held) */
void plant_advance(long k0, long k1, const double* cmds, const double* ctrl_out, double* log)
{
    double* u = (double*)(void*)&pin;
    long k;
    int j;
    for (j = 0; j < n_cmd; ++j) u[u_cmd[j]] = cmds[j];
    for (k = k0; k < k1; ++k) {
        if (k != k0) exo_into_inputs(k);
        if (k % log_every == 0) {
            double* row = log + (k / log_every) * (long)(N_X + N_Y + (size_t)n_ctrl_out);
            memcpy(row, pl.x.v, sizeof pl.x.v);
            memcpy(row + N_X, &pout, sizeof pout);
            memcpy(row + N_X + N_Y, ctrl_out, (size_t)n_ctrl_out * sizeof(double));
        }
        truth_tick(&pl, &pin);
    }
}
