/*
 * Random FMI call sequences against an FMU's sources, compiled with the FMU's
 * shell and model part (-DFMI_VERSION=2 or 3) under AddressSanitizer and
 * UndefinedBehaviorSanitizer by tests/test_fmu.py.
 *
 * First the named misuse cases (unknown value reference, wrong number of
 * values, NaN input, doStep before initialization, a fixed parameter set after
 * initialization, NULL callbacks / logger) must each return an error status
 * with a log message and leave the instance in the error state, where every
 * later call is refused until a reset (or the restore of a saved FMU state);
 * the FMU state must round-trip (get, serialize, deserialize, set) and a
 * corrupted serialized state must be refused. Then thousands of random calls
 * (FMU-state calls included) in random states must never crash, leak or
 * corrupt memory. Prints the counts and "<N> passed, <M> failed".
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "config.h"
#include "fmu_model.h"
#if FMI_VERSION == 2
#include "fmi2Functions.h"
#else
#include "fmi3Functions.h"
#endif

static long n_pass = 0, n_fail = 0, n_logged = 0, n_calls = 0, n_error = 0, n_state = 0, n_state_ok = 0;
#define CHECK(cond, ...) do { if (cond) { n_pass++; } else { n_fail++; fprintf(stderr, "FAIL %d: ", __LINE__); \
    fprintf(stderr, __VA_ARGS__); fputc('\n', stderr); } } while (0)

static unsigned long long rng = 88172645463325252ull;
static unsigned int rnd(unsigned int n)
{
    rng ^= rng << 13; rng ^= rng >> 7; rng ^= rng << 17;
    return (unsigned int)(rng % n);
}

#if FMI_VERSION == 2
typedef fmi2Component inst_t;
#define ST_OK fmi2OK
#define ST_ERROR fmi2Error
static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String cat,
                   fmi2String msg, ...)
{
    (void)env; (void)name; (void)status; (void)cat;
    if (msg && msg[0]) n_logged++;
}
static const fmi2CallbackFunctions CB = {logger, calloc, free, NULL, NULL};
static const fmi2CallbackFunctions CB_NO_ALLOC = {logger, NULL, NULL, NULL, NULL};
static inst_t make(void) { return fmi2Instantiate("fuzz", fmi2CoSimulation, MODEL_GUID, "", &CB, fmi2False, fmi2False); }
static int enter_init(inst_t c) { fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0); return fmi2EnterInitializationMode(c); }
static int exit_init(inst_t c) { return fmi2ExitInitializationMode(c); }
static int set(inst_t c, const unsigned int* vr, size_t n, const double* v, size_t nv) { (void)nv; return fmi2SetReal(c, vr, n, v); }
static int get(inst_t c, const unsigned int* vr, size_t n, double* v, size_t nv) { (void)nv; return fmi2GetReal(c, vr, n, v); }
static int step(inst_t c, double t, double h) { return fmi2DoStep(c, t, h, fmi2True); }
static int terminate(inst_t c) { return fmi2Terminate(c); }
static int reset(inst_t c) { return fmi2Reset(c); }
static void release(inst_t c) { fmi2FreeInstance(c); }
static int get_state(inst_t c, void** s) { return fmi2GetFMUstate(c, s); }
static int set_state(inst_t c, void* s) { return fmi2SetFMUstate(c, s); }
static int free_state(inst_t c, void** s) { return fmi2FreeFMUstate(c, s); }
static int state_size(inst_t c, void* s, size_t* n) { return fmi2SerializedFMUstateSize(c, s, n); }
static int serialize(inst_t c, void* s, unsigned char* b, size_t n) { return fmi2SerializeFMUstate(c, s, (fmi2Byte*)b, n); }
static int deserialize(inst_t c, const unsigned char* b, size_t n, void** s)
{ return fmi2DeSerializeFMUstate(c, (const fmi2Byte*)b, n, s); }
#else
typedef fmi3Instance inst_t;
#define ST_OK fmi3OK
#define ST_ERROR fmi3Error
static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String cat, fmi3String msg)
{
    (void)env; (void)status; (void)cat;
    if (msg && msg[0]) n_logged++;
}
static inst_t make(void)
{
    return fmi3InstantiateCoSimulation("fuzz", MODEL_GUID, "", fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0,
                                       NULL, logger, NULL);
}
static int enter_init(inst_t c) { return fmi3EnterInitializationMode(c, fmi3False, 0.0, 0.0, fmi3False, 0.0); }
static int exit_init(inst_t c) { return fmi3ExitInitializationMode(c); }
static int set(inst_t c, const unsigned int* vr, size_t n, const double* v, size_t nv) { return fmi3SetFloat64(c, vr, n, v, nv); }
static int get(inst_t c, const unsigned int* vr, size_t n, double* v, size_t nv) { return fmi3GetFloat64(c, vr, n, v, nv); }
static int step(inst_t c, double t, double h)
{
    fmi3Boolean a, b, e;
    fmi3Float64 last;
    return fmi3DoStep(c, t, h, fmi3True, &a, &b, &e, &last);
}
static int terminate(inst_t c) { return fmi3Terminate(c); }
static int reset(inst_t c) { return fmi3Reset(c); }
static void release(inst_t c) { fmi3FreeInstance(c); }
static int get_state(inst_t c, void** s) { return fmi3GetFMUState(c, s); }
static int set_state(inst_t c, void* s) { return fmi3SetFMUState(c, s); }
static int free_state(inst_t c, void** s) { return fmi3FreeFMUState(c, s); }
static int state_size(inst_t c, void* s, size_t* n) { return fmi3SerializedFMUStateSize(c, s, n); }
static int serialize(inst_t c, void* s, unsigned char* b, size_t n) { return fmi3SerializeFMUState(c, s, b, n); }
static int deserialize(inst_t c, const unsigned char* b, size_t n, void** s)
{ return fmi3DeserializeFMUState(c, b, n, s); }
#endif

/* every output, after one step with fixed inputs */
static int outputs(inst_t c, double* y, size_t* ny)
{
    unsigned int j;
    size_t n = 0;
    int st = ST_OK;
    for (j = 0; j < MODEL_N_VARS; ++j) {
        if (MODEL_VARS[j].causality == CAUSALITY_OUTPUT) {
            st |= get(c, &j, 1, &y[n], 1);
            n++;
        }
    }
    *ny = n;
    return st;
}

