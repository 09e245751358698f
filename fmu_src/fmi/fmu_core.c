/*
 * fmu_core.c -- the generic FMI layer shared by every FMU of the project and by both FMI
 * versions: instance memory, the call-sequence state machine, logging, get/set dispatch over
 * VAR_TABLE (type, causality, variability, mode, finiteness and min/max checks), FMU state
 * snapshots (fmu_state.c), the calls into the sample clock (sample_clock.c) and the bounds that
 * keep every doStep's work finite (FMU_TIME_MAX, FMU_SAMPLE_PERIOD_MIN, FMU_MAX_TICKS_PER_STEP
 * in fmu.h).
 *
 * Error policy: a rejected call (bad argument, illegal call sequence, bad value) logs a message
 * naming the function, the variable and the value, returns ST_ERROR and leaves the instance as it
 * was (nothing of a rejected set is applied). A failure reported by the model (ST_ERROR or worse
 * from a model_* function) puts the instance in MODE_ERROR: only get, get/set FMU state, reset
 * and free are then allowed.
 *
 * The sample clock (ticks, pending/evaluated, internal sampling) is sample_clock.c.
 */
#include "fmu_core.h"
#include "sample_clock.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define TIME_TOL(t) FMU_TIME_TOL(t)

/* ---- accessors ---------------------------------------------------------------------------- */
InstanceState *fmu_state(Instance *inst) { return &inst->s; }

const InstanceState *fmu_cstate(const Instance *inst) { return &inst->s; }

bool fmu_event_mode_used(const Instance *inst) { return inst->event_mode_used; }

void fmu_request_termination(Instance *inst) {
    if (inst->fmi_version == 2)
        fmu_log_warning(inst, "t = %.17g: the model asks to end the simulation (FMI 2.0 "
                              "fmi2DoStep cannot report terminateSimulation)", inst->s.time);
    inst->terminate_requested = true;
}

const char *fmu_mode_name(const Instance *inst, Mode mode) {
    switch (mode) {
        case MODE_INSTANTIATED: return "Instantiated";
        case MODE_INITIALIZATION: return "Initialization";
        case MODE_EVENT: return "Event";
        case MODE_STEP: return inst->fmi_version == 2 ? "Step (slaveInitialized)" : "Step";
        case MODE_TERMINATED: return "Terminated";
        case MODE_ERROR: return "Error";
    }
    return "unknown";
}

const char *fmu_type_name(const Instance *inst, VarType type) {
    bool v2 = inst->fmi_version == 2;
    switch (type) {
        case VT_FLOAT64: return v2 ? "Real" : "Float64";
        case VT_INT32: return v2 ? "Integer" : "Int32";
        case VT_BOOLEAN: return "Boolean";
        case VT_CLOCK: return "Clock";
    }
    return "unknown";
}

static const char *causality_name(Causality c) {
    switch (c) {
        case CAUS_PARAMETER: return "parameter";
        case CAUS_CALCULATED_PARAMETER: return "calculatedParameter";
        case CAUS_INPUT: return "input";
        case CAUS_OUTPUT: return "output";
        case CAUS_LOCAL: return "local";
        case CAUS_INDEPENDENT: return "independent";
    }
    return "unknown";
}

static const char *variability_name(Variability v) {
    switch (v) {
        case VAR_CONSTANT: return "constant";
        case VAR_FIXED: return "fixed";
        case VAR_TUNABLE: return "tunable";
        case VAR_DISCRETE: return "discrete";
        case VAR_CONTINUOUS: return "continuous";
    }
    return "unknown";
}

/* ---- logging ------------------------------------------------------------------------------ */
const char *const FMU_LOG_CATEGORIES[FMU_N_LOG_CATEGORIES] = {"logStatusWarning",
                                                              "logStatusDiscard",
                                                              "logStatusError"};

static int log_category_index(const char *category) {
    int k;
    for (k = 0; k < FMU_N_LOG_CATEGORIES; ++k)
        if (category && strcmp(category, FMU_LOG_CATEGORIES[k]) == 0) return k;
    return -1;
}

