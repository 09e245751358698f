/*
 * controller_model.c -- the digital feedback-linearization controller (seed paper sections
 * III-V, Fig. 2) as a model file of the generic FMI layer (fmu_src/fmi/fmu.h).
 *
 * Per tick t_k = t_0 + k T_s, from the sampled measurement q(t_k):
 *   reference    q_d, q_d', q_d''   internal rest-to-rest quintic per joint (reference.c) or the
 *                                   external inputs q_ref_in, qd_ref_in, qdd_ref_in
 *                                   (reference_source = 0 / 1);
 *   velocity     q'^ = (q_k - q_{k-1}) / T_s   backward difference (velocity_source = 0), or the
 *                                   measured input qd (velocity_source = 1). At the first tick
 *                                   there is no q_{k-1}: q_{-1} := q_0, so q'^_0 = 0 (the arm
 *                                   is taken to start at rest);
 *   error        e_k = q_d - q;
 *   law = 0      feedback linearization, eq. (14)-(19) with the nominal model (the controller's
 *                own robot-description parameters, which may differ from the plant's):
 *                  w = C(z) e       (w_k = b0 e_k + b1 e_{k-1} - a1 w_{k-1}, compensator.c),
 *                  v = q_d'' + w    (the linearized system q'' = v, eq. 27),
 *                  u = D^(q) v + h^(q, q'^)      (one Newton-Euler pass: rb_inverse_dynamics;
 *                                                 h^ holds Coulomb friction, by the sign of
 *                                                 q'^, iff the nominal coulomb_friction is on),
 *                  V = diag(R / (G Km)) u        (eq. 15 inverted);
 *   law = 1      independent-joint PID baseline (D^, h^ unused: no model of the arm), per joint
 *                  u = pid_Kp e_k + pid_Ki I_k + pid_Kd (e_k - e_{k-1})/T_s   [N.m, link side]
 *                  I_k = I_{k-1} + T_s e_k (backward rectangle), derivative term 0 at k = 0,
 *                  V = diag(R / (G Km)) u (the nominal motor constants only).
 *                The gains are link-side torque gains [N.m/rad, N.m/(rad.s), N.m.s/rad], the
 *                same for every joint: voltage gains [V/rad] would need a per-joint sign, since
 *                G < 0 on PUMA joints 1 and 3 turns a positive voltage gain into positive
 *                feedback. No anti-windup (the textbook baseline); velocity_source is unused.
 *                These semantics equal robotfmu.sampled.DiscreteController (the monolithic
 *                reference the co-simulation is checked against);
 *   saturation   V clipped to [-V_max, V_max] (the nominal model's V_max);
 *   delay = 1    the output V at tick k is the saturated command of tick k-1 (0 V at the first
 *                tick): the paper's one-sample computation delay (Step 3). delay = 0: no delay.
 * Outputs e, q_ref, qd_ref, qdd_ref and v (= q_d'' + w; 0 under the PID law) are never delayed.
 *
 * Discrete state: q_{k-1}, e_{k-1}, w_{k-1}, V_{k-1}, I_{k-1}; all zero before the first tick
 * (the compensator starts at rest, as scipy's dlsim does).
 */
#include <math.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif
#include <stddef.h>
#include <string.h>

#include "fmu.h"
#include "compensator.h"
#include "reference.h"
#include "robot_dynamics.h"
#include "robot_fmu_params.h"

#define VAL(s, vr) ((s)->values[(vr)])

static bool in_family(int vr, int base) { return vr >= base && vr < base + N_JOINTS; }

static double clamp(double x, double lim)
{
    if (x > lim) return lim;
    if (x < -lim) return -lim;
    return x;
}