static void set_inputs(inst_t c, unsigned int k)
{
    unsigned int j;
    for (j = 0; j < MODEL_N_VARS; ++j) {
        if (MODEL_VARS[j].causality == CAUSALITY_INPUT) {
            double x = 0.01 * (double)((k * 7u + j * 13u) % 17u);
            set(c, &j, 1, &x, 1);
        }
    }
}

/* after one misuse every call is refused (also logged) until reset or restore */
static int refused_until_reset(inst_t c, unsigned int in, double t)
{
    double v[2] = {0.0, 0.0};
    unsigned int vr[1];
    void* s = NULL;
    int ok = 1, k;
    vr[0] = in;
    for (k = 0; k < 3; ++k) {
        long logged = n_logged;
        ok &= step(c, t, 0.0005) == ST_ERROR && n_logged > logged;
        ok &= get(c, vr, 1, v, 1) == ST_ERROR;
        ok &= set(c, vr, 1, v, 1) == ST_ERROR;
        ok &= enter_init(c) == ST_ERROR && exit_init(c) == ST_ERROR;
        ok &= get_state(c, &s) == ST_ERROR && s == NULL;
    }
    ok &= terminate(c) == ST_OK;              /* accepted, the instance stays in the error state */
    ok &= step(c, t, 0.0005) == ST_ERROR;
    return ok;
}

static unsigned int find(model_causality_t causality, int fixed)
{
    unsigned int i;
    for (i = 0; i < MODEL_N_VARS; ++i) {
        if (MODEL_VARS[i].causality == causality &&
            (fixed < 0 || (MODEL_VARS[i].variability == VARIABILITY_FIXED) == (fixed == 1))) return i;
    }
    return MODEL_N_VARS;
}