Status fmu_set_debug_logging(Instance *inst, const char *fn, bool logging_on, size_t n,
                             const char *const categories[]) {
    size_t i;
    unsigned off = inst->log_off;
    if (n == 0) {
        inst->logging_on = logging_on;
        inst->log_off = logging_on ? 0u : inst->log_off;
        return ST_OK;
    }
    if (!categories) {
        fmu_log_error(inst, "%s: categories is NULL with nCategories = %lu", fn,
                      (unsigned long)n);
        return ST_ERROR;
    }
    for (i = 0; i < n; ++i) {
        int k = log_category_index(categories[i]);
        if (k < 0) {
            fmu_log_error(inst,
                          "%s: unknown log category '%s' (this FMU has logStatusWarning, "
                          "logStatusDiscard, logStatusError)",
                          fn, categories[i] ? categories[i] : "(null)");
            return ST_ERROR;
        }
        if (logging_on)
            off &= ~(1u << k);
        else
            off |= 1u << k;
    }
    inst->log_off = off;
    if (logging_on) inst->logging_on = true;
    return ST_OK;
}

void fmu_log(Instance *inst, Status status, const char *category, const char *fmt, ...) {
    char buf[FMU_LOG_MESSAGE_MAX];
    va_list ap;
    int k;
    if (!inst || !inst->sink) return;
    if (status == ST_OK && !inst->logging_on) return;
    k = log_category_index(category);
    if (k >= 0 && (inst->log_off & (1u << k))) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    inst->sink(inst, status, category, buf);
}

static void mode_list(const Instance *inst, unsigned allowed, char *buf, size_t n) {
    size_t used = 0;
    int m;
    buf[0] = '\0';
    for (m = MODE_INSTANTIATED; m <= MODE_ERROR; ++m) {
        if (allowed & (1u << m)) {
            int k = snprintf(buf + used, n - used, "%s%s", used ? ", " : "",
                             fmu_mode_name(inst, (Mode)m));
            if (k < 0 || (size_t)k >= n - used) break;
            used += (size_t)k;
        }
    }
}

Status fmu_check_mode(Instance *inst, const char *fn, unsigned allowed) {
    char list[160];
    if (allowed & (1u << inst->s.mode)) return ST_OK;
    mode_list(inst, allowed, list, sizeof list);
    fmu_log_error(inst, "%s called in %s mode; allowed only in %s mode", fn,
                  fmu_mode_name(inst, inst->s.mode), list);
    return ST_ERROR;
}

Status fmu_unsupported(Instance *inst, const char *fn, const char *why) {
    fmu_log_error(inst, "%s is not supported by this FMU (%s)", fn, why);
    return ST_ERROR;
}

Status fmu_model_result(Instance *inst, Status st) {
    if (st >= ST_ERROR) inst->s.mode = MODE_ERROR;
    return st;
}

/* ---- instance lifecycle ------------------------------------------------------------------- */
static void load_start_values(Instance *inst) {
    int vr;
    InstanceState *s = &inst->s;
    memset(s, 0, sizeof *s);
    for (vr = 0; vr < N_VARS; ++vr) s->values[vr] = VAR_TABLE[vr].start;
    s->mode = MODE_INSTANTIATED;
    s->time = 0.0;
    s->start_time = 0.0;
    s->outputs_dirty = true;
    s->tick = 0;
    s->sample_pending = false;
    s->sample_evaluated = false;
    model_reset(inst);
}

static char *copy_string(const char *src) {
    size_t n = strlen(src ? src : "") + 1;
    char *dst = (char *)malloc(n);
    if (dst) memcpy(dst, src ? src : "", n);
    return dst;
}

Instance *fmu_instantiate(int fmi_version, const char *instance_name, const char *token,
                          void *env, GenericFn log_cb, LogSink sink, bool logging_on,
                          bool event_mode_used, bool early_return_allowed) {
    Instance tmp;
    Instance *inst;
    /* a stack instance only to deliver an error message before allocation */
    memset(&tmp, 0, sizeof tmp);
    tmp.fmi_version = fmi_version;
    tmp.instance_name = (char *)(instance_name ? instance_name : "");
    tmp.env = env;
    tmp.log_cb = log_cb;
    tmp.sink = sink;
    if (!token || strcmp(token, INSTANTIATION_TOKEN) != 0) {
        fmu_log_error(&tmp,
                      "instantiate: instantiation token/GUID '%s' does not match this FMU's '%s' "
                      "(modelDescription.xml and binary of different builds?)",
                      token ? token : "(null)", INSTANTIATION_TOKEN);
        return NULL;
    }
    inst = (Instance *)calloc(1, sizeof *inst);
    if (!inst) {
        fmu_log_error(&tmp, "instantiate: out of memory (%lu bytes)",
                      (unsigned long)sizeof *inst);
        return NULL;
    }
    inst->fmi_version = fmi_version;
    inst->instance_name = copy_string(instance_name);
    if (!inst->instance_name) {
        free(inst);
        fmu_log_error(&tmp, "instantiate: out of memory");
        return NULL;
    }
    inst->env = env;
    inst->log_cb = log_cb;
    inst->sink = sink;
    inst->logging_on = logging_on;
    inst->event_mode_used = event_mode_used;
    inst->early_return_allowed = early_return_allowed;
    load_start_values(inst);
    return inst;
}

