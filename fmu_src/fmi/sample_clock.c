/*
 * sample_clock.c -- the sample-clock scheduler of a clocked FMU (compiled when MODEL_HAS_CLOCK):
 * the tick grid, the pending/evaluated tick, the ticks inside a doStep and fmi3SetClock. The
 * rest of the FMI layer (fmu_core.c) calls it through sample_clock.h.
 *
 * Ticks are t_k = start_time + k * T_s for integer k >= 0, T_s = model_sample_period(); the
 * integer s.tick is the index of the next tick not yet committed. A tick is "pending"
 * (s.sample_pending) when the instance sits at t_k and tick k has not been committed. Per tick
 * the model sees: any number of model_sample_evaluate calls (outputs from the current inputs and
 * the discrete state; s.sample_evaluated tells whether the current inputs were evaluated), then
 * exactly one model_sample_commit (advance the discrete state).
 *
 * (a) FMI 3 with eventModeUsed = true (clock-aware importer): after fmi3ExitInitializationMode
 *     the FMU is in Event Mode at t_0. fmi3SetClock(sample, true), allowed only in Event Mode,
 *     activates the tick at the current time (k = round((time - start_time) / T_s); a time off
 *     the tick grid by more than 1e-9 T_s, or a tick already committed, is an error): the
 *     tick is pending. Clocked variables may be got/set only while the clock is active (else
 *     error; in Initialization Mode they are accessible as usual). Getting an output while the
 *     tick is pending and not evaluated for the current inputs calls model_sample_evaluate.
 *     fmi3UpdateDiscreteStates commits the pending tick (evaluating first if the inputs changed
 *     since), deactivates the clock and sets tick = k + 1. fmi3SetClock(sample, false) drops an
 *     uncommitted tick. fmi3EnterStepMode with the clock still active is an error. fmi3DoStep
 *     never samples: if a tick lies strictly inside (t, t + h) (beyond 1e-9 T_s) and
 *     earlyReturnAllowed, it returns early at the tick (earlyReturn, eventHandlingNeeded,
 *     lastSuccessfulTime = t_k); without earlyReturnAllowed it steps over the tick and logs a
 *     warning (status Warning).
 * (b) FMI 3 with eventModeUsed = false, and every FMI 2 instance (internal sampling): after
 *     exitInitializationMode the tick at t_0 is pending. An output get evaluates it lazily.
 *     fmi*DoStep(t, h) first commits a pending tick (evaluating it if needed), then for every
 *     tick t_k strictly inside (t, t + h) -- more than 1e-9 T_s from both ends -- advances the
 *     continuous part to t_k (model_do_step), evaluates with the held inputs and commits; then
 *     steps to t + h. A tick within 1e-9 T_s of t + h is left pending at t + h, to be evaluated
 *     by the next get (with the inputs set then) and committed by the next doStep. So a master
 *     that sets inputs at t, reads outputs and steps gets exactly the clock-driven behaviour of
 *     (a), whatever its communication step.
 */
#include "sample_clock.h"

#include <math.h>

#if MODEL_HAS_CLOCK
static double tick_time(const Instance *inst, int64_t k) {
    return inst->s.start_time + (double)k * model_sample_period(inst);
}

Status sample_clock_evaluate(Instance *inst) {
    Status st;
    if (!inst->s.sample_pending || inst->s.sample_evaluated) return ST_OK;
    st = fmu_model_result(inst, model_sample_evaluate(inst));
    if (st < ST_ERROR) inst->s.sample_evaluated = true;
    return st;
}

Status sample_clock_commit(Instance *inst) {
    Status st = sample_clock_evaluate(inst);
    if (st >= ST_ERROR) return st;
    st = fmu_worst(st, fmu_model_result(inst, model_sample_commit(inst)));
    if (st >= ST_ERROR) return st;
    inst->s.sample_pending = false;
    inst->s.sample_evaluated = false;
    inst->s.tick += 1;
    return st;
}

static bool period_ok(Instance *inst, const char *fn, double *ts) {
    *ts = model_sample_period(inst);
    if (!(*ts >= FMU_SAMPLE_PERIOD_MIN) || !(*ts <= FMU_TIME_MAX)) {
        fmu_log_error(inst,
                      "%s: sample period T_s = %.17g s of clock 'sample' must lie in [%g, %g] s",
                      fn, *ts, FMU_SAMPLE_PERIOD_MIN, FMU_TIME_MAX);
        return false;
    }
    return true;
}

/* floor((x - start_time) / T_s) as an integer, or false if it would not fit (|q| >= 2^62: the
 * float-to-int conversion would be undefined). With the time range and FMU_SAMPLE_PERIOD_MIN,
 * |q| <= 2e14 for every valid instance. */
static bool tick_floor(const Instance *inst, double x, double ts, int64_t *k) {
    double q = floor((x - inst->s.start_time) / ts);
    if (!(fabs(q) < 4611686018427387904.0)) return false;
    *k = (int64_t)q;
    return true;
}

/* The smallest tick index k >= 0 with t_k >= x (false if out of range). */
static bool first_tick_at_or_after(const Instance *inst, double x, double ts, int64_t *k) {
    int64_t j;
    int n;
    if (!tick_floor(inst, x, ts, &j)) return false;
    if (j < 0) j = 0;
    for (n = 0; n < 4 && j > 0 && tick_time(inst, j - 1) >= x; ++n) j -= 1; /* rounding */
    for (n = 0; n < 4 && tick_time(inst, j) < x; ++n) j += 1;
    *k = j;
    return true;
}

