/* fmu_driver.c: the project's own closed-loop test driver for the plant and controller FMUs'
 * binaries, cross-compiled per platform (x86_64-linux, x86_64-windows under wine,
 * aarch64-linux under qemu) by tests/platform_tools.py.
 *
 * It loads two shared libraries (dlopen / LoadLibrary) and runs the master's same-step
 * zero-order-hold loop (src/robotfmu/master/schedule.py): per tick k, t_k = k h,
 *   read the plant's outputs; [FMI 3 clocked controller: fmi3EnterEventMode, fmi3SetClock]
 *   write them to the controller; read the controller's outputs; [fmi3UpdateDiscreteStates
 *   until no update is needed, fmi3EnterStepMode]; write them to the plant; print; doStep
 *   both over [t_k, t_k + h] (not after the last tick).
 * Optionally it serializes both FMUs' states at tick K to files ("save"), or starts from such
 * files at tick K ("load"; it then writes the states serialized again, ".again").
 *
 * Input on stdin, whitespace-separated:
 *   fmi(2|3) clocked(0|1) clock_vr h n_steps
 *   plant_lib plant_token controller_lib controller_token
 *   n_p2c (plant_vr controller_vr)*   n_c2p (controller_vr plant_vr)*
 *   state_mode(none|save|load) K plant_state_file controller_state_file
 * Output on stdout, one line per tick: k, then every p2c and c2p source value as 16 hex
 * digits of its IEEE-754 bits (no printf rounding on any C library). Exit 0 on success,
 * 2 on an FMU error, 3 when a serialized state is refused. */
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmi3Functions.h"

