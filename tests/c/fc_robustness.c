/*
 * Robustness of a generated flight controller, compiled once per model with
 * -DFC=<prefix> (tde, pid, tde_f32, pid_f32) and run under AddressSanitizer and
 * UndefinedBehaviorSanitizer by tests/test_codegen.py.
 *
 * Checks: valid hover inputs give OK and motor commands in [0, F_max]; every
 * input set to NaN, +-Inf or +-1e30 for a whole frame is refused
 * (INPUT_INVALID) on the ticks that run a loop reading it, with the last valid
 * outputs held there, and never lets a command leave its range; random input
 * sequences never yield a non-finite or out-of-range command; NULL arguments
 * and out-of-range parameters are refused.
 * Prints "<N> passed, <M> failed" and exits non-zero on any failure.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../../codegen/firmware/fc_prefix.h"   /* the controller -DFC names, its types */

static long n_pass = 0, n_fail = 0;
#define CHECK(cond, ...) do { if (cond) { n_pass++; } else { n_fail++; if (n_fail < 20) { \
    fprintf(stderr, "FAIL %s:%d: ", __FILE__, __LINE__); fprintf(stderr, __VA_ARGS__); fputc('\n', stderr); } } } while (0)

static void hover_inputs(inputs_t* in)
{
    memset(in, 0, sizeof *in);
    in->ref_pos_z = (real_t)5;
    in->meas_pos_z = (real_t)5;
    in->meas_acc_z = (real_t)9.8;
    in->meas_q_w = (real_t)1;
}

static int motors_ok(const outputs_t* o, real_t fmax)
{
    const real_t m[4] = {o->cmd_F_1, o->cmd_F_2, o->cmd_F_3, o->cmd_F_4};
    int i;
    for (i = 0; i < 4; ++i) {
        if (!(m[i] >= (real_t)0 && m[i] <= fmax)) return 0;
    }
    return 1;
}

static int all_finite(const outputs_t* o)
{
    const real_t* v = (const real_t*)(const void*)o;
    size_t i;
    for (i = 0; i < sizeof *o / sizeof(real_t); ++i) {
        if (!isfinite(v[i])) return 0;
    }
    return 1;
}

static unsigned long long rng_state = 0x9E3779B97F4A7C15ull;
static double urand(void)
{
    rng_state ^= rng_state << 13; rng_state ^= rng_state >> 7; rng_state ^= rng_state << 17;
    return (double)(rng_state >> 11) / 9007199254740992.0;
}