void fmu_free(Instance *inst) {
    if (!inst) return;
    fmu_free_all_states(inst);
    free(inst->instance_name);
    free(inst);
}

Status fmu_reset(Instance *inst, const char *fn) {
    (void)fn;
    load_start_values(inst);
    inst->stop_time_defined = false;
    inst->stop_time = 0.0;
    return ST_OK;
}

/* ---- mode transitions --------------------------------------------------------------------- */
Status fmu_enter_initialization(Instance *inst, const char *fn, double start_time,
                                bool stop_time_defined, double stop_time) {
    if (fmu_check_mode(inst, fn, M_INST) != ST_OK) return ST_ERROR;
    if (!isfinite(start_time)) {
        fmu_log_error(inst, "%s: startTime = %g is not finite", fn, start_time);
        return ST_ERROR;
    }
    if (fabs(start_time) > FMU_TIME_MAX) {
        fmu_log_error(inst, "%s: startTime = %.17g s is outside [-%g, %g] s, the time range of "
                      "this FMU", fn, start_time, FMU_TIME_MAX, FMU_TIME_MAX);
        return ST_ERROR;
    }
    if (stop_time_defined && !(stop_time >= start_time)) {
        fmu_log_error(inst, "%s: stopTime = %.17g is before startTime = %.17g", fn, stop_time,
                      start_time);
        return ST_ERROR;
    }
    inst->s.start_time = start_time;
    inst->s.time = start_time;
    inst->s.values[0] = start_time;
    inst->stop_time_defined = stop_time_defined;
    inst->stop_time = stop_time;
    inst->s.mode = MODE_INITIALIZATION;
    inst->s.outputs_dirty = true;
    return ST_OK;
}

Status fmu_exit_initialization(Instance *inst, const char *fn) {
    Status st;
    if (fmu_check_mode(inst, fn, M_INIT) != ST_OK) return ST_ERROR;
    st = fmu_model_result(inst, model_initialize(inst));
    if (st >= ST_ERROR) {
        fmu_log_error(inst, "%s: model initialization failed at t = %.17g (see the message above)",
                      fn, inst->s.time);
        return st;
    }
    inst->s.outputs_dirty = false;
#if MODEL_HAS_CLOCK
    if (!sample_clock_start(inst, fn)) {
        inst->s.mode = MODE_ERROR;
        return ST_ERROR;
    }
#endif
    inst->s.mode = inst->event_mode_used ? MODE_EVENT : MODE_STEP;
    return st;
}

Status fmu_enter_event_mode(Instance *inst, const char *fn) {
    if (fmu_check_mode(inst, fn, M_STEP) != ST_OK) return ST_ERROR;
    if (!inst->event_mode_used) {
        fmu_log_error(inst, "%s: the instance was created with eventModeUsed = false", fn);
        return ST_ERROR;
    }
    inst->s.mode = MODE_EVENT;
    return ST_OK;
}

Status fmu_enter_step_mode(Instance *inst, const char *fn) {
    if (fmu_check_mode(inst, fn, M_EVENT) != ST_OK) return ST_ERROR;
#if MODEL_HAS_CLOCK
    if (inst->s.sample_pending) {
        fmu_log_error(inst,
                      "%s: clock 'sample' is still active at t = %.17g; call "
                      "fmi3UpdateDiscreteStates first (it commits the tick and deactivates the "
                      "clock)",
                      fn, inst->s.time);
        return ST_ERROR;
    }
#endif
    inst->s.mode = MODE_STEP;
    return ST_OK;
}