int main(void)
{
    inst_t c;
    double v[8], t = 0.0;
    unsigned int vr[8];
    long logged;
    const unsigned int in = find(CAUSALITY_INPUT, -1), out = find(CAUSALITY_OUTPUT, -1);
    const unsigned int fixed = find(CAUSALITY_PARAMETER, 1);
    long k;

    /* ---- named misuse: each answered with an error and a log message, then the error state ---- */
    c = make();
    CHECK(c != NULL, "instantiate");
    logged = n_logged; vr[0] = MODEL_N_VARS + 7u;
    CHECK(get(c, vr, 1, v, 1) == ST_ERROR && n_logged > logged, "unknown value reference");
    CHECK(refused_until_reset(c, in, 0.0), "error state after an unknown value reference");
    CHECK(reset(c) == ST_OK, "reset from the error state");
    logged = n_logged;
    CHECK(step(c, 0.0, 0.0005) == ST_ERROR && n_logged > logged, "doStep before initialization");
    CHECK(refused_until_reset(c, in, 0.0) && reset(c) == ST_OK, "error state after doStep before initialization");
    vr[0] = in; v[0] = NAN; logged = n_logged;
    CHECK(set(c, vr, 1, v, 1) == ST_ERROR && n_logged > logged, "NaN input");
    CHECK(refused_until_reset(c, in, 0.0) && reset(c) == ST_OK, "error state after a NaN input");
    vr[0] = out; v[0] = 1.0; logged = n_logged;
    CHECK(set(c, vr, 1, v, 1) == ST_ERROR && n_logged > logged, "set of an output");
    CHECK(refused_until_reset(c, in, 0.0) && reset(c) == ST_OK, "error state after the set of an output");
#if FMI_VERSION == 3
    vr[0] = in; vr[1] = in; v[0] = v[1] = 0.0; logged = n_logged;
    CHECK(set(c, vr, 2, v, 1) == ST_ERROR && n_logged > logged, "wrong number of values");
    CHECK(refused_until_reset(c, in, 0.0) && reset(c) == ST_OK, "error state after a wrong number of values");
    CHECK(get(c, vr, 2, v, 3) == ST_ERROR && reset(c) == ST_OK, "wrong number of values (get)");
#endif
    CHECK(enter_init(c) == ST_OK && exit_init(c) == ST_OK, "initialization");
    if (fixed < MODEL_N_VARS) {
        vr[0] = fixed; v[0] = MODEL_VARS[fixed].lo > -1e300 ? MODEL_VARS[fixed].lo : 0.0; logged = n_logged;
        CHECK(set(c, vr, 1, v, 1) == ST_ERROR && n_logged > logged, "fixed parameter after initialization");
        CHECK(refused_until_reset(c, in, 0.0), "error state after a fixed parameter");
        CHECK(reset(c) == ST_OK && enter_init(c) == ST_OK && exit_init(c) == ST_OK, "reset recovers");
    }
    logged = n_logged;
    CHECK(step(c, 0.0, 0.0003) == ST_ERROR && n_logged > logged, "step not a multiple of the tick");
    CHECK(refused_until_reset(c, in, 0.0), "calls after a failed step are refused (error state)");
    CHECK(reset(c) == ST_OK && enter_init(c) == ST_OK && exit_init(c) == ST_OK, "reset recovers");
    CHECK(step(c, 0.0, 0.0005) == ST_OK, "step after reset");

    /* ---- FMU state: get, serialize, deserialize, set; corrupted buffers refused ---- */
    {
        void *s1 = NULL, *s2 = NULL, *s3 = NULL;
        size_t nbuf = 0, ny = 0, ny2 = 0, i;
        unsigned char* buf;
        double ya[64], yb[64], tc;
        unsigned int kk;
        t = 0.0005;
        for (kk = 0; kk < 20; ++kk, t += 0.0005) { set_inputs(c, kk); step(c, t, 0.0005); }
        CHECK(get_state(c, &s1) == ST_OK && s1 != NULL, "get FMU state");
        CHECK(state_size(c, s1, &nbuf) == ST_OK && nbuf > model_data_size(), "serialized size");
        buf = (unsigned char*)calloc(1, nbuf);
        CHECK(serialize(c, s1, buf, nbuf) == ST_OK, "serialize");
        CHECK(deserialize(c, buf, nbuf, &s2) == ST_OK && s2 != NULL && s2 != s1, "deserialize");
        for (kk = 0; kk < 20; ++kk) { set_inputs(c, 100u + kk); step(c, t + 0.0005 * kk, 0.0005); }
        outputs(c, ya, &ny);
        CHECK(set_state(c, s2) == ST_OK, "set the deserialized state");
        for (kk = 0; kk < 20; ++kk) { set_inputs(c, 100u + kk); step(c, t + 0.0005 * kk, 0.0005); }
        outputs(c, yb, &ny2);
        CHECK(ny == ny2 && ny > 0 && memcmp(ya, yb, ny * sizeof ya[0]) == 0, "same outputs after the restore");
        CHECK(get_state(c, &s1) == ST_OK, "get FMU state into a state returned before (reuse)");
        tc = t + 0.01; /* the instance's time now */
        for (i = 0; i < nbuf; i += 1 + nbuf / 37) {
            buf[i] ^= 0x5Au;
            logged = n_logged;
            CHECK(deserialize(c, buf, nbuf, &s3) == ST_ERROR && s3 == NULL && n_logged > logged,
                  "corrupted byte %zu refused", i);
            CHECK(step(c, tc, 0.0005) == ST_ERROR, "error state after a corrupted buffer");
            CHECK(set_state(c, s2) == ST_OK && step(c, t, 0.0005) == ST_OK,
                  "a saved state restores from the error state");
            tc = t + 0.0005;
            buf[i] ^= 0x5Au;
        }
        CHECK(deserialize(c, buf, nbuf - 1, &s3) == ST_ERROR && reset(c) == ST_OK, "short buffer refused");
        CHECK(serialize(c, s1, buf, nbuf + 1) == ST_ERROR && reset(c) == ST_OK, "wrong buffer size refused");
        CHECK(set_state(c, (void*)buf) == ST_ERROR && reset(c) == ST_OK, "foreign FMU state refused");
        CHECK(free_state(c, &s2) == ST_OK && s2 == NULL && free_state(c, &s2) == ST_OK, "free FMU state");
        CHECK(set_state(c, s1) == ST_OK && step(c, t + 0.01, 0.0005) == ST_OK, "restore after reset");
        free(buf);
        /* s1 is still owned: freed with the instance */
    }
    CHECK(terminate(c) == ST_OK, "terminate");
    release(c);
#if FMI_VERSION == 2
    CHECK(fmi2Instantiate("x", fmi2CoSimulation, MODEL_GUID, "", NULL, fmi2False, fmi2False) == NULL, "NULL callbacks");
    CHECK(fmi2Instantiate("x", fmi2CoSimulation, MODEL_GUID, "", &CB_NO_ALLOC, fmi2False, fmi2False) == NULL,
          "no allocator");
    CHECK(fmi2Instantiate("x", fmi2CoSimulation, "{wrong}", "", &CB, fmi2False, fmi2False) == NULL, "wrong GUID");
    CHECK(fmi2DoStep(NULL, 0.0, 0.0005, fmi2True) == fmi2Error, "NULL instance");
#else
    c = fmi3InstantiateCoSimulation("x", MODEL_GUID, "", fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0, NULL,
                                    NULL, NULL);
    CHECK(c != NULL, "NULL logger accepted (nothing is logged)");
    vr[0] = MODEL_N_VARS;
    CHECK(fmi3GetFloat64(c, vr, 1, v, 1) == fmi3Error, "errors without a logger");
    fmi3FreeInstance(c);
    CHECK(fmi3InstantiateCoSimulation("x", "wrong", "", 0, 0, 0, 0, NULL, 0, NULL, logger, NULL) == NULL, "wrong token");
    CHECK(fmi3DoStep(NULL, 0.0, 0.0005, 0, NULL, NULL, NULL, NULL) == fmi3Error, "NULL instance");
#endif

    /* ---- random call sequences (FMU-state calls included) ---- */
    {
        void* pool[4] = {NULL, NULL, NULL, NULL};
        unsigned char ser[1 << 16];
        c = make();
        for (k = 0; k < 20000; ++k) {
            unsigned int op = rnd(18), n = 1u + rnd(4), i, p = rnd(4);
            int st = ST_OK;
            for (i = 0; i < n; ++i) {
                vr[i] = rnd(10) == 0 ? MODEL_N_VARS + rnd(50) : rnd(MODEL_N_VARS);
                switch (rnd(8)) {
                case 0: v[i] = NAN; break;
                case 1: v[i] = INFINITY; break;
                case 2: v[i] = -1e30; break;
                default: v[i] = ((double)rnd(2001) - 1000.0) / 100.0;
                }
            }
            n_calls++;
            switch (op) {
            case 0: st = set(c, vr, n, v, rnd(5) == 0 ? n + 1 : n); break;
            case 1: st = get(c, vr, n, v, rnd(5) == 0 ? n - 1 : n); break;
            case 2: st = step(c, t, rnd(6) == 0 ? 0.0007 : 0.0005 * (1 + rnd(3))); if (st == ST_OK) t += 0.0005; break;
            case 3: st = enter_init(c); break;
            case 4: st = exit_init(c); break;
            case 5: st = terminate(c); break;
            case 6: st = reset(c); t = 0.0; break;
            case 7: st = set(c, NULL, n, v, n); break;
            case 8: st = get(c, vr, n, NULL, n); break;
            case 9:
                if (rnd(50) == 0) {
                    release(c); /* frees the FMU states it still owns */
                    for (i = 0; i < 4; ++i) pool[i] = NULL;
                    c = make(); t = 0.0;
                }
                break;
            case 10: st = step(c, t + 1.0, 0.0005); break;
            case 11: st = get_state(c, &pool[p]); break;
            case 12: st = set_state(c, pool[p]); t = -1.0; break; /* time unknown: fixed by the next get */
            case 13: st = free_state(c, &pool[p]); break;
            case 14: {
                size_t nb = 0;
                void* s = NULL;
                st = state_size(c, pool[p], &nb);
                if (st == ST_OK && nb <= sizeof ser) {
                    size_t nn = rnd(8) == 0 ? nb - 1 : nb;
                    st = serialize(c, pool[p], ser, nn);
                    if (st == ST_OK && rnd(3) == 0) ser[rnd((unsigned int)nb)] ^= (unsigned char)(1u + rnd(255));
                    if (st == ST_OK) {
                        st = deserialize(c, ser, rnd(8) == 0 ? nb + 1 : nb, rnd(2) ? &s : &pool[p]);
                        if (s) free_state(c, &s);
                    }
                }
                break;
            }
            case 15:
                if (rnd(3) == 0) { st = reset(c); t = 0.0; st |= enter_init(c); st |= exit_init(c); }
                break;
            default: {
                /* a plausible flight step: set all inputs, step, get all outputs */
                unsigned int j;
                for (j = 0; j < MODEL_N_VARS; ++j) {
                    if (MODEL_VARS[j].causality == CAUSALITY_INPUT) {
                        double x = ((double)rnd(2001) - 1000.0) / 10.0;
                        set(c, &j, 1, &x, 1);
                        n_calls++;
                    }
                }
                st = step(c, t, 0.0005);
                if (st == ST_OK) t += 0.0005;
                break;
            }
            }
            if (op >= 11 && op <= 14) {
                n_state++;
                if (st == ST_OK) n_state_ok++;
            }
            if (t < 0.0) { /* after a restore: the communication point is the restored time */
#if FMI_VERSION == 2
                fmi2Real tt = 0.0;
                t = fmi2GetRealStatus(c, fmi2LastSuccessfulTime, &tt) == fmi2OK ? tt : 0.0;
#else
                unsigned int tvr = MODEL_N_VARS - 1u; /* "time" is the last variable */
                double tt = 0.0;
                t = get(c, &tvr, 1, &tt, 1) == ST_OK ? tt : 0.0;
#endif
            }
            if (st != ST_OK) n_error++;
        }
        for (k = 0; k < 4; ++k) free_state(c, &pool[k]);
        release(c);
    }
    printf("calls %ld, error answers %ld, log messages %ld, FMU-state calls %ld (%ld accepted)\n", n_calls, n_error,
           n_logged, n_state, n_state_ok);
    printf("%ld passed, %ld failed\n", n_pass, n_fail);
    return n_fail ? 1 : 0;
}
