/*
 * An independent FMI 2.0 Co-Simulation importer: it shares no code with fmpy (nor with the FMUs' own
 * shell). It loads each FMU's binary with dlopen, resolves the FMI 2.0 functions by their standard names
 * with dlsym, declares the few FMI 2.0 types it needs itself (from the standard's text, no header), and
 * flies the closed loop of a controller FMU and a plant FMU in the order of our master
 * (mbd/sim/backends/fmi.py), so its log must equal the SIL's. tests/test_fmu_importer.py unzips the FMUs,
 * reads the value references from modelDescription.xml and writes the script this program reads:
 *
 *   ticks N  dt S  log_every K
 *   fmu controller|plant <binary .so> <modelIdentifier> <guid> <resource URI>
 *   params controller|plant <n> (<vr> <value as a C99 hex float>)*n
 *   list <name> <n> (<vr> <index>)*n      name: plant_exo ctrl_exo (index: column of the input file),
 *                                          plant_sens (index unused), ctrl_sens (index: into plant_sens),
 *                                          ctrl_out (unused), plant_cmd (index: into ctrl_out), plant_state
 *
 * Usage: fmi2_importer SCRIPT INPUTS.f64 LOG.f64. The inputs are N rows of the exogenous signals, the log
 * is one row every K ticks: plant states, plant sensors, controller outputs (float64, native order).
 * Every FMI call is checked; it prints "<N> calls, status ok" and exits 0, or names the failed call.
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* --- FMI 2.0 types (FMI 2.0.x standard, section 2.1) ---------------------------------------------- */
typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Boolean;
typedef const char *fmi2String;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef struct {
    void (*logger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

typedef const char *(*GetStr)(void);
typedef fmi2Component (*Instantiate)(fmi2String, fmi2Type, fmi2String, fmi2String, const fmi2CallbackFunctions *,
                                     fmi2Boolean, fmi2Boolean);
typedef fmi2Status (*SetupExperiment)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real);
typedef fmi2Status (*OneArg)(fmi2Component);
typedef fmi2Status (*RealIO)(fmi2Component, const fmi2ValueReference *, size_t, fmi2Real *);
typedef fmi2Status (*DoStep)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
typedef void (*FreeInstance)(fmi2Component);

typedef struct {
    void *lib;
    fmi2Component c;
    GetStr getVersion, getTypesPlatform;
    Instantiate instantiate;
    SetupExperiment setupExperiment;
    OneArg enterInit, exitInit, terminate;
    RealIO setReal, getReal;
    DoStep doStep;
    FreeInstance freeInstance;
    char name[64];
} Fmu;

typedef struct {
    size_t n;
    fmi2ValueReference *vr;
    long *idx;
    double *val;
} List;

static long n_calls = 0;

static void die(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    fprintf(stderr, "fmi2_importer: ");
    vfprintf(stderr, fmt, ap);
    fputc('\n', stderr);
    va_end(ap);
    exit(1);
}

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status, fmi2String category,
                   fmi2String message, ...)
{
    (void)env;
    if (status >= fmi2Warning) {    /* the FMUs log nothing else with logging off */
        va_list ap;
        va_start(ap, message);
        fprintf(stderr, "[%s] %s (status %d): ", instance, category, (int)status);
        vfprintf(stderr, message, ap);
        fputc('\n', stderr);
        va_end(ap);
    }
}

