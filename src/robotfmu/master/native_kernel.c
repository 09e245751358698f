/*
 * native_kernel.c -- the native stepping engine of robotfmu.master: the loop of a co-simulation
 * run in C, over the loaded FMUs' own entry points.
 *
 * The Python master loads, instantiates and initializes the FMUs (fmpy) and precomputes the
 * schedule (robotfmu/master/schedule.py); engine_native.py hands it over as the structures
 * below: per FMU the instance pointer and the entry points (taken from the libraries fmpy
 * loaded), the operations of one tick over numbered value slots, the input clocks' tick
 * pattern, the record list and a preallocated record array. rk_run then executes the very
 * sequence of FMI calls the python engine makes (engine_python.py), with the same values, so
 * both engines give the same numbers bit for bit. Per tick k, t_k = t0 + k h:
 *
 *   1. fmi3EnterEventMode for clocked FMUs whose last fmi3DoStep asked for event handling;
 *   2. the operations: OP_TICK (clock due at k: fmi3EnterEventMode unless in Event Mode,
 *      fmi3SetClock), OP_GET (a batch into slots), OP_SET (a batch from slots); a get/set
 *      guarded by a clock runs only when that clock ticked at k; then the extra reads;
 *   3. fmi3UpdateDiscreteStates until no update is needed (at most r->max_updates calls:
 *      an FMU that never settles stops the run with RK_UNSETTLED), fmi3EnterStepMode;
 *   4. record (every record_every-th tick and the last), then doStep every FMU.
 *
 * The run is cut into chunks: rk_run returns RK_RUNNING after `budget` seconds of wall time
 * (checked after every tick), so Python can act on Ctrl-C between chunks; it resumes at r->k.
 * An FMU call with a status worse than Warning stops the run with RK_ERROR and names the FMU,
 * the function and the tick (Python raises the usual CoSimulationError with the FMU's log).
 * With r->profile, the wall time inside every FMU call is summed per FMU (doStep separately).
 *
 * Value slots are doubles: exact for Float64/Real, Int32/Integer and Boolean, the only types
 * the Python side lets through. A slot set as an integer must hold a whole number in the Int32
 * range (else RK_BAD_VALUE, r->err_slot and r->err_value: the conversion would be undefined).
 * Memory is owned by Python (numpy arrays); no allocation here.
 * Before the first tick every index and count of the plan is checked against the length of
 * its array (RK_BAD_PLAN if one is out of range).
 */
#define _POSIX_C_SOURCE 199309L

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <time.h>

#include "fmi2FunctionTypes.h"
#include "fmi3FunctionTypes.h"

#define RK_ABI_VERSION 3

enum { RK_REAL = 0, RK_INT = 1, RK_BOOL = 2 };
enum { OP_GET = 0, OP_SET = 1, OP_TICK = 2 };
enum {
    FN_GET_REAL = 0,
    FN_GET_INT,
    FN_GET_BOOL,
    FN_SET_REAL,
    FN_SET_INT,
    FN_SET_BOOL,
    FN_DO_STEP,
    FN_ENTER_EVENT_MODE,
    FN_SET_CLOCK,
    FN_UPDATE_DISCRETE_STATES,
    FN_ENTER_STEP_MODE,
    RK_N_FN
};
enum {
    RK_DONE = 0,
    RK_RUNNING = 1,
    RK_ERROR = 2,
    RK_EARLY_RETURN = 3,
    RK_BAD_PLAN = 4,
    RK_UNSETTLED = 5,
    RK_BAD_VALUE = 6
};

typedef void (*RkFn)(void);

typedef struct {
    void *component;   /* fmi2Component / fmi3Instance */
    RkFn fn[RK_N_FN];  /* entry points (NULL where not needed) */
    int32_t fmi_version;
    int32_t clocked;   /* has input clocks ticked by the master (FMI 3, Event Mode used) */
} RkFmu;

typedef struct {
    const uint32_t *vr;
    const int32_t *slot;
    int32_t kind, fmu, type, clock, n, skip_first;
} RkOp;

typedef struct {
    int64_t every, offset; /* ticks at k = offset + m every */
    uint32_t vr;
    int32_t fmu;
} RkClock;

