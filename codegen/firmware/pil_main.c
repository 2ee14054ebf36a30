/*
 * pil_main.c: processor-in-the-loop replay of a generated flight controller.
 * Compiled once per controller with -DFC=<prefix> (tde_f32, pid_f32), for the
 * Cortex-M4F target (with pil_target.c) and for the host (with pil_host.c):
 * the same code on both sides, so their outputs can be compared tick by tick.
 * Hand-written, not generated.
 *
 * The controller is initialised from its generated default parameters (the
 * committed gains and vehicle values), then every recorded input row is fed
 * to <FC>_tick() in order, one row per 0.5 ms tick.
 *
 * The same file works for the double controllers (-DFC=tde, pid) on the host:
 * the files always hold float32, converted at the boundary.
 *
 * Input file (little-endian):
 *   uint32 magic PIL_IN_MAGIC, uint32 n_ticks, uint32 n_in, uint32 0
 *   n_ticks rows of n_in float32 (the fields of <FC>_inputs_t in order)
 * Output file:
 *   n_ticks rows of: n_out float32 (<FC>_outputs_t, rounded to float32 for
 *                    the double controller), int32 tick status, uint32
 *                    counter difference across the <FC>_tick() call
 *                    and, in a profiling build (-DPIL_PROF_N=n, see pil_profile.c,
 *                    made by codegen/firmware/program.py), n uint32 instructions and
 *                    n uint32 calls of each profiled function within the tick
 *   trailer of 8 uint32: PIL_OUT_MAGIC, n_ticks, n_out, init status,
 *                    counter overhead, counter over 100 NOPs, stack bytes used,
 *                    profiled functions n | (instructions a profiling wrapper adds
 *                    to a call) << 16 (0 without profiling)
 * The counter difference includes the call itself; the overhead of the two
 * reads around it is subtracted here.
 */
#include <string.h>

#include "pil_io.h"

#include "fc_prefix.h"

#define PIL_IN_MAGIC 0x31494C50u  /* "PLI1" */
#define PIL_OUT_MAGIC 0x314F4C50u /* "PLO1" */
#define N_IN (sizeof(inputs_t) / sizeof(real_t))
#define N_OUT (sizeof(outputs_t) / sizeof(real_t))
#ifdef PIL_PROF_N
extern uint32_t pil_prof[PIL_PROF_N];       /* pil_profile.c: instructions inside each function this tick */
extern uint32_t pil_prof_calls[PIL_PROF_N]; /* ... and its calls */
uint32_t pil_prof_extra(void);              /* what a profiling wrapper adds to one call */
#define PROF_WORDS (2u * PIL_PROF_N)
#else
#define PROF_WORDS 0u
#endif
#define ROW (N_OUT + 2u + PROF_WORDS) /* words per output row */
#define CHUNK 128u       /* ticks per file transfer (about 13 KB each way) */

static fc_t fc;
static float in_raw[CHUNK][N_IN];
static uint32_t out_raw[CHUNK][ROW];

/* The files hold float32 whatever the controller's precision (the double
 * controller is replayed on the host from the same record). */
static void load_inputs(inputs_t* in, const float* raw)
{
    real_t* v = (real_t*)(void*)in;
    size_t i;
    for (i = 0; i < N_IN; ++i) v[i] = (real_t)raw[i];
}

static void store_row(uint32_t* row, const outputs_t* out, int status, uint32_t count)
{
    const real_t* v = (const real_t*)(const void*)out;
    int32_t st = (int32_t)status;
    size_t i;
    for (i = 0; i < N_OUT; ++i) {
        float f = (float)v[i];
        memcpy(&row[i], &f, sizeof f);
    }
    memcpy(&row[N_OUT], &st, sizeof st);
    row[N_OUT + 1u] = count;
#ifdef PIL_PROF_N
    memcpy(&row[N_OUT + 2u], pil_prof, sizeof pil_prof);
    memcpy(&row[N_OUT + 2u + PIL_PROF_N], pil_prof_calls, sizeof pil_prof_calls);
#endif
}

int pil_replay(const char* in_name, const char* out_name)
{
    params_t prm;
    inputs_t in;
    outputs_t out;
    uint32_t hdr[4], trailer[8];
    uint32_t n_ticks, done = 0u, overhead;
    int hin, hout, init_status;

    hin = pil_open_read(in_name);
    if (hin < 0) {
        pil_log("PIL: cannot open the input record\n");
        return 10;
    }
    if (pil_read(hin, hdr, sizeof hdr) != sizeof hdr || hdr[0] != PIL_IN_MAGIC || hdr[2] != N_IN) {
        pil_log("PIL: input record header does not match this controller\n");
        pil_close(hin);
        return 11;
    }
    n_ticks = hdr[1];
    hout = pil_open_write(out_name);
    if (hout < 0) {
        pil_log("PIL: cannot open the output file\n");
        pil_close(hin);
        return 12;
    }

    F(default_params)(&prm);
    init_status = F(init)(&fc, &prm);
    overhead = pil_counter_overhead();

    while (done < n_ticks) {
        uint32_t n = (n_ticks - done < CHUNK) ? n_ticks - done : CHUNK, k;
        if (pil_read(hin, in_raw, n * sizeof in_raw[0]) != n * sizeof in_raw[0]) {
            pil_log("PIL: input record is shorter than its header says\n");
            pil_close(hin);
            pil_close(hout);
            return 13;
        }
        for (k = 0u; k < n; ++k) {
            uint32_t c0, c1;
            int st;
            load_inputs(&in, in_raw[k]);
#ifdef PIL_PROF_N
            memset(pil_prof, 0, sizeof pil_prof);
            memset(pil_prof_calls, 0, sizeof pil_prof_calls);
#endif
            /* measured: one controller tick, as firmware would call it */
            c0 = pil_counter();
            st = F(tick)(&fc, &in, &out);
            c1 = pil_counter();
            store_row(out_raw[k], &out, st, (c1 - c0) - overhead);
        }
        if (pil_write(hout, out_raw, n * sizeof out_raw[0]) != n * sizeof out_raw[0]) {
            pil_log("PIL: writing the outputs failed\n");
            pil_close(hin);
            pil_close(hout);
            return 14;
        }
        done += n;
    }

    trailer[0] = PIL_OUT_MAGIC;
    trailer[1] = n_ticks;
    trailer[2] = (uint32_t)N_OUT;
    trailer[3] = (uint32_t)init_status;
    trailer[4] = overhead;
    trailer[5] = pil_counter_nop100();
    trailer[6] = pil_stack_used();
#ifdef PIL_PROF_N
    trailer[7] = (uint32_t)PIL_PROF_N | (pil_prof_extra() << 16);
#else
    trailer[7] = 0u;
#endif
    if (pil_write(hout, trailer, sizeof trailer) != sizeof trailer) {
        pil_log("PIL: writing the trailer failed\n");
        pil_close(hin);
        pil_close(hout);
        return 15;
    }
    pil_close(hin);
    pil_close(hout);
    return 0;
}