Status fmu_terminate(Instance *inst, const char *fn) {
    /* FMI 3.0 (super state Initialized) and FMI 2.0 (slaveInitialized): only after
     * ExitInitializationMode */
    if (fmu_check_mode(inst, fn, M_STEP | M_EVENT) != ST_OK) return ST_ERROR;
    inst->s.mode = MODE_TERMINATED;
    return ST_OK;
}

Status fmu_update_discrete_states(Instance *inst, const char *fn, bool *values_changed) {
    Status st = ST_OK;
    *values_changed = false;
    if (fmu_check_mode(inst, fn, M_EVENT) != ST_OK) return ST_ERROR;
#if MODEL_HAS_CLOCK
    if (inst->s.sample_pending) {
        st = sample_clock_commit(inst);
        if (st >= ST_ERROR) return st;
        *values_changed = true;
    }
#endif
    if (inst->s.outputs_dirty) {
        st = fmu_worst(st, fmu_model_result(inst, model_update_outputs(inst)));
        if (st >= ST_ERROR) return st;
        inst->s.outputs_dirty = false;
    }
    return st;
}

/* ---- doStep ------------------------------------------------------------------------------- */
Status fmu_advance(Instance *inst, double t_to) {
    double t = inst->s.time;
    Status st = ST_OK;
    if (t_to > t) {
        st = fmu_model_result(inst, model_do_step(inst, t, t_to - t));
        if (st >= ST_ERROR) return st;
    }
    inst->s.time = t_to;
    inst->s.values[0] = t_to;
    inst->s.outputs_dirty = false;
    return st;
}

Status fmu_do_step(Instance *inst, const char *fn, double t, double h, bool *event_needed,
                   bool *early_return, double *last_successful_time) {
    Status st = ST_OK;
    double t_end;
    *event_needed = false;
    *early_return = false;
    *last_successful_time = inst->s.time;
    if (fmu_check_mode(inst, fn, M_STEP) != ST_OK) return ST_ERROR;
    if (!isfinite(t)) {
        fmu_log_error(inst, "%s: currentCommunicationPoint = %g is not finite", fn, t);
        return ST_ERROR;
    }
    if (!(h > 0.0) || !isfinite(h)) {
        fmu_log_error(inst, "%s: communicationStepSize = %g at t = %.17g: must be finite and > 0",
                      fn, h, t);
        return ST_ERROR;
    }
    if (fabs(t - inst->s.time) > TIME_TOL(inst->s.time)) {
        fmu_log_error(inst,
                      "%s: currentCommunicationPoint = %.17g differs from the FMU's time %.17g "
                      "(communication points must be contiguous and monotonic; restore an FMU "
                      "state to go back)",
                      fn, t, inst->s.time);
        return ST_ERROR;
    }
    t_end = t + h;
    if (t_end > FMU_TIME_MAX) {
        fmu_log_error(inst, "%s(%.17g, %.17g): t + h = %.17g s is beyond %g s, the time range of "
                      "this FMU", fn, t, h, t_end, FMU_TIME_MAX);
        return ST_ERROR;
    }
    if (inst->stop_time_defined && t_end > inst->stop_time + TIME_TOL(inst->stop_time)) {
        /* FMI 3.0 fmi3EnterInitializationMode / FMI 2.0 fmi2SetupExperiment: computing past
         * stopTime must return Error */
        fmu_log_error(inst, "%s(%.17g, %.17g): t + h = %.17g is beyond stopTime = %.17g", fn, t,
                      h, t_end, inst->stop_time);
        return ST_ERROR;
    }
    if (model_check_step(inst, t, h) >= ST_ERROR) return ST_ERROR; /* refused: unchanged */
    inst->s.time = t; /* adopt the master's value (within the tolerance) */
#if MODEL_HAS_CLOCK
    st = sample_clock_do_step(inst, fn, t, h, event_needed, early_return, last_successful_time);
    if (st >= ST_ERROR || *early_return) return st;
#else
    st = fmu_worst(st, fmu_advance(inst, t_end));
    if (st >= ST_ERROR) return st;
#endif
    *last_successful_time = inst->s.time;
    return st;
}