typedef struct {
    RkFmu *fmus;
    RkOp *ops;       /* n_ops tick operations, then n_extra extra reads */
    RkClock *clocks;
    const int32_t *rec_slot;
    double *slots;
    double *rec;     /* [row][n_rec] */
    double *rec_time;
    void *scratch;   /* 8 * (largest batch) bytes */
    uint8_t *in_event_mode, *pending_event; /* per FMU */
    uint8_t *fired;                          /* per clock */
    int64_t *clock_ticks;                    /* per clock */
    double *call_seconds, *step_seconds;     /* per FMU (profile) */
    double t0, h;
    int64_t n_steps, record_every, n_rows; /* n_rows: rows of rec and rec_time */
    int64_t k, i_rec, n_done; /* progress, kept between chunks */
    int32_t n_fmus, n_ops, n_extra, n_clocks, n_rec, profile;
    int32_t n_slots, n_scratch; /* lengths of slots and scratch (in 8-byte values) */
    /* outcome */
    int32_t err_fmu, err_fn, err_status, term_fmu, term_fn;
    int32_t max_updates; /* fmi3UpdateDiscreteStates calls per Event Mode at most */
    int64_t err_k, term_k;
    int32_t err_slot, pad_; /* RK_BAD_VALUE: the slot and its value */
    double err_value;
} RkRun;

int rk_abi_version(void) { return RK_ABI_VERSION; }

size_t rk_sizeof_run(void) { return sizeof(RkRun); }

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* The kernel's own refusal (RK_UNSETTLED, RK_BAD_VALUE) of FMU fi at function fn. */
static int refuse(RkRun *r, int fi, int fn, int rc) {
    r->err_fmu = fi;
    r->err_fn = fn;
    r->err_status = 0;
    r->err_k = r->k;
    return rc;
}

/* The Int32 in slot `slot`, or false (r->err_slot, r->err_value) if it is not one. */
static bool int32_slot(RkRun *r, int32_t slot, int32_t *out) {
    const double x = r->slots[slot];
    if (!(x >= -2147483648.0 && x <= 2147483647.0) || (double)(int32_t)x != x) {
        r->err_slot = slot;
        r->err_value = x;
        return false;
    }
    *out = (int32_t)x;
    return true;
}

/* status worse than Warning: remember who failed */
static int failed(RkRun *r, int fmu, int fn, int status) {
    if (status <= 1) return 0;
    r->err_fmu = fmu;
    r->err_fn = fn;
    r->err_status = status;
    r->err_k = r->k;
    return 1;
}

static int do_get(RkRun *r, const RkOp *op) {
    const RkFmu *f = &r->fmus[op->fmu];
    const size_t n = (size_t)op->n;
    int st, i;
    double t_call = r->profile ? now() : 0.0;
    if (f->fmi_version == 2) {
        switch (op->type) {
            case RK_REAL: {
                fmi2Real *v = (fmi2Real *)r->scratch;
                st = ((fmi2GetRealTYPE *)f->fn[FN_GET_REAL])(f->component, op->vr, n, v);
                for (i = 0; i < op->n; ++i) r->slots[op->slot[i]] = v[i];
                break;
            }
            case RK_INT: {
                fmi2Integer *v = (fmi2Integer *)r->scratch;
                st = ((fmi2GetIntegerTYPE *)f->fn[FN_GET_INT])(f->component, op->vr, n, v);
                for (i = 0; i < op->n; ++i) r->slots[op->slot[i]] = (double)v[i];
                break;
            }
            default: {
                fmi2Boolean *v = (fmi2Boolean *)r->scratch;
                st = ((fmi2GetBooleanTYPE *)f->fn[FN_GET_BOOL])(f->component, op->vr, n, v);
                for (i = 0; i < op->n; ++i) r->slots[op->slot[i]] = v[i] ? 1.0 : 0.0;
                break;
            }
        }
    } else {
        switch (op->type) {
            case RK_REAL: {
                fmi3Float64 *v = (fmi3Float64 *)r->scratch;
                st = ((fmi3GetFloat64TYPE *)f->fn[FN_GET_REAL])(f->component, op->vr, n, v, n);
                for (i = 0; i < op->n; ++i) r->slots[op->slot[i]] = v[i];
                break;
            }
            case RK_INT: {
                fmi3Int32 *v = (fmi3Int32 *)r->scratch;
                st = ((fmi3GetInt32TYPE *)f->fn[FN_GET_INT])(f->component, op->vr, n, v, n);
                for (i = 0; i < op->n; ++i) r->slots[op->slot[i]] = (double)v[i];
                break;
            }
            default: {
                fmi3Boolean *v = (fmi3Boolean *)r->scratch;
                st = ((fmi3GetBooleanTYPE *)f->fn[FN_GET_BOOL])(f->component, op->vr, n, v, n);
                for (i = 0; i < op->n; ++i) r->slots[op->slot[i]] = v[i] ? 1.0 : 0.0;
                break;
            }
        }
    }
    if (r->profile) r->call_seconds[op->fmu] += now() - t_call;
    return failed(r, op->fmu, FN_GET_REAL + op->type, st) ? RK_ERROR : 0;
}