#ifdef _WIN32
#include <windows.h>
typedef HMODULE lib_t;
static lib_t lib_open(const char *path) { return LoadLibraryA(path); }
static void *lib_sym(lib_t lib, const char *name)
{
    FARPROC f = GetProcAddress(lib, name);
    void *p;
    memcpy(&p, &f, sizeof p);
    return p;
}
#else
#include <dlfcn.h>
typedef void *lib_t;
static lib_t lib_open(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static void *lib_sym(lib_t lib, const char *name) { return dlsym(lib, name); }
#endif

#define MAXV 64
#define MAXPATH 4096

typedef struct {
    lib_t lib;
    void *inst;
    /* FMI 2 */
    fmi2InstantiateTYPE *f2_inst;
    fmi2SetupExperimentTYPE *f2_setup;
    fmi2EnterInitializationModeTYPE *f2_enter_init;
    fmi2ExitInitializationModeTYPE *f2_exit_init;
    fmi2GetRealTYPE *f2_get;
    fmi2SetRealTYPE *f2_set;
    fmi2DoStepTYPE *f2_step;
    fmi2GetFMUstateTYPE *f2_get_state;
    fmi2SetFMUstateTYPE *f2_set_state;
    fmi2SerializedFMUstateSizeTYPE *f2_ser_size;
    fmi2SerializeFMUstateTYPE *f2_ser;
    fmi2DeSerializeFMUstateTYPE *f2_deser;
    /* FMI 3 */
    fmi3InstantiateCoSimulationTYPE *f3_inst;
    fmi3EnterInitializationModeTYPE *f3_enter_init;
    fmi3ExitInitializationModeTYPE *f3_exit_init;
    fmi3GetFloat64TYPE *f3_get;
    fmi3SetFloat64TYPE *f3_set;
    fmi3DoStepTYPE *f3_step;
    fmi3EnterEventModeTYPE *f3_enter_event;
    fmi3SetClockTYPE *f3_set_clock;
    fmi3UpdateDiscreteStatesTYPE *f3_update;
    fmi3EnterStepModeTYPE *f3_enter_step;
    fmi3GetFMUStateTYPE *f3_get_state;
    fmi3SetFMUStateTYPE *f3_set_state;
    fmi3SerializedFMUStateSizeTYPE *f3_ser_size;
    fmi3SerializeFMUStateTYPE *f3_ser;
    fmi3DeserializeFMUStateTYPE *f3_deser;
} fmu_t;

static void die(int code, const char *what, const char *detail)
{
    fprintf(stderr, "fmu_driver: %s%s%s\n", what, detail ? ": " : "", detail ? detail : "");
    exit(code);
}

static void *need(lib_t lib, const char *name)
{
    void *f = lib_sym(lib, name);
    if (!f) die(2, "missing entry point", name);
    return f;
}

static void log2_cb(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                    fmi2String category, fmi2String message, ...)
{
    (void)env;
    fprintf(stderr, "[%s %d %s] %s\n", name ? name : "", (int)status, category ? category : "",
            message ? message : "");
}

static void log3_cb(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                    fmi3String message)
{
    (void)env;
    fprintf(stderr, "[%d %s] %s\n", (int)status, category ? category : "", message ? message : "");
}

static void load(fmu_t *f, int fmi, const char *path)
{
    memset(f, 0, sizeof *f);
    f->lib = lib_open(path);
    if (!f->lib) die(2, "cannot load", path);
    /* a data pointer copied into a function pointer (ISO C has no cast between them) */
#define LOAD(field, name)                                                                   \
    do {                                                                                    \
        void *p_ = need(f->lib, name);                                                      \
        memcpy(&f->field, &p_, sizeof p_);                                                  \
    } while (0)
    if (fmi == 2) {
        LOAD(f2_inst, "fmi2Instantiate");
        LOAD(f2_setup, "fmi2SetupExperiment");
        LOAD(f2_enter_init, "fmi2EnterInitializationMode");
        LOAD(f2_exit_init, "fmi2ExitInitializationMode");
        LOAD(f2_get, "fmi2GetReal");
        LOAD(f2_set, "fmi2SetReal");
        LOAD(f2_step, "fmi2DoStep");
        LOAD(f2_get_state, "fmi2GetFMUstate");
        LOAD(f2_set_state, "fmi2SetFMUstate");
        LOAD(f2_ser_size, "fmi2SerializedFMUstateSize");
        LOAD(f2_ser, "fmi2SerializeFMUstate");
        LOAD(f2_deser, "fmi2DeSerializeFMUstate");
    } else {
        LOAD(f3_inst, "fmi3InstantiateCoSimulation");
        LOAD(f3_enter_init, "fmi3EnterInitializationMode");
        LOAD(f3_exit_init, "fmi3ExitInitializationMode");
        LOAD(f3_get, "fmi3GetFloat64");
        LOAD(f3_set, "fmi3SetFloat64");
        LOAD(f3_step, "fmi3DoStep");
        LOAD(f3_enter_event, "fmi3EnterEventMode");
        LOAD(f3_set_clock, "fmi3SetClock");
        LOAD(f3_update, "fmi3UpdateDiscreteStates");
        LOAD(f3_enter_step, "fmi3EnterStepMode");
        LOAD(f3_get_state, "fmi3GetFMUState");
        LOAD(f3_set_state, "fmi3SetFMUState");
        LOAD(f3_ser_size, "fmi3SerializedFMUStateSize");
        LOAD(f3_ser, "fmi3SerializeFMUState");
        LOAD(f3_deser, "fmi3DeserializeFMUState");
    }
#undef LOAD
}

static const fmi2CallbackFunctions CALLBACKS2 = {log2_cb, calloc, free, NULL, NULL};

static void check(int status, const char *what)
{
    if (status > 1) die(2, "FMI call failed", what); /* Error, Fatal (Discard: 2 in FMI 3) */
}

static void start(fmu_t *f, int fmi, const char *name, const char *token, int event_mode,
                  double stop)
{
    if (fmi == 2) {
        f->inst = f->f2_inst(name, fmi2CoSimulation, token, "file:///nonexistent/resources",
                             &CALLBACKS2, fmi2False, fmi2False);
        if (!f->inst) die(2, "fmi2Instantiate failed", name);
        check(f->f2_setup(f->inst, fmi2False, 0.0, 0.0, fmi2True, stop), "fmi2SetupExperiment");
        check(f->f2_enter_init(f->inst), "fmi2EnterInitializationMode");
        check(f->f2_exit_init(f->inst), "fmi2ExitInitializationMode");
    } else {
        f->inst = f->f3_inst(name, token, NULL, fmi3False, fmi3False, event_mode ? fmi3True : fmi3False,
                             fmi3False, NULL, 0, NULL, log3_cb, NULL);
        if (!f->inst) die(2, "fmi3InstantiateCoSimulation failed", name);
        check(f->f3_enter_init(f->inst, fmi3False, 0.0, 0.0, fmi3True, stop),
              "fmi3EnterInitializationMode");
        check(f->f3_exit_init(f->inst), "fmi3ExitInitializationMode");
    }
}

static void get(fmu_t *f, int fmi, const unsigned *vr, size_t n, double *out)
{
    if (fmi == 2)
        check(f->f2_get(f->inst, vr, n, out), "fmi2GetReal");
    else
        check(f->f3_get(f->inst, vr, n, out, n), "fmi3GetFloat64");
}

static void set(fmu_t *f, int fmi, const unsigned *vr, size_t n, const double *in)
{
    if (fmi == 2)
        check(f->f2_set(f->inst, vr, n, in), "fmi2SetReal");
    else
        check(f->f3_set(f->inst, vr, n, in, n), "fmi3SetFloat64");
}

/* doStep; returns the FMI 3 eventHandlingNeeded flag */
static int step(fmu_t *f, int fmi, double t, double h)
{
    if (fmi == 2) {
        check(f->f2_step(f->inst, t, h, fmi2True), "fmi2DoStep");
        return 0;
    }
    fmi3Boolean ev = fmi3False, term = fmi3False, early = fmi3False;
    fmi3Float64 last = 0.0;
    check(f->f3_step(f->inst, t, h, fmi3True, &ev, &term, &early, &last), "fmi3DoStep");
    if (term || early) die(2, "fmi3DoStep terminated or returned early", NULL);
    return ev ? 1 : 0;
}

static void save_state(fmu_t *f, int fmi, const char *path)
{
    size_t size = 0;
    unsigned char *buf;
    FILE *fp;
    if (fmi == 2) {
        fmi2FMUstate s = NULL;
        check(f->f2_get_state(f->inst, &s), "fmi2GetFMUstate");
        check(f->f2_ser_size(f->inst, s, &size), "fmi2SerializedFMUstateSize");
        buf = malloc(size ? size : 1);
        if (!buf) die(2, "out of memory", NULL);
        check(f->f2_ser(f->inst, s, (fmi2Byte *)buf, size), "fmi2SerializeFMUstate");
    } else {
        fmi3FMUState s = NULL;
        check(f->f3_get_state(f->inst, &s), "fmi3GetFMUState");
        check(f->f3_ser_size(f->inst, s, &size), "fmi3SerializedFMUStateSize");
        buf = malloc(size ? size : 1);
        if (!buf) die(2, "out of memory", NULL);
        check(f->f3_ser(f->inst, s, buf, size), "fmi3SerializeFMUState");
    }
    fp = fopen(path, "wb");
    if (!fp || fwrite(buf, 1, size, fp) != size) die(2, "cannot write", path);
    fclose(fp);
    free(buf);
}

static void load_state(fmu_t *f, int fmi, const char *path)
{
    FILE *fp = fopen(path, "rb");
    long size = 0;
    unsigned char *buf;
    int st;
    if (!fp || fseek(fp, 0, SEEK_END) != 0 || (size = ftell(fp)) < 0) die(2, "cannot read", path);
    rewind(fp);
    buf = malloc(size ? (size_t)size : 1);
    if (!buf || fread(buf, 1, (size_t)size, fp) != (size_t)size) die(2, "cannot read", path);
    fclose(fp);
    if (fmi == 2) {
        fmi2FMUstate s = NULL;
        st = f->f2_deser(f->inst, (const fmi2Byte *)buf, (size_t)size, &s);
        if (st > 1) die(3, "serialized state refused", path);
        check(f->f2_set_state(f->inst, s), "fmi2SetFMUstate");
    } else {
        fmi3FMUState s = NULL;
        st = f->f3_deser(f->inst, buf, (size_t)size, &s);
        if (st > 1) die(3, "serialized state refused", path);
        check(f->f3_set_state(f->inst, s), "fmi3SetFMUState");
    }
    free(buf);
}

static void put_hex(double x)
{
    uint64_t u;
    int i;
    char s[17];
    memcpy(&u, &x, sizeof u);
    for (i = 15; i >= 0; i--, u >>= 4) s[i] = "0123456789abcdef"[u & 15u];
    s[16] = '\0';
    fputc(' ', stdout);
    fputs(s, stdout);
}

static void read_pairs(size_t *n, unsigned *a, unsigned *b)
{
    unsigned count, i;
    if (scanf("%u", &count) != 1 || count > MAXV) die(2, "bad input", "pair count (0 to 64)");
    *n = count;
    for (i = 0; i < count; i++)
        if (scanf("%u %u", &a[i], &b[i]) != 2) die(2, "bad input", "value reference pair");
}

int main(void)
{
    int fmi, clocked, n_steps, state_k, k;
    unsigned clock_vr;
    double h;
    static char plib[MAXPATH], ptok[256], clib[MAXPATH], ctok[256], mode[16];
    static char pstate[MAXPATH], cstate[MAXPATH], again[MAXPATH + 8];
    unsigned p_out[MAXV], c_in[MAXV], c_out[MAXV], p_in[MAXV];
    double y[MAXV], u[MAXV];
    size_t n_p2c, n_c2p, i;
    fmu_t plant, ctrl;
    int pending_event = 0;
    int in_event_mode; /* FMI 3 with eventModeUsed: Event Mode after initialization */

    if (scanf("%d %d %u %lf %d", &fmi, &clocked, &clock_vr, &h, &n_steps) != 5 ||
        (fmi != 2 && fmi != 3) || n_steps < 0 || !(h > 0))
        die(2, "bad input", "fmi clocked clock_vr h n_steps");
    if (scanf("%4095s %255s %4095s %255s", plib, ptok, clib, ctok) != 4)
        die(2, "bad input", "libraries and tokens");
    read_pairs(&n_p2c, p_out, c_in);
    read_pairs(&n_c2p, c_out, p_in);
    if (scanf("%15s %d %4095s %4095s", mode, &state_k, pstate, cstate) != 4 || state_k < 0 ||
        state_k > n_steps)
        die(2, "bad input", "state mode, tick, files");

    load(&plant, fmi, plib);
    load(&ctrl, fmi, clib);
    start(&plant, fmi, "plant", ptok, 0, n_steps * h);
    start(&ctrl, fmi, "controller", ctok, clocked, n_steps * h);
    k = 0;
    in_event_mode = clocked;
    if (strcmp(mode, "load") == 0) {
        load_state(&plant, fmi, pstate);
        load_state(&ctrl, fmi, cstate);
        sprintf(again, "%s.again", pstate);
        save_state(&plant, fmi, again);
        sprintf(again, "%s.again", cstate);
        save_state(&ctrl, fmi, again);
        k = state_k;
        in_event_mode = clocked && state_k == 0; /* saved after a doStep: Step Mode */
    }
    for (;; k++) {
        double t = k * h;
        if (strcmp(mode, "save") == 0 && k == state_k) {
            save_state(&plant, fmi, pstate);
            save_state(&ctrl, fmi, cstate);
        }
        if (pending_event && !clocked) die(2, "event requested by an unclocked FMU", NULL);
        pending_event = 0; /* a clocked controller enters Event Mode at every tick anyway */
        get(&plant, fmi, p_out, n_p2c, y);
        if (clocked) {
            if (!in_event_mode) check(ctrl.f3_enter_event(ctrl.inst), "fmi3EnterEventMode");
            in_event_mode = 1;
            check(ctrl.f3_set_clock(ctrl.inst, &clock_vr, 1, (const fmi3Clock[]){fmi3ClockActive}),
                  "fmi3SetClock");
        }
        set(&ctrl, fmi, c_in, n_p2c, y);
        get(&ctrl, fmi, c_out, n_c2p, u);
        if (clocked) {
            fmi3Boolean need = fmi3True, term = fmi3False, b1, b2, b3;
            fmi3Float64 next;
            while (need && !term)
                check(ctrl.f3_update(ctrl.inst, &need, &term, &b1, &b2, &b3, &next),
                      "fmi3UpdateDiscreteStates");
            if (term) die(2, "fmi3UpdateDiscreteStates asked to terminate", NULL);
            check(ctrl.f3_enter_step(ctrl.inst), "fmi3EnterStepMode");
            in_event_mode = 0;
        }
        set(&plant, fmi, p_in, n_c2p, u);
        printf("%d", k);
        for (i = 0; i < n_p2c; i++) put_hex(y[i]);
        for (i = 0; i < n_c2p; i++) put_hex(u[i]);
        fputc('\n', stdout);
        if (k == n_steps) break;
        step(&plant, fmi, t, h);
        pending_event = step(&ctrl, fmi, t, h);
    }
    fflush(stdout);
    return 0;
}