/* ---- get / set ---------------------------------------------------------------------------- */
static Status check_vr(Instance *inst, const char *fn, uint32_t vr, VarType type) {
    const VarInfo *v;
    if (vr >= (uint32_t)N_VARS) {
        fmu_log_error(inst, "%s: value reference %lu does not exist (this FMU has %d variables)",
                      fn, (unsigned long)vr, N_VARS);
        return ST_ERROR;
    }
    v = &VAR_TABLE[vr];
    if (v->type != type || (inst->fmi_version == 2 && v->type == VT_CLOCK)) {
        fmu_log_error(inst, "%s: variable '%s' (vr %lu) is of type %s, not %s", fn, v->name,
                      (unsigned long)vr, fmu_type_name(inst, v->type), fmu_type_name(inst, type));
        return ST_ERROR;
    }
    return ST_OK;
}

#if MODEL_HAS_CLOCK
static bool clock_rule_applies(const Instance *inst, const VarInfo *v) {
    return v->clocked && inst->fmi_version == 3 && inst->event_mode_used;
}
#endif

Status fmu_get_begin(Instance *inst, const char *fn, const uint32_t *vr, size_t nvr,
                     VarType type) {
    size_t i;
    bool wants_outputs = false;
    Status st = ST_OK;
    (void)type;
    if (nvr > 0 && !vr) {
        fmu_log_error(inst, "%s: valueReferences is NULL with %lu values", fn,
                      (unsigned long)nvr);
        return ST_ERROR;
    }
    if (fmu_check_mode(inst, fn, M_INIT | M_EVENT | M_STEP | M_TERM | M_ERR) != ST_OK)
        return ST_ERROR;
    for (i = 0; i < nvr; ++i) {
        if (vr[i] < (uint32_t)N_VARS) {
            Causality c = VAR_TABLE[vr[i]].causality;
            if (c == CAUS_OUTPUT || c == CAUS_LOCAL || c == CAUS_CALCULATED_PARAMETER)
                wants_outputs = true;
        }
    }
    inst->s.values[0] = inst->s.time;
    if (!wants_outputs || inst->s.mode == MODE_TERMINATED || inst->s.mode == MODE_ERROR)
        return ST_OK;
    if (inst->s.mode == MODE_INITIALIZATION) {
        if (inst->s.outputs_dirty) {
            st = model_initialize(inst); /* idempotent: initial outputs from the parameters */
            if (st >= ST_ERROR) return st;
            inst->s.outputs_dirty = false;
        }
        return st;
    }
    if (inst->s.outputs_dirty) {
        st = fmu_model_result(inst, model_update_outputs(inst));
        if (st >= ST_ERROR) return st;
        inst->s.outputs_dirty = false;
    }
#if MODEL_HAS_CLOCK
    st = fmu_worst(st, sample_clock_evaluate(inst));
#endif
    return st;
}

Status fmu_get_one(Instance *inst, const char *fn, uint32_t vr, VarType type, double *value) {
    if (check_vr(inst, fn, vr, type) != ST_OK) return ST_ERROR;
#if MODEL_HAS_CLOCK
    if (clock_rule_applies(inst, &VAR_TABLE[vr]) && !inst->s.sample_pending &&
        inst->s.mode != MODE_INITIALIZATION) {
        fmu_log_error(inst,
                      "%s: clocked variable '%s' can be read only while clock 'sample' is active "
                      "(the clock is inactive at t = %.17g in %s mode)",
                      fn, VAR_TABLE[vr].name, inst->s.time, fmu_mode_name(inst, inst->s.mode));
        return ST_ERROR;
    }
#endif
    *value = inst->s.values[vr];
    return ST_OK;
}