static int do_set(RkRun *r, const RkOp *op) {
    const RkFmu *f = &r->fmus[op->fmu];
    const size_t n = (size_t)op->n;
    int st, i;
    double t_call = r->profile ? now() : 0.0;
    if (f->fmi_version == 2) {
        switch (op->type) {
            case RK_REAL: {
                fmi2Real *v = (fmi2Real *)r->scratch;
                for (i = 0; i < op->n; ++i) v[i] = r->slots[op->slot[i]];
                st = ((fmi2SetRealTYPE *)f->fn[FN_SET_REAL])(f->component, op->vr, n, v);
                break;
            }
            case RK_INT: {
                fmi2Integer *v = (fmi2Integer *)r->scratch;
                int32_t x;
                for (i = 0; i < op->n; ++i) {
                    if (!int32_slot(r, op->slot[i], &x))
                        return refuse(r, op->fmu, FN_SET_INT, RK_BAD_VALUE);
                    v[i] = (fmi2Integer)x;
                }
                st = ((fmi2SetIntegerTYPE *)f->fn[FN_SET_INT])(f->component, op->vr, n, v);
                break;
            }
            default: {
                fmi2Boolean *v = (fmi2Boolean *)r->scratch;
                for (i = 0; i < op->n; ++i)
                    v[i] = r->slots[op->slot[i]] != 0.0 ? fmi2True : fmi2False;
                st = ((fmi2SetBooleanTYPE *)f->fn[FN_SET_BOOL])(f->component, op->vr, n, v);
                break;
            }
        }
    } else {
        switch (op->type) {
            case RK_REAL: {
                fmi3Float64 *v = (fmi3Float64 *)r->scratch;
                for (i = 0; i < op->n; ++i) v[i] = r->slots[op->slot[i]];
                st = ((fmi3SetFloat64TYPE *)f->fn[FN_SET_REAL])(f->component, op->vr, n, v, n);
                break;
            }
            case RK_INT: {
                fmi3Int32 *v = (fmi3Int32 *)r->scratch;
                int32_t x;
                for (i = 0; i < op->n; ++i) {
                    if (!int32_slot(r, op->slot[i], &x))
                        return refuse(r, op->fmu, FN_SET_INT, RK_BAD_VALUE);
                    v[i] = (fmi3Int32)x;
                }
                st = ((fmi3SetInt32TYPE *)f->fn[FN_SET_INT])(f->component, op->vr, n, v, n);
                break;
            }
            default: {
                fmi3Boolean *v = (fmi3Boolean *)r->scratch;
                for (i = 0; i < op->n; ++i) v[i] = r->slots[op->slot[i]] != 0.0;
                st = ((fmi3SetBooleanTYPE *)f->fn[FN_SET_BOOL])(f->component, op->vr, n, v, n);
                break;
            }
        }
    }
    if (r->profile) r->call_seconds[op->fmu] += now() - t_call;
    return failed(r, op->fmu, FN_SET_REAL + op->type, st) ? RK_ERROR : 0;
}

static int enter_event_mode(RkRun *r, int fi) {
    const RkFmu *f = &r->fmus[fi];
    double t_call = r->profile ? now() : 0.0;
    int st = ((fmi3EnterEventModeTYPE *)f->fn[FN_ENTER_EVENT_MODE])(f->component);
    if (r->profile) r->call_seconds[fi] += now() - t_call;
    if (failed(r, fi, FN_ENTER_EVENT_MODE, st)) return 1;
    r->in_event_mode[fi] = 1;
    return 0;
}

