/*
 * fmu.h -- the contract between the generic FMI layer (fmu_src/fmi/) and a model file
 * (fmu_src/plant/, fmu_src/controller/).
 *
 * The generic layer owns: the FMI 2.0 and FMI 3.0 entry points, the call-sequence state machine,
 * instance memory, logging, get/set dispatch over the variable table (type, causality,
 * variability, finiteness and min/max checks), FMU state get/set/serialize, and -- for a clocked
 * FMU -- the sample clock (FMI 3 Event Mode ticks, or internal sampling at every multiple of T_s
 * inside doStep when event mode is not used or in the FMI 2.0 build).
 *
 * A model file owns only its equations. It reads and writes variables through
 * inst->s.values[vr] (every variable's current value, indexed by value reference, stored as
 * double whatever its FMI type) and keeps private state in inst->s.model (ModelData, a
 * pointer-free struct declared in the model's model_data.h so that an FMU state snapshot is a
 * plain copy of inst->s; a serialized state holds only the fields the model lists in
 * MODEL_STATE_FIELDS, see below).
 *
 * Generated per FMU by the builder (robotfmu.builder) from one variable table:
 *   fmu_vars.h : MODEL_IDENTIFIER_STR, INSTANTIATION_TOKEN, N_JOINTS, N_VARS, MODEL_HAS_CLOCK,
 *                enum of value references VR_<name> (vr 0 is `time`), and for each per-joint
 *                family a base macro, e.g. VR_V(j) == VR_V1 + j for j = 0..N_JOINTS-1
 *                (families are contiguous), N_<family> (its length); for a clocked FMU
 *                CLOCK_VR (vr of the clock `sample`) and CLOCK_PERIOD_VR (vr of the Float64
 *                parameter holding T_s, set by fmi3SetIntervalDecimal). fmu_vars.h includes
 *                nothing and may be included on its own; fmu.h declares VAR_TABLE.
 *   fmu_vars.c : the VarInfo table, start values taken from the robot description.
 *
 * Sources are shipped flat in the FMU's sources/ directory (fmpy compile builds them with
 * sources/ as the only include directory): include project headers by base name
 * ("robot_dynamics.h", never "../robot/robot_dynamics.h"), and keep base names unique.
 */
#ifndef ROBOTFMU_FMU_H
#define ROBOTFMU_FMU_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

typedef enum { ST_OK = 0, ST_WARNING, ST_DISCARD, ST_ERROR, ST_FATAL } Status;

typedef enum {
    VT_FLOAT64 = 0, /* fmi2Real / fmi3Float64 */
    VT_INT32,       /* fmi2Integer / fmi3Int32 */
    VT_BOOLEAN,     /* fmi2Boolean / fmi3Boolean */
    VT_CLOCK        /* fmi3Clock (FMI 3 only; absent from the FMI 2 XML) */
} VarType;

typedef enum {
    CAUS_PARAMETER = 0,
    CAUS_CALCULATED_PARAMETER,
    CAUS_INPUT,
    CAUS_OUTPUT,
    CAUS_LOCAL,
    CAUS_INDEPENDENT
} Causality;

typedef enum { VAR_CONSTANT = 0, VAR_FIXED, VAR_TUNABLE, VAR_DISCRETE, VAR_CONTINUOUS } Variability;

typedef struct {
    const char *name;
    VarType type;
    Causality causality;
    Variability variability;
    double start;
    double min; /* -INFINITY when unbounded */
    double max; /* +INFINITY when unbounded */
    bool clocked; /* FMI 3: belongs to the sample clock (get/set only while it is active) */
} VarInfo;

#include "fmu_vars.h"   /* generated: value references, N_VARS (standalone header) */
#include "model_data.h" /* per model: typedef struct {...} ModelData; (no pointers) */

extern const VarInfo VAR_TABLE[N_VARS]; /* generated fmu_vars.c, indexed by value reference */

typedef enum {
    MODE_INSTANTIATED = 0,
    MODE_INITIALIZATION,
    MODE_EVENT,       /* FMI 3 only */
    MODE_STEP,        /* FMI 2 "slave initialized" */
    MODE_TERMINATED,
    MODE_ERROR
} Mode;

/* ---- limits of the layer (docs/using-the-fmus.md, "Limits") ------------------------------------
 * FMU_TIME_MAX: |startTime| and every time the FMU reaches stay within +-1e8 s (3.2 years), so
 *   that t keeps a resolution of 1.5e-8 s (the integrator's step floor and a tick grid of
 *   T_s >= FMU_SAMPLE_PERIOD_MIN stay meaningful) and tick indices (< 2^53) convert between
 *   int64 and double exactly.
 * FMU_SAMPLE_PERIOD_MIN: the smallest sample period T_s of a clocked FMU, 1 us (whatever the
 *   model declares; a model declares it as its period parameter's min).
 * FMU_MAX_TICKS_PER_STEP: a doStep of internal sampling handles at most this many ticks; a
 *   longer one is refused before any work. */
#define FMU_TIME_MAX 1e8
#define FMU_SAMPLE_PERIOD_MIN 1e-6
#define FMU_MAX_TICKS_PER_STEP 100000
#define FMU_TICK_MAX 9007199254740992LL /* 2^53 */
/* tolerance when comparing a master's communication point with the FMU's time */
#define FMU_TIME_TOL(t) (1e-9 * (fabs(t) > 1.0 ? fabs(t) : 1.0))