Status fmu_set_check(Instance *inst, const char *fn, uint32_t vr, VarType type, double value) {
    const VarInfo *v;
    Mode m = inst->s.mode;
    bool ok;
    if (check_vr(inst, fn, vr, type) != ST_OK) return ST_ERROR;
    v = &VAR_TABLE[vr];
    if (v->causality == CAUS_INPUT) {
        ok = (m == MODE_INSTANTIATED || m == MODE_INITIALIZATION || m == MODE_STEP ||
              m == MODE_EVENT);
    } else if (v->causality == CAUS_PARAMETER && v->variability == VAR_FIXED) {
        ok = (m == MODE_INSTANTIATED || m == MODE_INITIALIZATION);
    } else if (v->causality == CAUS_PARAMETER && v->variability == VAR_TUNABLE) {
        ok = (m == MODE_INSTANTIATED || m == MODE_INITIALIZATION || m == MODE_STEP ||
              m == MODE_EVENT);
    } else {
        fmu_log_error(inst, "%s: variable '%s' (vr %lu) is a %s %s and cannot be set", fn,
                      v->name, (unsigned long)vr, variability_name(v->variability),
                      causality_name(v->causality));
        return ST_ERROR;
    }
    if (!ok) {
        fmu_log_error(inst, "%s: %s %s '%s' cannot be set in %s mode%s", fn,
                      variability_name(v->variability), causality_name(v->causality), v->name,
                      fmu_mode_name(inst, m),
                      (v->causality == CAUS_PARAMETER && v->variability == VAR_FIXED)
                          ? " (a fixed parameter is settable only before the end of "
                            "Initialization mode)"
                          : "");
        return ST_ERROR;
    }
#if MODEL_HAS_CLOCK
    if (clock_rule_applies(inst, v) && (m == MODE_STEP || m == MODE_EVENT) &&
        !inst->s.sample_pending) {
        fmu_log_error(inst,
                      "%s: clocked variable '%s' can be set only while clock 'sample' is active "
                      "(the clock is inactive at t = %.17g in %s mode)",
                      fn, v->name, inst->s.time, fmu_mode_name(inst, m));
        return ST_ERROR;
    }
#endif
    if (type == VT_FLOAT64 && !isfinite(value)) {
        fmu_log_error(inst, "%s: %s = %g is not a finite number (t = %.17g)", fn, v->name, value,
                      inst->s.time);
        return ST_ERROR;
    }
    if (value < v->min) {
        fmu_log_error(inst, "%s: %s = %.17g is below its minimum %.17g", fn, v->name, value,
                      v->min);
        return ST_ERROR;
    }
    if (value > v->max) {
        fmu_log_error(inst, "%s: %s = %.17g is above its maximum %.17g", fn, v->name, value,
                      v->max);
        return ST_ERROR;
    }
    return model_check_value(inst, (int)vr, value) >= ST_ERROR ? ST_ERROR : ST_OK;
}

void fmu_set_apply(Instance *inst, uint32_t vr, double value) {
    inst->s.values[vr] = value;
    inst->s.outputs_dirty = true;
    inst->s.sample_evaluated = false;
}

Status fmu_set_end(Instance *inst, const char *fn, const uint32_t *vr, size_t nvr) {
    size_t i;
    (void)fn;
    if (inst->s.mode != MODE_STEP && inst->s.mode != MODE_EVENT) return ST_OK;
    for (i = 0; i < nvr; ++i) {
        if (VAR_TABLE[vr[i]].causality == CAUS_PARAMETER)
            return fmu_model_result(inst, model_parameters_changed(inst));
    }
    return ST_OK;
}

Status fmu_check_array(Instance *inst, const char *fn, const void *vr, size_t nvr,
                       const void *values, size_t nvalues) {
    if (nvr > 0 && (!vr || !values)) {
        fmu_log_error(inst, "%s: NULL array argument with %lu value references", fn,
                      (unsigned long)nvr);
        return ST_ERROR;
    }
    if (nvalues != nvr) {
        fmu_log_error(inst,
                      "%s: nValues = %lu differs from nValueReferences = %lu (this FMU has "
                      "scalar variables only)",
                      fn, (unsigned long)nvalues, (unsigned long)nvr);
        return ST_ERROR;
    }
    return ST_OK;
}

/* ---- clock API (FMI 3) -------------------------------------------------------------------- */
static Status check_clock_vr(Instance *inst, const char *fn, const uint32_t *vr, size_t nvr) {
    size_t i;
    if (nvr > 0 && !vr) {
        fmu_log_error(inst, "%s: valueReferences is NULL", fn);
        return ST_ERROR;
    }
#if MODEL_HAS_CLOCK && !MODEL_CLOCK_EXPOSED
    if (nvr > 0) { /* the build without clock: the sampling is internal */
        fmu_log_error(inst, "%s: this FMU declares no clock (it samples itself every T_s)", fn);
        return ST_ERROR;
    }
#endif
    for (i = 0; i < nvr; ++i) {
        if (vr[i] >= (uint32_t)N_VARS || VAR_TABLE[vr[i]].type != VT_CLOCK) {
            fmu_log_error(inst, "%s: value reference %lu%s%s%s is not a clock", fn,
                          (unsigned long)vr[i], vr[i] < (uint32_t)N_VARS ? " ('" : "",
                          vr[i] < (uint32_t)N_VARS ? VAR_TABLE[vr[i]].name : "",
                          vr[i] < (uint32_t)N_VARS ? "')" : "");
            return ST_ERROR;
        }
    }
    return ST_OK;
}