int main(void)
{
    static fc_t fc;
    params_t prm;
    inputs_t in;
    outputs_t out, prev;
    real_t fmax;
    size_t n_in = sizeof in / sizeof(real_t), i;
    const double bad[5] = {NAN, INFINITY, -INFINITY, 1e30, -1e30};
    long k;
    int st, j;

    F(default_params)(&prm);
    CHECK(F(init)(&fc, &prm) == 0, "init with defaults");
    fmax = fc.params.FMAX_BLOCK.F_max;
    hover_inputs(&in);
    for (k = 0; k < 4000; ++k) {
        st = F(tick)(&fc, &in, &out);
        CHECK(st == 0, "hover tick %ld status %d", k, st);
        CHECK(motors_ok(&out, fmax) && all_finite(&out), "hover tick %ld outputs", k);
    }
    /* every input corrupted in turn for a whole frame (every phase of the schedule) */
    for (i = 0; i < n_in; ++i) {
        for (j = 0; j < 5; ++j) {
            real_t* v = (real_t*)(void*)&in;
            int refused = 0;
            hover_inputs(&in);
            v[i] = (real_t)bad[j];
            for (k = 0; k < CAT(FC_UPPER, _FRAME_TICKS); ++k) {
                prev = out;
                st = F(tick)(&fc, &in, &out);
                if (st & CAT(FC_UPPER, _INPUT_INVALID)) {
                    refused++;
                    CHECK(memcmp(&out, &prev, sizeof out) == 0, "input %zu = %g: outputs not held", i, bad[j]);
                } else {
                    CHECK(st == 0, "input %zu = %g: status %d", i, bad[j], st);
                }
                CHECK(motors_ok(&out, fmax) && all_finite(&out), "input %zu = %g: outputs", i, bad[j]);
            }
            CHECK(refused > 0, "input %zu = %g never refused in a frame", i, bad[j]);
            CHECK(!F(inputs_valid)(&in), "inputs_valid with input %zu = %g", i, bad[j]);
            hover_inputs(&in);
            for (k = 0; k < CAT(FC_UPPER, _FRAME_TICKS); ++k) {
                st = F(tick)(&fc, &in, &out);
                CHECK(st == 0, "valid tick after bad input %zu: status %d", i, st);
                CHECK(motors_ok(&out, fmax), "valid tick after bad input %zu", i);
            }
        }
    }
    /* random sequences: plausible values, wild values and non-finite ones */
    for (k = 0; k < 200000; ++k) {
        real_t* v = (real_t*)(void*)&in;
        double r = urand();
        hover_inputs(&in);
        for (i = 0; i < n_in; ++i) {
            double u = urand();
            if (r < 0.6) v[i] += (real_t)((u - 0.5) * 2.0);            /* near hover */
            else if (r < 0.9) v[i] = (real_t)((u - 0.5) * 2e3);        /* wild but finite */
            else if (u < 0.05) v[i] = (real_t)bad[(int)(u * 100) % 5]; /* non-finite or huge */
        }
        st = F(tick)(&fc, &in, &out);
        CHECK(motors_ok(&out, fmax) && all_finite(&out), "random tick %ld status %d", k, st);
    }
    /* misuse */
    CHECK(F(tick)(NULL, &in, &out) == CAT(FC_UPPER, _NULL_ARGUMENT), "tick(NULL fc)");
    CHECK(F(tick)(&fc, &in, NULL) == CAT(FC_UPPER, _NULL_ARGUMENT), "tick(NULL out)");
    {   /* no inputs: refused on every tick that would read them, never a crash */
        int refused = 0;
        for (k = 0; k < CAT(FC_UPPER, _FRAME_TICKS); ++k) {
            st = F(tick)(&fc, NULL, &out);
            refused += (st & CAT(FC_UPPER, _INPUT_INVALID)) != 0;
        }
        CHECK(refused > 0, "tick(NULL in) never refused");
    }
    CHECK(F(init)(NULL, &prm) == CAT(FC_UPPER, _NULL_ARGUMENT), "init(NULL)");
    hover_inputs(&in);
    CHECK(F(inputs_valid)(&in), "inputs_valid of a hover frame");
    CHECK(!F(inputs_valid)(NULL), "inputs_valid(NULL)");
    for (j = 0; j < 3; ++j) {    /* non-finite parameters are refused like out-of-range ones */
        params_t bad_prm = prm;
        bad_prm.FMAX_BLOCK.F_max = (real_t)bad[j];
        CHECK(!F(params_valid)(&bad_prm), "params_valid with F_max = %g", bad[j]);
        CHECK(F(set_params)(&fc, &bad_prm) == CAT(FC_UPPER, _PARAM_INVALID), "set_params with F_max = %g", bad[j]);
    }
    prm.FMAX_BLOCK.F_max = (real_t)-1;
    CHECK(F(init)(&fc, &prm) == CAT(FC_UPPER, _PARAM_INVALID), "init with F_max = -1");
    CHECK(fc.params.FMAX_BLOCK.F_max > (real_t)0, "defaults in use after refused parameters");
    hover_inputs(&in);
    CHECK(F(tick)(&fc, &in, &out) == 0, "tick after refused parameters");
    printf("%s: %ld passed, %ld failed\n", STR(FC), n_pass, n_fail);
    return n_fail ? 1 : 0;
}