/* Check everything that involves more than one variable or a strict bound; derive ModelData. */
static Status derive(Instance *inst)
{
    InstanceState *s = fmu_state(inst);
    ModelData *md = &s->model;
    const double ts = VAL(s, VR_Ts);
    const int method = (int)VAL(s, VR_method);
    const double omega = VAL(s, VR_prewarp_omega);
    const double kp = VAL(s, VR_Kp), kd = VAL(s, VR_Kd);

    if (!(ts > 0.0) || !isfinite(ts)) {
        fmu_log_error(inst, "Ts = %g: the sample period must be > 0 s", ts);
        return ST_ERROR;
    }
    if (method < 0 || method >= PD_N_METHODS) {
        fmu_log_error(inst, "method = %d: must be " ITEMS_method, method);
        return ST_ERROR;
    }
    if (method == PD_PREWARP && !(omega > 0.0 && omega * ts < M_PI)) {
        fmu_log_error(inst, "prewarp_omega = %g with Ts = %g: prewarping needs "
                      "0 < prewarp_omega*Ts < pi (below the Nyquist frequency %g rad/s)",
                      omega, ts, M_PI / ts);
        return ST_ERROR;
    }
    if (method == PD_MATCHED && !(kd > 0.0 && kp > 0.0)) {
        fmu_log_error(inst, "Kp = %g, Kd = %g: the matched pole-zero method needs Kp > 0 and "
                      "Kd > 0 (C(s) = Kd s + Kp must have a finite zero off the origin)", kp, kd);
        return ST_ERROR;
    }
    PdCoefficients pd;
    if (pd_coefficients(kp, kd, ts, method, omega, &pd) != 0) {
        fmu_log_error(inst, "cannot discretize C(s) = %g s + %g at Ts = %g with method = %d",
                      kd, kp, ts, method);
        return ST_ERROR;
    }
    for (int j = 0; j < N_JOINTS; j++) {
        const double dur = VAL(s, VR_ref_duration(j));
        if (!(dur > 0.0)) {
            fmu_log_error(inst, "%s = %g: the reference duration must be > 0 s",
                          VAR_TABLE[VR_ref_duration(j)].name, dur);
            return ST_ERROR;
        }
        const double g = VAL(s, VR_G(j)), km = VAL(s, VR_Km(j)), r = VAL(s, VR_R(j));
        if (g == 0.0 || !(km > 0.0) || !(r > 0.0)) {
            fmu_log_error(inst, "nominal model joint %d: %s = %g, %s = %g, %s = %g: need G != 0, "
                          "Km > 0, R > 0 to convert torque to voltage", j + 1,
                          VAR_TABLE[VR_G(j)].name, g, VAR_TABLE[VR_Km(j)].name, km,
                          VAR_TABLE[VR_R(j)].name, r);
            return ST_ERROR;
        }
    }
    RobotParams nominal;
    char msg[256];
    memset(&nominal, 0, sizeof nominal); /* no uninitialised padding in ModelData */
    rb_params_from_values(&nominal, s->values);
    if (rb_params_check(&nominal, msg, sizeof msg) != 0) {
        fmu_log_error(inst, "nominal model: %s", msg);
        return ST_ERROR;
    }
    md->nominal = nominal;
    md->pd = pd;
    md->ts = ts;
    return ST_OK;
}

void model_reset(Instance *inst)
{
    ModelData *md = &fmu_state(inst)->model;
    memset(md, 0, sizeof *md);
}

Status model_initialize(Instance *inst)
{
    InstanceState *s = fmu_state(inst);
    ModelData *md = &s->model;
    const Status st = derive(inst);
    if (st != ST_OK) return st;
    md->have_prev = false;
    for (int j = 0; j < N_JOINTS; j++) {
        md->q_prev[j] = md->e_prev[j] = md->w_prev[j] = md->V_prev[j] = md->integral[j] = 0.0;
    }
    return ST_OK;
}

Status model_parameters_changed(Instance *inst) { return derive(inst); }

