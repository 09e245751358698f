/* Clocked test model: at every tick k, y_k = u_k + acc_k and acc_{k+1} = acc_k + u_k (so y is
 * the running sum including the current input), ticks counts commits, t_last is the time of the
 * last commit; between ticks x integrates the held input exactly: x(t+h) = x(t) + u h.
 * It asks to end the simulation (fmu_request_termination) when a committed tick has
 * y >= y_stop, or a step ends with x >= x_stop. */
#include <stddef.h>

#include "fmu.h"

void model_reset(Instance *inst) {
    ModelData *md = &fmu_state(inst)->model;
    md->acc = 0.0;
    md->x = 0.0;
    md->evaluations = 0;
}

Status model_initialize(Instance *inst) {
    InstanceState *s = fmu_state(inst);
    s->model.acc = 0.0;
    s->model.x = s->values[VR_x_start];
    s->values[VR_x] = s->model.x;
    s->values[VR_ticks] = 0.0;
    s->values[VR_t_last] = -1.0;
    return ST_OK;
}

Status model_parameters_changed(Instance *inst) {
    (void)inst;
    return ST_OK;
}

Status model_check_value(Instance *inst, int vr, double value) {
    if (vr == VR_u && value == 13.0) {
        fmu_log_error(inst, "u = %g: unlucky input refused by the model", value);
        return ST_ERROR;
    }
    return ST_OK;
}

Status model_update_outputs(Instance *inst) {
    (void)inst;
    return ST_OK;
}

Status model_check_step(Instance *inst, double t, double h) {
    (void)inst;
    (void)t;
    (void)h;
    return ST_OK;
}

Status model_do_step(Instance *inst, double t, double h) {
    InstanceState *s = fmu_state(inst);
    if (s->values[VR_u] == 99.0) {
        fmu_log_error(inst, "u = 99: the test model fails its step at t = %g", t);
        return ST_ERROR;
    }
    s->model.x += s->values[VR_u] * h;
    s->values[VR_x] = s->model.x;
    if (s->model.x >= s->values[VR_x_stop]) fmu_request_termination(inst);
    return ST_OK;
}

double model_sample_period(const Instance *inst) {
    return fmu_cstate(inst)->values[VR_T_s];
}

Status model_sample_evaluate(Instance *inst) {
    InstanceState *s = fmu_state(inst);
    s->values[VR_y] = s->values[VR_u] + s->model.acc;
    s->model.evaluations += 1;
    return ST_OK;
}

Status model_sample_commit(Instance *inst) {
    InstanceState *s = fmu_state(inst);
    s->model.acc += s->values[VR_u];
    s->values[VR_ticks] += 1.0;
    s->values[VR_t_last] = s->time;
    if (s->values[VR_y] >= s->values[VR_y_stop]) fmu_request_termination(inst);
    return ST_OK;
}

/* serialized state: the discrete and the continuous state (evaluations is a diagnostic) */
const StateField MODEL_STATE_FIELDS[] = {
    {"acc", SF_F64, offsetof(ModelData, acc), 1},
    {"x", SF_F64, offsetof(ModelData, x), 1},
    {"evaluations", SF_INT32, offsetof(ModelData, evaluations), 1},
};
const int MODEL_N_STATE_FIELDS = 3;

Status model_state_restored(Instance *inst) {
    if (fmu_cstate(inst)->model.evaluations < 0) {
        fmu_log_error(inst, "evaluations = %d: must be >= 0", fmu_cstate(inst)->model.evaluations);
        return ST_ERROR;
    }
    return ST_OK;
}