/* Everything an FMU state snapshot must capture: pointer-free, copied as a whole. */
typedef struct {
    Mode mode;
    double time;
    double start_time;
    double values[N_VARS];
    bool outputs_dirty;   /* an input or parameter changed since outputs were last computed */
    /* sample clock (used when MODEL_HAS_CLOCK) */
    int64_t tick;         /* index of the next tick not yet committed; t_k = start_time + k*T_s */
    bool sample_pending;  /* the tick at `time` is active and not yet committed */
    bool sample_evaluated;/* model_sample_evaluate ran for the pending tick with current inputs */
    ModelData model;
} InstanceState;

typedef struct Instance Instance;

/* Logging: messages name the variable and the value; category "logStatusError" etc. */
void fmu_log(Instance *inst, Status status, const char *category, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;
#define fmu_log_error(inst, ...) fmu_log((inst), ST_ERROR, "logStatusError", __VA_ARGS__)
#define fmu_log_warning(inst, ...) fmu_log((inst), ST_WARNING, "logStatusWarning", __VA_ARGS__)

/* Accessors for model files. */
InstanceState *fmu_state(Instance *inst);
const InstanceState *fmu_cstate(const Instance *inst); /* read-only, e.g. in model_sample_period */
bool fmu_event_mode_used(const Instance *inst); /* FMI 3 eventModeUsed; false for FMI 2 */
/* The model asks the importer to end the simulation: FMI 3 reports terminateSimulation = true
 * from the fmi3DoStep / fmi3UpdateDiscreteStates during which it was called; FMI 2.0, whose
 * fmi2DoStep has no such flag, logs the request as a warning. */
void fmu_request_termination(Instance *inst);

/* ---- implemented by each model file -------------------------------------------------------- */

/* values[] already hold the start values (instantiate, reset); reset ModelData. */
void model_reset(Instance *inst);

/* Exit of Initialization Mode: check cross-field consistency (log and return ST_ERROR with a
 * message naming variable and value), derive model data from parameters, compute the outputs at
 * the start time. Must be idempotent: the layer also calls it when an output is read in
 * Initialization Mode (after parameters changed), and again at exit. */
Status model_initialize(Instance *inst);

/* A tunable parameter was set in Step or Event Mode (already range-checked): re-derive. */
Status model_parameters_changed(Instance *inst);

/* Extra, model-specific check of a value about to be set (generic checks already passed:
 * finite, within [min, max], settable in this mode). Return ST_ERROR and log to refuse. */
Status model_check_value(Instance *inst, int vr, double value);

/* Recompute outputs that depend directly on inputs (called lazily before a get of an output in
 * Step or Event Mode when outputs_dirty, i.e. an input or parameter was set since). A pending
 * sample is evaluated by the layer itself (model_sample_evaluate, right after this call), so a
 * clocked model need not do it here. */
Status model_update_outputs(Instance *inst);

/* Called by doStep(t, h) after the generic argument checks, before any work: refuse (log, return
 * ST_ERROR) a step the model will not take, e.g. one that needs more integrator steps than
 * allowed. A refusal leaves the instance as it was (not in Error mode). */
Status model_check_step(Instance *inst, double t, double h);

/* Advance the continuous part over [t, t + h] with inputs held (ZOH); set outputs at t + h. */
Status model_do_step(Instance *inst, double t, double h);

#if MODEL_HAS_CLOCK
/* Sample period T_s [s] of the input clock (from a parameter; the clock's intervalDecimal). */
double model_sample_period(const Instance *inst);
/* Evaluate the clocked outputs for the tick at s.time from the current inputs and the discrete
 * state. May run more than once per tick (inputs re-set); must not advance the discrete state. */
Status model_sample_evaluate(Instance *inst);
/* Commit the tick: advance the discrete state. Called exactly once per tick, after evaluate. */
Status model_sample_commit(Instance *inst);
#endif

/* ---- FMU state serialization (fmu_state.c) --------------------------------------------------
 * A serialized state holds only what varies: the layer's time, start time, tick and clock flag,
 * every variable's value, and the ModelData fields listed by the model in MODEL_STATE_FIELDS
 * (its continuous and discrete state, integrator memory). Everything else in ModelData is
 * derived and must be re-derived by model_state_restored. */
typedef enum { SF_F64 = 0, SF_BOOL, SF_INT32 } StateFieldType;

typedef struct {
    const char *name;    /* in messages; element k of an array is named <name><k+1> */
    StateFieldType type; /* double, bool or int member */
    size_t offset;       /* offsetof(ModelData, member) */
    int count;           /* array length, 1 for a scalar */
} StateField;

extern const StateField MODEL_STATE_FIELDS[];
extern const int MODEL_N_STATE_FIELDS;

/* A deserialized state in Step, Event or Terminated mode has been decoded into inst (every
 * variable checked against VAR_TABLE, every MODEL_STATE_FIELDS double finite, bools 0 or 1, the
 * tick consistent with time and T_s; the other ModelData members as after model_reset). Check
 * the cross-field consistency of the parameters and the model's state (log a message naming
 * the field and value and return ST_ERROR to refuse), and re-derive everything derived, with
 * the code model_initialize uses. inst is a scratch copy: on refusal it is discarded. */
Status model_state_restored(Instance *inst);

#endif /* ROBOTFMU_FMU_H */