/* 0, or RK_ERROR */
static int do_tick(RkRun *r, const RkOp *op, int64_t k) {
    const RkClock *c = &r->clocks[op->clock];
    const RkFmu *f = &r->fmus[c->fmu];
    const fmi3Clock active = fmi3ClockActive;
    double t_call;
    int st;
    if (k < c->offset || (k - c->offset) % c->every != 0) return 0;
    if (!r->in_event_mode[c->fmu] && enter_event_mode(r, c->fmu)) return RK_ERROR;
    t_call = r->profile ? now() : 0.0;
    st = ((fmi3SetClockTYPE *)f->fn[FN_SET_CLOCK])(f->component, &c->vr, 1, &active);
    if (r->profile) r->call_seconds[c->fmu] += now() - t_call;
    if (failed(r, c->fmu, FN_SET_CLOCK, st)) return RK_ERROR;
    r->fired[op->clock] = 1;
    r->clock_ticks[op->clock] += 1;
    return 0;
}

/* 0, or how the run stops: RK_ERROR, RK_BAD_VALUE */
static int run_op(RkRun *r, const RkOp *op, int64_t k) {
    switch (op->kind) {
        case OP_GET:
            if (op->clock >= 0 && !r->fired[op->clock]) return 0;
            return do_get(r, op);
        case OP_SET:
            if (op->clock >= 0 && !r->fired[op->clock]) return 0;
            if (op->skip_first && k == 0) return 0;
            return do_set(r, op);
        default:
            return do_tick(r, op, k);
    }
}

/* fmi3UpdateDiscreteStates until no update is needed (or termination; at most max_updates
 * calls), fmi3EnterStepMode. 0, or RK_ERROR, RK_UNSETTLED. */
static int leave_event_mode(RkRun *r, int fi, int *terminated) {
    const RkFmu *f = &r->fmus[fi];
    fmi3Boolean need = true, term = false, nominals, values, next_defined;
    fmi3Float64 next;
    int st, n;
    double t_call = r->profile ? now() : 0.0;
    for (n = 0; n < r->max_updates; ++n) {
        st = ((fmi3UpdateDiscreteStatesTYPE *)f->fn[FN_UPDATE_DISCRETE_STATES])(
            f->component, &need, &term, &nominals, &values, &next_defined, &next);
        if (failed(r, fi, FN_UPDATE_DISCRETE_STATES, st)) return RK_ERROR;
        if (term) {
            *terminated = 1;
            r->term_fmu = fi;
            r->term_fn = FN_UPDATE_DISCRETE_STATES;
            r->term_k = r->k;
        }
        if (!need || term) break;
    }
    if (need && !term) {
        if (r->profile) r->call_seconds[fi] += now() - t_call;
        return refuse(r, fi, FN_UPDATE_DISCRETE_STATES, RK_UNSETTLED);
    }
    st = ((fmi3EnterStepModeTYPE *)f->fn[FN_ENTER_STEP_MODE])(f->component);
    if (r->profile) r->call_seconds[fi] += now() - t_call;
    if (failed(r, fi, FN_ENTER_STEP_MODE, st)) return RK_ERROR;
    r->in_event_mode[fi] = 0;
    return 0;
}

/* doStep every FMU over [t, t + h]; returns RK_ERROR / RK_EARLY_RETURN or 0 */
static int step_all(RkRun *r, double t, int *terminated) {
    int fi, st;
    for (fi = 0; fi < r->n_fmus; ++fi) {
        const RkFmu *f = &r->fmus[fi];
        double t_call = r->profile ? now() : 0.0;
        if (f->fmi_version == 2) {
            st = ((fmi2DoStepTYPE *)f->fn[FN_DO_STEP])(f->component, t, r->h, fmi2True);
            if (r->profile) r->step_seconds[fi] += now() - t_call;
            if (failed(r, fi, FN_DO_STEP, st)) return RK_ERROR;
        } else {
            fmi3Boolean event = false, term = false, early = false;
            fmi3Float64 last = t;
            st = ((fmi3DoStepTYPE *)f->fn[FN_DO_STEP])(f->component, t, r->h, true, &event,
                                                         &term, &early, &last);
            if (r->profile) r->step_seconds[fi] += now() - t_call;
            if (failed(r, fi, FN_DO_STEP, st)) return RK_ERROR;
            if (early) {
                r->err_fmu = fi;
                r->err_fn = FN_DO_STEP;
                r->err_status = st;
                r->err_k = r->k;
                return RK_EARLY_RETURN;
            }
            if (term) {
                *terminated = 1;
                r->term_fmu = fi;
                r->term_fn = FN_DO_STEP;
                r->term_k = r->k;
            }
            if (event) r->pending_event[fi] = 1;
        }
    }
    return 0;
}