bool sample_clock_start(Instance *inst, const char *fn) {
    double ts;
    if (!period_ok(inst, fn, &ts)) return false;
    inst->s.tick = 0;
    inst->s.sample_evaluated = false;
    /* internal sampling: the tick at t_0 is pending; event mode: wait for fmi3SetClock */
    inst->s.sample_pending = !inst->event_mode_used;
    return true;
}

Status sample_clock_do_step(Instance *inst, const char *fn, double t, double h, bool *event_needed,
                            bool *early_return, double *last_successful_time) {
    Status st = ST_OK;
    const double t_end = t + h;
    double ts, eps;
    int64_t k;
    if (!period_ok(inst, fn, &ts)) return ST_ERROR;
    eps = 1e-9 * ts;
    if (inst->event_mode_used) {
        /* first tick strictly after t */
        if (!first_tick_at_or_after(inst, t + eps, ts, &k)) {
            fmu_log_error(inst, "%s: t = %.17g is off the tick range of T_s = %.17g", fn, t, ts);
            return ST_ERROR;
        }
        if (tick_time(inst, k) <= t + eps) k += 1;
        if (tick_time(inst, k) < t_end - eps) {
            double tk = tick_time(inst, k);
            if (inst->early_return_allowed) {
                st = fmu_worst(st, fmu_advance(inst, tk));
                if (st >= ST_ERROR) return st;
                *event_needed = true;
                *early_return = true;
                *last_successful_time = tk;
                return st;
            }
            fmu_log_warning(inst,
                            "%s(%.17g, %.17g) steps over the tick of clock 'sample' at t = "
                            "%.17g: the tick is missed (use earlyReturnAllowed or a step "
                            "that ends at the tick)",
                            fn, t, h, tk);
            st = fmu_worst(st, ST_WARNING);
        }
    } else {
        /* ticks to run: the pending one at t, then every t_k in (t + eps, t_end - eps); a
         * doStep with more than FMU_MAX_TICKS_PER_STEP is refused before any work */
        int64_t k_end, k_next;
        if (!first_tick_at_or_after(inst, t_end - eps, ts, &k_end) ||
            !first_tick_at_or_after(inst, t + eps, ts, &k_next)) {
            fmu_log_error(inst, "%s(%.17g, %.17g) is off the tick range of T_s = %.17g", fn,
                          t, h, ts);
            return ST_ERROR;
        }
        if (inst->s.tick > k_next) k_next = inst->s.tick;
        if ((k_end - k_next) + (inst->s.sample_pending ? 1 : 0) > FMU_MAX_TICKS_PER_STEP) {
            fmu_log_error(inst,
                          "%s(%.17g, %.17g) would run %lld ticks of clock 'sample' (T_s = "
                          "%.17g s); at most %d per doStep: take shorter communication "
                          "steps",
                          fn, t, h,
                          (long long)((k_end - k_next) + (inst->s.sample_pending ? 1 : 0)),
                          ts, FMU_MAX_TICKS_PER_STEP);
            return ST_ERROR;
        }
        if (inst->s.sample_pending) {
            st = fmu_worst(st, sample_clock_commit(inst));
            if (st >= ST_ERROR) return st;
        }
        /* s.tick is the next tick not committed; skip ticks already behind (defensive) */
        if (inst->s.tick < k_next) inst->s.tick = k_next;
        while (tick_time(inst, inst->s.tick) < t_end - eps) {
            st = fmu_worst(st, fmu_advance(inst, tick_time(inst, inst->s.tick)));
            if (st >= ST_ERROR) return st;
            inst->s.sample_pending = true;
            inst->s.sample_evaluated = false;
            st = fmu_worst(st, sample_clock_commit(inst));
            if (st >= ST_ERROR) return st;
        }
    }
    st = fmu_worst(st, fmu_advance(inst, t_end));
    if (st >= ST_ERROR) return st;
    if (!inst->event_mode_used && tick_time(inst, inst->s.tick) <= t_end + eps) {
        inst->s.sample_pending = true;
        inst->s.sample_evaluated = false;
    }
    return st;
}

Status sample_clock_set(Instance *inst, const char *fn, const bool *values, size_t n) {
    size_t i;
    double ts;
    if (!period_ok(inst, fn, &ts)) return ST_ERROR;
    for (i = 0; i < n; ++i) {
        if (values[i]) {
            int64_t k;
            if (!tick_floor(inst, inst->s.time + 0.5 * ts, ts, &k)) {
                fmu_log_error(inst, "%s: t = %.17g is off the tick range of T_s = %.17g", fn,
                              inst->s.time, ts);
                return ST_ERROR;
            }
            if (fabs(inst->s.time - tick_time(inst, k)) > 1e-9 * ts || k < 0) {
                fmu_log_error(inst,
                              "%s: clock 'sample' activated at t = %.17g, which is not a "
                              "tick t_k = %.17g + k*%.17g (nearest: %.17g)",
                              fn, inst->s.time, inst->s.start_time, ts,
                              tick_time(inst, k < 0 ? 0 : k));
                return ST_ERROR;
            }
            if (!inst->s.sample_pending && inst->s.tick > k) {
                fmu_log_error(inst,
                              "%s: clock 'sample' already ticked at t = %.17g (tick %lld "
                              "was committed by fmi3UpdateDiscreteStates); the next tick is "
                              "at t = %.17g",
                              fn, inst->s.time, (long long)k, tick_time(inst, inst->s.tick));
                return ST_ERROR;
            }
            if (!inst->s.sample_pending || inst->s.tick != k) {
                inst->s.tick = k;
                inst->s.sample_pending = true;
                inst->s.sample_evaluated = false;
            }
        } else {
            inst->s.sample_pending = false;
            inst->s.sample_evaluated = false;
        }
    }
    return ST_OK;
}
#else
typedef int sample_clock_unused; /* ISO C: a translation unit is not empty */
#endif