#define CALL(f, what, ...) do { fmi2Status s_ = (f)->what(__VA_ARGS__); n_calls++; \
    if (s_ != fmi2OK) die("%s: fmi2%s returned status %d", (f)->name, #what, (int)s_); } while (0)

static void *sym(Fmu *f, const char *name)
{
    void *p = dlsym(f->lib, name);
    if (!p)
        die("%s: the binary exports no %s", f->name, name);
    return p;
}

static void load(Fmu *f, const char *name, const char *so, const char *guid, const char *uri)
{
    static const fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    snprintf(f->name, sizeof f->name, "%s", name);
    f->lib = dlopen(so, RTLD_NOW | RTLD_LOCAL);
    if (!f->lib)
        die("%s: dlopen %s: %s", name, so, dlerror());
    *(void **)&f->getVersion = sym(f, "fmi2GetVersion");
    *(void **)&f->getTypesPlatform = sym(f, "fmi2GetTypesPlatform");
    *(void **)&f->instantiate = sym(f, "fmi2Instantiate");
    *(void **)&f->setupExperiment = sym(f, "fmi2SetupExperiment");
    *(void **)&f->enterInit = sym(f, "fmi2EnterInitializationMode");
    *(void **)&f->exitInit = sym(f, "fmi2ExitInitializationMode");
    *(void **)&f->terminate = sym(f, "fmi2Terminate");
    *(void **)&f->setReal = sym(f, "fmi2SetReal");
    *(void **)&f->getReal = sym(f, "fmi2GetReal");
    *(void **)&f->doStep = sym(f, "fmi2DoStep");
    *(void **)&f->freeInstance = sym(f, "fmi2FreeInstance");
    if (strcmp(f->getVersion(), "2.0") != 0 || strcmp(f->getTypesPlatform(), "default") != 0)
        die("%s: fmi2GetVersion %s, fmi2GetTypesPlatform %s", name, f->getVersion(), f->getTypesPlatform());
    f->c = f->instantiate(name, fmi2CoSimulation, guid, uri, &cb, 0, 0);
    n_calls += 3;
    if (!f->c)
        die("%s: fmi2Instantiate returned NULL", name);
    CALL(f, setupExperiment, f->c, 0, 0.0, 0.0, 0, 0.0);
    CALL(f, enterInit, f->c);
}

static void read_list(FILE *in, List *l, int with_values)
{
    if (fscanf(in, "%zu", &l->n) != 1 || l->n > 100000)
        die("bad list length");
    l->vr = calloc(l->n ? l->n : 1, sizeof *l->vr);
    l->idx = calloc(l->n ? l->n : 1, sizeof *l->idx);
    l->val = calloc(l->n ? l->n : 1, sizeof *l->val);
    for (size_t i = 0; i < l->n; i++) {
        char num[64];
        if (with_values) {
            if (fscanf(in, "%u %63s", &l->vr[i], num) != 2)
                die("bad parameter entry");
            l->val[i] = strtod(num, NULL);
        } else if (fscanf(in, "%u %ld", &l->vr[i], &l->idx[i]) != 2) {
            die("bad list entry");
        }
    }
}

int main(int argc, char **argv)
{
    if (argc != 4)
        die("usage: fmi2_importer SCRIPT INPUTS.f64 LOG.f64");
    FILE *in = fopen(argv[1], "r");
    if (!in)
        die("cannot open %s", argv[1]);
    long ticks = 0, log_every = 1;
    double dt = 0.0;
    Fmu ctrl = {0}, plant = {0};
    List p_ctrl = {0}, p_plant = {0}, plant_exo = {0}, ctrl_exo = {0}, plant_sens = {0}, ctrl_sens = {0},
         ctrl_out = {0}, plant_cmd = {0}, plant_state = {0};
    char key[64], a[64];
    while (fscanf(in, "%63s", key) == 1) {
        if (!strcmp(key, "ticks")) {
            if (fscanf(in, "%ld", &ticks) != 1) die("bad ticks");
        } else if (!strcmp(key, "dt")) {
            if (fscanf(in, "%63s", a) != 1) die("bad dt");
            dt = strtod(a, NULL);
        } else if (!strcmp(key, "log_every")) {
            if (fscanf(in, "%ld", &log_every) != 1 || log_every < 1) die("bad log_every");
        } else if (!strcmp(key, "fmu")) {
            char so[4096], id[256], guid[256], uri[4096];
            if (fscanf(in, "%63s %4095s %255s %255s %4095s", a, so, id, guid, uri) != 5) die("bad fmu line");
            load(!strcmp(a, "controller") ? &ctrl : &plant, a, so, guid, uri);
        } else if (!strcmp(key, "params")) {
            if (fscanf(in, "%63s", a) != 1) die("bad params line");
            read_list(in, !strcmp(a, "controller") ? &p_ctrl : &p_plant, 1);
        } else if (!strcmp(key, "list")) {
            if (fscanf(in, "%63s", a) != 1) die("bad list line");
            List *l = !strcmp(a, "plant_exo") ? &plant_exo : !strcmp(a, "ctrl_exo") ? &ctrl_exo
                    : !strcmp(a, "plant_sens") ? &plant_sens : !strcmp(a, "ctrl_sens") ? &ctrl_sens
                    : !strcmp(a, "ctrl_out") ? &ctrl_out : !strcmp(a, "plant_cmd") ? &plant_cmd
                    : !strcmp(a, "plant_state") ? &plant_state : NULL;
            if (!l) die("unknown list %s", a);
            read_list(in, l, 0);
        } else {
            die("unknown key %s", key);
        }
    }
    fclose(in);
    if (!ctrl.c || !plant.c || ticks <= 0 || dt <= 0.0)
        die("the script names no controller, plant, ticks or dt");

    /* the inputs: ticks rows of n_exo columns */
    FILE *fx = fopen(argv[2], "rb");
    if (!fx) die("cannot open %s", argv[2]);
    fseek(fx, 0, SEEK_END);
    long bytes = ftell(fx);
    fseek(fx, 0, SEEK_SET);
    long n_exo = bytes / (long)sizeof(double) / ticks;
    double *exo = malloc((size_t)bytes);
    if (!exo || n_exo <= 0 || fread(exo, 1, (size_t)bytes, fx) != (size_t)bytes) die("bad inputs file");
    fclose(fx);

    CALL(&plant, setReal, plant.c, p_plant.vr, p_plant.n, p_plant.val);
    CALL(&ctrl, setReal, ctrl.c, p_ctrl.vr, p_ctrl.n, p_ctrl.val);
    CALL(&ctrl, exitInit, ctrl.c);
    CALL(&plant, exitInit, plant.c);

    size_t row = plant_state.n + plant_sens.n + ctrl_out.n;
    long n_rows = (ticks + log_every - 1) / log_every;
    double *log = calloc((size_t)n_rows * row, sizeof *log);
    double *buf = calloc(row + plant_exo.n + ctrl_exo.n + ctrl_sens.n + plant_cmd.n + 1, sizeof *buf);
    if (!log || !buf) die("out of memory");
    double *state = buf, *sens = state + plant_state.n, *outs = sens + plant_sens.n;
    double *b_pexo = outs + ctrl_out.n, *b_cexo = b_pexo + plant_exo.n, *b_csens = b_cexo + ctrl_exo.n,
           *b_cmd = b_csens + ctrl_sens.n;
    for (long k = 0; k < ticks; k++) {
        const double *e = exo + k * n_exo, t = (double)k * dt;
        for (size_t i = 0; i < plant_exo.n; i++) b_pexo[i] = e[plant_exo.idx[i]];
        CALL(&plant, setReal, plant.c, plant_exo.vr, plant_exo.n, b_pexo);
        CALL(&plant, getReal, plant.c, plant_sens.vr, plant_sens.n, sens);
        for (size_t i = 0; i < ctrl_exo.n; i++) b_cexo[i] = e[ctrl_exo.idx[i]];
        CALL(&ctrl, setReal, ctrl.c, ctrl_exo.vr, ctrl_exo.n, b_cexo);
        for (size_t i = 0; i < ctrl_sens.n; i++) b_csens[i] = sens[ctrl_sens.idx[i]];
        CALL(&ctrl, setReal, ctrl.c, ctrl_sens.vr, ctrl_sens.n, b_csens);
        CALL(&ctrl, doStep, ctrl.c, t, dt, 1);
        CALL(&ctrl, getReal, ctrl.c, ctrl_out.vr, ctrl_out.n, outs);
        if (k % log_every == 0) {
            CALL(&plant, getReal, plant.c, plant_state.vr, plant_state.n, state);
            memcpy(log + (k / log_every) * (long)row, buf, row * sizeof *buf);
        }
        for (size_t i = 0; i < plant_cmd.n; i++) b_cmd[i] = outs[plant_cmd.idx[i]];
        CALL(&plant, setReal, plant.c, plant_cmd.vr, plant_cmd.n, b_cmd);
        CALL(&plant, doStep, plant.c, t, dt, 1);
    }
    CALL(&ctrl, terminate, ctrl.c);
    CALL(&plant, terminate, plant.c);
    ctrl.freeInstance(ctrl.c);
    plant.freeInstance(plant.c);
    n_calls += 2;

    FILE *fo = fopen(argv[3], "wb");
    if (!fo || fwrite(log, sizeof *log, (size_t)n_rows * row, fo) != (size_t)n_rows * row) die("cannot write %s", argv[3]);
    fclose(fo);
    printf("%ld calls, status ok\n", n_calls);
    free(log); free(buf); free(exo);
    List *lists[] = {&p_ctrl, &p_plant, &plant_exo, &ctrl_exo, &plant_sens, &ctrl_sens, &ctrl_out, &plant_cmd,
                     &plant_state};
    for (size_t i = 0; i < sizeof lists / sizeof *lists; i++) {
        free(lists[i]->vr); free(lists[i]->idx); free(lists[i]->val);
    }
    dlclose(ctrl.lib);
    dlclose(plant.lib);
    return 0;
}
