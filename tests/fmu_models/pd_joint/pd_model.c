/* Independent-joint PD regulator, the swapped-controller test model: at every tick, per joint,
 * e = q_goal - q and V = clip(volt_per_torque (Kp e - Kd qd), -V_max, V_max); outputs are held
 * between ticks (they change only in model_sample_evaluate). */
#include "fmu.h"

#include <math.h>
#include <stddef.h>

void model_reset(Instance *inst) { fmu_state(inst)->model.evaluations = 0; }

static void hold_zero(InstanceState *s) {
    for (int j = 0; j < N_JOINTS; ++j) {
        s->values[VR_V(j)] = 0.0;
        s->values[VR_e(j)] = s->values[VR_q_goal(j)] - s->values[VR_q(j)];
    }
}

Status model_initialize(Instance *inst) {
    InstanceState *s = fmu_state(inst);
    for (int j = 0; j < N_JOINTS; ++j) {
        if (!isfinite(s->values[VR_volt_per_torque(j)])) {
            fmu_log_error(inst, "volt_per_torque%d = %g: must be finite", j + 1,
                          s->values[VR_volt_per_torque(j)]);
            return ST_ERROR;
        }
    }
    s->values[VR_ticks] = 0.0;
    hold_zero(s);
    return ST_OK;
}

Status model_parameters_changed(Instance *inst) {
    (void)inst;
    return ST_OK;
}

Status model_check_value(Instance *inst, int vr, double value) {
    (void)inst;
    (void)vr;
    (void)value;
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
    (void)inst;
    (void)t;
    (void)h;
    return ST_OK;
}

double model_sample_period(const Instance *inst) { return fmu_cstate(inst)->values[VR_Ts]; }

Status model_sample_evaluate(Instance *inst) {
    InstanceState *s = fmu_state(inst);
    const double kp = s->values[VR_Kp], kd = s->values[VR_Kd];
    for (int j = 0; j < N_JOINTS; ++j) {
        const double e = s->values[VR_q_goal(j)] - s->values[VR_q(j)];
        const double vmax = s->values[VR_V_max(j)];
        double v = s->values[VR_volt_per_torque(j)] * (kp * e - kd * s->values[VR_qd(j)]);
        v = v > vmax ? vmax : (v < -vmax ? -vmax : v);
        s->values[VR_V(j)] = v;
        s->values[VR_e(j)] = e;
    }
    s->model.evaluations += 1;
    return ST_OK;
}

Status model_sample_commit(Instance *inst) {
    fmu_state(inst)->values[VR_ticks] += 1.0;
    return ST_OK;
}

/* serialized state: no private state but a diagnostic counter */
const StateField MODEL_STATE_FIELDS[] = {
    {"evaluations", SF_INT32, offsetof(ModelData, evaluations), 1},
};
const int MODEL_N_STATE_FIELDS = 1;

Status model_state_restored(Instance *inst) {
    (void)inst;
    return ST_OK;
}