/* Every index and count of the plan within its array (checked once, before the first tick). */
static int plan_ok(const RkRun *r) {
    int i, j;
    if (r->n_fmus < 1 || r->n_ops < 0 || r->n_extra < 0 || r->n_clocks < 0 || r->n_rec < 0 ||
        r->n_slots < 1 || r->n_scratch < 1 || r->n_steps < 0 || r->record_every < 1 ||
        r->max_updates < 1)
        return 0;
    if (r->n_rows < r->n_steps / r->record_every + 1 + (r->n_steps % r->record_every ? 1 : 0))
        return 0;
    for (i = 0; i < r->n_fmus; ++i) {
        const RkFmu *f = &r->fmus[i];
        int need = f->fmi_version == 3 ? RK_N_FN : FN_DO_STEP + 1;
        if (f->fmi_version != 2 && f->fmi_version != 3) return 0;
        if (!f->component || (f->clocked && f->fmi_version != 3)) return 0;
        for (j = 0; j < need; ++j)
            if (!f->fn[j]) return 0;
    }
    for (i = 0; i < r->n_clocks; ++i) {
        const RkClock *c = &r->clocks[i];
        if (c->fmu < 0 || c->fmu >= r->n_fmus || !r->fmus[c->fmu].clocked || c->every < 1 ||
            c->offset < 0)
            return 0;
    }
    for (i = 0; i < r->n_ops + r->n_extra; ++i) {
        const RkOp *op = &r->ops[i];
        if (op->fmu < 0 || op->fmu >= r->n_fmus || op->clock < -1 || op->clock >= r->n_clocks)
            return 0;
        if (op->kind == OP_TICK) {
            if (op->clock < 0 || r->clocks[op->clock].fmu != op->fmu) return 0;
            continue;
        }
        if ((op->kind != OP_GET && op->kind != OP_SET) || op->type < RK_REAL ||
            op->type > RK_BOOL || op->n < 1 || op->n > r->n_scratch || !op->vr || !op->slot)
            return 0;
        for (j = 0; j < op->n; ++j)
            if (op->slot[j] < 0 || op->slot[j] >= r->n_slots) return 0;
    }
    for (i = 0; i < r->n_rec; ++i)
        if (r->rec_slot[i] < 0 || r->rec_slot[i] >= r->n_slots) return 0;
    return 1;
}

/* Run ticks r->k .. n_steps (or until `budget` seconds passed): RK_DONE (also when an FMU
 * asked to terminate: r->term_*), RK_RUNNING (call again), RK_ERROR / RK_EARLY_RETURN /
 * RK_UNSETTLED / RK_BAD_VALUE (r->err_*), RK_BAD_PLAN (an index or count out of range:
 * nothing was called). */
int rk_run(RkRun *r, double budget) {
    const double t_begin = now();
    if (r->k == 0 && r->i_rec == 0 && !plan_ok(r)) return RK_BAD_PLAN;
    while (r->k <= r->n_steps) {
        const int64_t k = r->k;
        const double t = r->t0 + (double)k * r->h;
        int i, terminated = 0, rc;
        for (i = 0; i < r->n_clocks; ++i) r->fired[i] = 0;
        for (i = 0; i < r->n_fmus; ++i) {
            if (!r->fmus[i].clocked) continue;
            if (r->pending_event[i] && !r->in_event_mode[i] && enter_event_mode(r, i))
                return RK_ERROR;
            r->pending_event[i] = 0;
        }
        for (i = 0; i < r->n_ops + r->n_extra; ++i)
            if ((rc = run_op(r, &r->ops[i], k)) != 0) return rc;
        for (i = 0; i < r->n_fmus; ++i)
            if (r->fmus[i].clocked && r->in_event_mode[i] &&
                (rc = leave_event_mode(r, i, &terminated)) != 0)
                return rc;
        r->n_done = k + 1;
        if (k % r->record_every == 0 || k == r->n_steps) {
            double *row = r->rec + r->i_rec * (int64_t)r->n_rec;
            r->rec_time[r->i_rec] = t;
            for (i = 0; i < r->n_rec; ++i) row[i] = r->slots[r->rec_slot[i]];
            r->i_rec += 1;
        }
        if (terminated || k == r->n_steps) return RK_DONE;
        rc = step_all(r, t, &terminated);
        if (rc) return rc;
        if (terminated) return RK_DONE; /* stop at the last completed exchange */
        r->k = k + 1;
        if (now() - t_begin > budget) return RK_RUNNING;
    }
    return RK_DONE;
}