Status model_check_value(Instance *inst, int vr, double value)
{
    const char *name = VAR_TABLE[vr].name;
    if (vr == VR_Ts && !(value > 0.0)) {
        fmu_log_error(inst, "%s = %g: the sample period must be > 0 s", name, value);
        return ST_ERROR;
    }
    if ((vr == VR_Kp || vr == VR_Kd || vr == VR_pid_Kp || vr == VR_pid_Ki || vr == VR_pid_Kd)
        && value < 0.0) {
        fmu_log_error(inst, "%s = %g: a gain must be >= 0", name, value);
        return ST_ERROR;
    }
    if ((vr == VR_Kp || vr == VR_Kd) && (int)fmu_state(inst)->values[VR_method] == PD_MATCHED
        && !(value > 0.0)) {
        fmu_log_error(inst, "%s = %g: the matched pole-zero method (method = %d) needs Kp > 0 "
                      "and Kd > 0", name, value, (int)PD_MATCHED);
        return ST_ERROR;
    }
    if (vr == VR_prewarp_omega && !(value > 0.0)) {
        fmu_log_error(inst, "%s = %g: the prewarping frequency must be > 0 rad/s", name, value);
        return ST_ERROR;
    }
    if (vr == VR_prewarp_omega && (int)fmu_state(inst)->values[VR_method] == PD_PREWARP
        && !(value * fmu_state(inst)->values[VR_Ts] < M_PI)) {
        fmu_log_error(inst, "%s = %g with Ts = %g: prewarping needs prewarp_omega*Ts < pi", name,
                      value, fmu_state(inst)->values[VR_Ts]);
        return ST_ERROR;
    }
    if (vr == VR_method && (value < 0.0 || value >= PD_N_METHODS)) {
        fmu_log_error(inst, "%s = %g: must be " ITEMS_method, name, value);
        return ST_ERROR;
    }
    if (in_family(vr, VR_ref_duration(0)) && !(value > 0.0)) {
        fmu_log_error(inst, "%s = %g: the reference duration must be > 0 s", name, value);
        return ST_ERROR;
    }
    if (in_family(vr, VR_G(0)) && value == 0.0) {
        fmu_log_error(inst, "%s = %g: a gear ratio must not be zero", name, value);
        return ST_ERROR;
    }
    if ((in_family(vr, VR_Km(0)) || in_family(vr, VR_R(0))) && !(value > 0.0)) {
        fmu_log_error(inst, "%s = %g: must be > 0 (the controller divides by it)", name, value);
        return ST_ERROR;
    }
    return ST_OK;
}

/* Outputs change only at ticks (model_sample_evaluate, called by the generic layer for a
 * pending tick); between ticks they are held. */
Status model_update_outputs(Instance *inst)
{
    (void)inst;
    return ST_OK;
}

/* The controller has no continuous part: its outputs are held between ticks (ZOH). */
/* No limit of its own: the layer bounds the ticks per doStep. */
Status model_check_step(Instance *inst, double t, double h)
{
    (void)inst;
    (void)t;
    (void)h;
    return ST_OK;
}

Status model_do_step(Instance *inst, double t, double h)
{
    (void)inst;
    (void)t;
    (void)h;
    return ST_OK;
}

double model_sample_period(const Instance *inst)
{
    return fmu_cstate(inst)->values[VR_Ts];
}