Status fmu_set_clock(Instance *inst, const char *fn, const uint32_t *vr, size_t nvr,
                     const bool *values) {
    if (check_clock_vr(inst, fn, vr, nvr) != ST_OK) return ST_ERROR;
    if (fmu_check_mode(inst, fn, M_EVENT) != ST_OK) return ST_ERROR;
#if MODEL_HAS_CLOCK
    if (!values) return fmu_check_array(inst, fn, vr, nvr, values, nvr);
    return sample_clock_set(inst, fn, values, nvr);
#else
    (void)values;
    return ST_OK; /* no clocks: check_clock_vr let only nvr = 0 through */
#endif
}

Status fmu_get_clock(Instance *inst, const char *fn, const uint32_t *vr, size_t nvr,
                     bool *values) {
    size_t i;
    if (check_clock_vr(inst, fn, vr, nvr) != ST_OK) return ST_ERROR;
    if (fmu_check_mode(inst, fn, M_EVENT | M_STEP | M_INIT) != ST_OK) return ST_ERROR;
    if (nvr > 0 && !values) return fmu_check_array(inst, fn, vr, nvr, values, nvr + 1);
    for (i = 0; i < nvr; ++i) values[i] = inst->s.sample_pending;
    return ST_OK;
}

Status fmu_get_interval(Instance *inst, const char *fn, const uint32_t *vr, size_t nvr,
                        double *intervals, bool *unchanged) {
    if (check_clock_vr(inst, fn, vr, nvr) != ST_OK) return ST_ERROR;
    if (fmu_check_mode(inst, fn, M_INIT | M_EVENT | M_STEP) != ST_OK) return ST_ERROR;
#if MODEL_HAS_CLOCK
    {
        size_t i;
        if (nvr > 0 && (!intervals || !unchanged))
            return fmu_check_array(inst, fn, vr, nvr, NULL, nvr);
        for (i = 0; i < nvr; ++i) {
            intervals[i] = model_sample_period(inst);
            unchanged[i] = true;
        }
    }
#else
    (void)intervals;
    (void)unchanged;
#endif
    return ST_OK;
}

Status fmu_get_shift(Instance *inst, const char *fn, const uint32_t *vr, size_t nvr,
                     double *shifts) {
    size_t i;
    if (check_clock_vr(inst, fn, vr, nvr) != ST_OK) return ST_ERROR;
    if (fmu_check_mode(inst, fn, M_INIT | M_EVENT | M_STEP) != ST_OK) return ST_ERROR;
    if (nvr > 0 && !shifts) return fmu_check_array(inst, fn, vr, nvr, NULL, nvr);
    for (i = 0; i < nvr; ++i) shifts[i] = 0.0;
    return ST_OK;
}

Status fmu_set_interval(Instance *inst, const char *fn, const uint32_t *vr, size_t nvr,
                        const double *intervals) {
    if (check_clock_vr(inst, fn, vr, nvr) != ST_OK) return ST_ERROR;
    if (fmu_check_mode(inst, fn, M_INST | M_INIT) != ST_OK) return ST_ERROR;
#if MODEL_HAS_CLOCK && defined(CLOCK_PERIOD_VR)
    {
        size_t i;
        if (nvr > 0 && !intervals) return fmu_check_array(inst, fn, vr, nvr, NULL, nvr + 1);
        for (i = 0; i < nvr; ++i) {
            if (!(intervals[i] > 0.0) || !isfinite(intervals[i])) {
                fmu_log_error(inst, "%s: interval of clock 'sample' = %g s must be finite and > 0",
                              fn, intervals[i]);
                return ST_ERROR;
            }
            if (fmu_set_check(inst, fn, CLOCK_PERIOD_VR, VAR_TABLE[CLOCK_PERIOD_VR].type,
                              intervals[i]) != ST_OK)
                return ST_ERROR;
        }
        for (i = 0; i < nvr; ++i) fmu_set_apply(inst, CLOCK_PERIOD_VR, intervals[i]);
        return ST_OK;
    }
#else
    (void)intervals;
    return fmu_unsupported(inst, fn, "the clock interval is not settable");
#endif
}
