/*
 * fmu_core.h -- internal interface between the version-independent core (fmu_core.c) and the
 * thin FMI 3.0 / FMI 2.0 entry points (fmi3_api.c, fmi2_api.c). Model files include only fmu.h.
 *
 * The core never includes an FMI header: statuses, modes and types are the enums of fmu.h, and
 * each API file converts its own types and owns its logger callback.
 */
#ifndef ROBOTFMU_FMU_CORE_H
#define ROBOTFMU_FMU_CORE_H

#include "fmu.h"

/* How an API file delivers a formatted message to its importer's logger callback. */
typedef void (*LogSink)(Instance *inst, Status status, const char *category, const char *message);

/* Generic function pointer type to store the importer's callbacks. */
typedef void (*GenericFn)(void);

struct Instance {
    InstanceState s;         /* everything a snapshot captures (first member) */
    int fmi_version;         /* 2 or 3 */
    char *instance_name;
    void *env;               /* instanceEnvironment / componentEnvironment */
    GenericFn log_cb;        /* the importer's logger, cast back by the API file */
    LogSink sink;
    bool logging_on;         /* debug (OK-status) messages; errors, warnings: see log_off */
    unsigned log_off;        /* bit k set: FMU_LOG_CATEGORIES[k] switched off (SetDebugLogging) */
    bool event_mode_used;    /* FMI 3 eventModeUsed */
    bool early_return_allowed;
    bool terminate_requested; /* fmu_request_termination during the current DoStep / update */
    bool stop_time_defined;
    double stop_time;
    /* registry of the FMU state snapshots this instance made (fmu_state.c) */
    void **states;
    size_t n_states, cap_states;
};

/* Bit masks of modes for call-sequence checks. */
#define M_INST (1u << MODE_INSTANTIATED)
#define M_INIT (1u << MODE_INITIALIZATION)
#define M_EVENT (1u << MODE_EVENT)
#define M_STEP (1u << MODE_STEP)
#define M_TERM (1u << MODE_TERMINATED)
#define M_ERR (1u << MODE_ERROR)
#define M_ANY (M_INST | M_INIT | M_EVENT | M_STEP | M_TERM | M_ERR)

/* The log categories the FMU uses (declared in modelDescription.xml <LogCategories>, kept equal
 * to robotfmu.builder.modeldesc.LOG_CATEGORIES). */
#define FMU_N_LOG_CATEGORIES 3
extern const char *const FMU_LOG_CATEGORIES[FMU_N_LOG_CATEGORIES];

/* Longest log message in bytes, terminating NUL included (fmu_log truncates to it). */
#define FMU_LOG_MESSAGE_MAX 1024

/* fmi*SetDebugLogging: nCategories = 0 switches debug logging (all categories) on or off;
 * otherwise each named category is switched on or off; an unknown category is an error (and
 * nothing changes). Errors and warnings stay logged unless their category is switched off. */
Status fmu_set_debug_logging(Instance *inst, const char *fn, bool logging_on, size_t n,
                             const char *const categories[]);

const char *fmu_mode_name(const Instance *inst, Mode mode);
const char *fmu_type_name(const Instance *inst, VarType type);
Status fmu_check_mode(Instance *inst, const char *fn, unsigned allowed);

Instance *fmu_instantiate(int fmi_version, const char *instance_name, const char *token,
                          void *env, GenericFn log_cb, LogSink sink, bool logging_on,
                          bool event_mode_used, bool early_return_allowed);
void fmu_free(Instance *inst);
Status fmu_reset(Instance *inst, const char *fn);

Status fmu_enter_initialization(Instance *inst, const char *fn, double start_time,
                                bool stop_time_defined, double stop_time);
Status fmu_exit_initialization(Instance *inst, const char *fn);
Status fmu_enter_event_mode(Instance *inst, const char *fn);
Status fmu_enter_step_mode(Instance *inst, const char *fn);
Status fmu_terminate(Instance *inst, const char *fn);
Status fmu_do_step(Instance *inst, const char *fn, double t, double h, bool *event_needed,
                   bool *early_return, double *last_successful_time);
Status fmu_update_discrete_states(Instance *inst, const char *fn, bool *values_changed);

/* Get: fmu_get_begin once per call (mode check, lazy output update), then fmu_get_one per vr. */
Status fmu_get_begin(Instance *inst, const char *fn, const uint32_t *vr, size_t nvr,
                     VarType type);
Status fmu_get_one(Instance *inst, const char *fn, uint32_t vr, VarType type, double *value);
/* Set: fmu_set_check for every element first (nothing applied if one fails), then fmu_set_apply
 * for every element, then fmu_set_end. */
Status fmu_set_check(Instance *inst, const char *fn, uint32_t vr, VarType type, double value);
void fmu_set_apply(Instance *inst, uint32_t vr, double value);
Status fmu_set_end(Instance *inst, const char *fn, const uint32_t *vr, size_t nvr);
Status fmu_check_array(Instance *inst, const char *fn, const void *vr, size_t nvr,
                       const void *values, size_t nvalues);

/* Clock (FMI 3). */
Status fmu_set_clock(Instance *inst, const char *fn, const uint32_t *vr, size_t nvr,
                     const bool *values);
Status fmu_get_clock(Instance *inst, const char *fn, const uint32_t *vr, size_t nvr,
                     bool *values);
Status fmu_get_interval(Instance *inst, const char *fn, const uint32_t *vr, size_t nvr,
                        double *intervals, bool *unchanged);
Status fmu_get_shift(Instance *inst, const char *fn, const uint32_t *vr, size_t nvr,
                     double *shifts);
Status fmu_set_interval(Instance *inst, const char *fn, const uint32_t *vr, size_t nvr,
                        const double *intervals);

/* FMU state snapshots and serialization (fmu_state.c); FMU_STATE_LAYOUT is the version of the
 * serialized layout. fmu_free_all_states frees the snapshots still registered (fmu_free). */
#define FMU_STATE_LAYOUT 2u
void fmu_free_all_states(Instance *inst);
Status fmu_get_fmu_state(Instance *inst, const char *fn, void **state);
Status fmu_set_fmu_state(Instance *inst, const char *fn, const void *state);
Status fmu_free_fmu_state(Instance *inst, const char *fn, void **state);
Status fmu_serialized_size(Instance *inst, const char *fn, const void *state, size_t *size);
Status fmu_serialize(Instance *inst, const char *fn, const void *state, unsigned char *buf,
                     size_t size);
Status fmu_deserialize(Instance *inst, const char *fn, const unsigned char *buf, size_t size,
                       void **state);

/* An unsupported entry point: logs "<fn> is not supported by this FMU (<why>)". */
Status fmu_unsupported(Instance *inst, const char *fn, const char *why);

/* The result of a model_* function: ST_ERROR or worse puts the instance in MODE_ERROR. */
Status fmu_model_result(Instance *inst, Status st);
/* The more severe of two statuses. */
static inline Status fmu_worst(Status a, Status b) { return a > b ? a : b; }
/* Advance the continuous part to t_to (model_do_step if t_to > time), set time = t_to. */
Status fmu_advance(Instance *inst, double t_to);
#endif /* ROBOTFMU_FMU_CORE_H */