Status model_sample_evaluate(Instance *inst)
{
    InstanceState *s = fmu_state(inst);
    ModelData *md = &s->model;
    const double ts = md->ts;
    /* the tick's exact time t_k = t_0 + k T_s from the integer tick count (not the importer's
     * accumulated communication time, which may differ in the last bits) */
    const double t = s->start_time + (double)s->tick * ts;
    const bool external_ref = VAL(s, VR_reference_source) != 0.0;
    const bool measured_velocity = VAL(s, VR_velocity_source) != 0.0;
    const bool pid = VAL(s, VR_law) != 0.0;
    const bool delayed = VAL(s, VR_delay) != 0.0;
    double q[N_JOINTS], qdh[N_JOINTS], v[N_JOINTS], u[N_JOINTS];
    double qr[N_JOINTS], qdr[N_JOINTS], qddr[N_JOINTS];

    for (int j = 0; j < N_JOINTS; j++) {
        if (external_ref) {
            qr[j] = VAL(s, VR_q_ref_in(j));
            qdr[j] = VAL(s, VR_qd_ref_in(j));
            qddr[j] = VAL(s, VR_qdd_ref_in(j));
        } else {
            quintic_reference(t, VAL(s, VR_ref_start(j)), VAL(s, VR_ref_goal(j)),
                              VAL(s, VR_ref_t0(j)), VAL(s, VR_ref_duration(j)), &qr[j], &qdr[j],
                              &qddr[j]);
        }
        q[j] = VAL(s, VR_q(j));
        if (measured_velocity)
            qdh[j] = VAL(s, VR_qd(j));
        else if (md->have_prev)
            qdh[j] = (q[j] - md->q_prev[j]) / ts;
        else
            qdh[j] = 0.0; /* first tick: q_{-1} := q_0 */
        const double e = qr[j] - q[j];
        md->q_now[j] = q[j];
        md->e_now[j] = e;
        if (pid) {
            md->w_now[j] = 0.0;
            v[j] = 0.0;
        } else {
            const double w = md->pd.b0 * e + md->pd.b1 * md->e_prev[j] - md->pd.a1 * md->w_prev[j];
            md->w_now[j] = w;
            v[j] = qddr[j] + w;
        }
    }

    if (pid) {
        const double kp = VAL(s, VR_pid_Kp), ki = VAL(s, VR_pid_Ki), kd = VAL(s, VR_pid_Kd);
        for (int j = 0; j < N_JOINTS; j++) {
            const double e = md->e_now[j];
            const double de = md->have_prev ? (e - md->e_prev[j]) / ts : 0.0;
            const double integral = md->integral[j] + e * ts;
            md->integral_now[j] = integral;
            u[j] = kp * e + ki * integral + kd * de; /* link-side torque [N.m] */
        }
        for (int j = 0; j < N_JOINTS; j++)
            u[j] = u[j] * VAL(s, VR_R(j)) / (VAL(s, VR_G(j)) * VAL(s, VR_Km(j)));
    } else {
        rb_inverse_dynamics(&md->nominal, q, qdh, v, u, &md->work); /* u = D^ v + h^ */
        for (int j = 0; j < N_JOINTS; j++) {
            md->integral_now[j] = md->integral[j];
            u[j] = u[j] * VAL(s, VR_R(j)) / (VAL(s, VR_G(j)) * VAL(s, VR_Km(j))); /* eq. (15) */
        }
    }

    for (int j = 0; j < N_JOINTS; j++) {
        if (!isfinite(u[j])) {
            fmu_log_error(inst, "t = %.17g: the voltage command for %s is %g (q%d = %g): the "
                          "nominal model or the inputs are out of range", t,
                          VAR_TABLE[VR_V(j)].name, u[j], j + 1, q[j]);
            return ST_ERROR;
        }
        md->V_cmd[j] = clamp(u[j], VAL(s, VR_V_max(j)));
        VAL(s, VR_V(j)) = delayed ? (md->have_prev ? md->V_prev[j] : 0.0) : md->V_cmd[j];
        VAL(s, VR_e(j)) = md->e_now[j];
        VAL(s, VR_q_ref(j)) = qr[j];
        VAL(s, VR_qd_ref(j)) = qdr[j];
        VAL(s, VR_qdd_ref(j)) = qddr[j];
        VAL(s, VR_v(j)) = v[j];
    }
    return ST_OK;
}

Status model_sample_commit(Instance *inst)
{
    ModelData *md = &fmu_state(inst)->model;
    for (int j = 0; j < N_JOINTS; j++) {
        md->q_prev[j] = md->q_now[j];
        md->e_prev[j] = md->e_now[j];
        md->w_prev[j] = md->w_now[j];
        md->V_prev[j] = md->V_cmd[j];
        md->integral[j] = md->integral_now[j];
    }
    md->have_prev = true;
    return ST_OK;
}

/* What of ModelData a serialized state holds: the discrete state. The derived data (nominal,
 * pd, ts) is re-derived; the results of the last evaluation are recomputed (the layer marks the
 * pending tick as not evaluated), the work arrays are scratch. */
const StateField MODEL_STATE_FIELDS[] = {
    {"have_prev", SF_BOOL, offsetof(ModelData, have_prev), 1},
    {"q_prev", SF_F64, offsetof(ModelData, q_prev), N_JOINTS},
    {"e_prev", SF_F64, offsetof(ModelData, e_prev), N_JOINTS},
    {"w_prev", SF_F64, offsetof(ModelData, w_prev), N_JOINTS},
    {"V_prev", SF_F64, offsetof(ModelData, V_prev), N_JOINTS},
    {"integral", SF_F64, offsetof(ModelData, integral), N_JOINTS},
};
const int MODEL_N_STATE_FIELDS = (int)(sizeof MODEL_STATE_FIELDS / sizeof MODEL_STATE_FIELDS[0]);

Status model_state_restored(Instance *inst)
{
    const InstanceState *s = fmu_cstate(inst);
    const Status st = derive(inst); /* Ts, method, prewarp, gains, nominal model */
    if (st != ST_OK) return st;
    if (s->model.have_prev && s->tick < 1) {
        fmu_log_error(inst, "have_prev = 1 (a tick was committed) with tick = %lld",
                      (long long)s->tick);
        return ST_ERROR;
    }
    return ST_OK;
}
