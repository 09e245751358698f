/*
 * plant_model.c -- the PUMA 560 (any serial revolute chain) with geared PM DC motors as a model
 * file of the generic FMI layer (fmu_src/fmi/fmu.h): the seed paper's eq. (1), (2), (13)-(15).
 *
 *   state        x = [q, q'] (rad, rad/s), from q_start{j}, qd_start{j} at initialization;
 *   input        V{j} [V], held over each communication step (zero-order hold), clipped at the
 *                amplifier to [-V_max{j}, V_max{j}];
 *   dynamics     D(q) q'' + h(q, q') = u,  u = diag(G Km / R) V   (eq. (14)-(15), robot_dynamics.c)
 *                integrated by DOPRI5 (dopri5.c) with rtol, atol and h_max, exactly to the end of
 *                every communication step; the step size is kept across steps (in ModelData);
 *   outputs      q{j}, qd{j};  motor current i{j} = (V - Kb G q') / R;  load torque
 *                tau{j} = G Km i - G^2 (Jm q'' + Bm q') [- f] (eq. (1) at the link);
 *                q_enc{j} = round(G q N / 2 pi) 2 pi / (G N), N = enc_counts counts per motor
 *                revolution (N = 0: q_enc = q).  i and tau depend directly on V (and q'' on
 *                the current input): they are recomputed whenever an input is set.
 *   friction     coulomb_friction = true: motor-side Tc_pos / Tc_neg for positive / negative
 *                motor velocity G q' (times G at the link, as robotfmu.dynamics), and sticking:
 *                a joint with |q'| < v_stick is held by whatever friction within G [Tc-, Tc+]
 *                keeps q'' = 0 (rb_forward_dynamics_stick); f is the friction acting.
 *   per step     the forward dynamics f(x, u) is evaluated once per (x, u): the outputs after
 *                doStep take q'' (and f) from the integrator's last stage at the end point
 *                (first-same-as-last), and the outputs recomputed after an input is set hand
 *                their f(x, u) to the integrator as the first stage of the next doStep. The
 *                same function of the same arguments, so the same bits as evaluating it anew
 *                (built with -DPLANT_REEVALUATE_DYNAMICS=1 the plant does evaluate it anew:
 *                tests/test_plant_fmu.py compares both builds bit for bit).
 */
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "dopri5.h"
#include "fmu.h"
#include "robot_dynamics.h"
#include "robot_fmu_params.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

#if N_JOINTS > RB_MAX_JOINTS || 2 * N_JOINTS > DP5_MAX_DIM
#error "too many joints for RB_MAX_JOINTS / DP5_MAX_DIM"
#endif

/* Coulomb friction's stick band |qd| < v_stick = max(100 atol, 1e-9 rad/s): see
 * rb_forward_dynamics_stick.  Well above what the integrator resolves at the tolerance atol, so
 * a joint coming to rest lands in the band instead of chattering across zero velocity. */
#define PLANT_STICK_FACTOR 100.0
#define PLANT_STICK_MIN 1e-9

#ifndef PLANT_REEVALUATE_DYNAMICS
#define PLANT_REEVALUATE_DYNAMICS 0
#endif

#define VAL(s, vr) ((s)->values[(vr)])
#define NAME(vr) (VAR_TABLE[(vr)].name)

static bool in_family(int vr, int base) { return vr >= base && vr < base + N_JOINTS; }

/* q'' at x = [q, q'] with u held in the model data, and the friction f acting.  At the x of the
 * last evaluation without Coulomb friction only u can be new (the outputs after an input change
 * at the end of a communication step): D's factor and h from that evaluation are reused, the
 * same numbers. */
static int plant_dynamics(ModelData *md, const double *x, double *qdd, double *f)
{
    if (md->dyn_valid && memcmp(x, md->x_dyn, 2 * N_JOINTS * sizeof(double)) == 0) {
        rb_forward_dynamics_resolve(&md->p, md->u, qdd, &md->work);
        memset(f, 0, N_JOINTS * sizeof(double));
        return 0;
    }
    int rc = rb_forward_dynamics_stick(&md->p, x, x + N_JOINTS, md->u, md->v_stick, qdd, f,
                                       &md->work);
    md->dyn_valid = rc == 0 && !md->p.coulomb_friction;
    if (md->dyn_valid) memcpy(md->x_dyn, x, 2 * N_JOINTS * sizeof(double));
    return rc;
}

/* x' = [q', D^-1 (u - h)] */
static int plant_rhs(double t, const double *x, double *dx, void *ctx)
{
    ModelData *md = (ModelData *)ctx;
    (void)t;
    memcpy(dx, x + N_JOINTS, N_JOINTS * sizeof(double));
    int rc = plant_dynamics(md, x, dx + N_JOINTS, md->f_rhs);
    if (rc) md->rhs_fail = rc;
    return rc;
}

/* amplifier: V_applied = clip(V, -V_max, V_max); u = diag(G Km / R) V_applied */
static void hold_inputs(InstanceState *s)
{
    ModelData *md = &s->model;
    for (int j = 0; j < N_JOINTS; j++) {
        double v = VAL(s, VR_V(j)), lim = md->p.V_max[j];
        md->V_applied[j] = v > lim ? lim : (v < -lim ? -lim : v);
    }
    rb_input_torque(&md->p, md->V_applied, md->u);
}

static double encoder(double q, double G, int counts)
{
    if (counts == 0) return q;
    const double per_rad = G * (double)counts / (2.0 * M_PI); /* counts per link radian */
    return round(q * per_rad) / per_rad;
}

/* outputs at the current time from x, the held inputs, q'' = md->qdd and the friction f */
static Status set_outputs(Instance *inst, const double *f)
{
    InstanceState *s = fmu_state(inst);
    ModelData *md = &s->model;
    const double *q = md->x, *qd = md->x + N_JOINTS;
    rb_motor_current(&md->p, md->V_applied, qd, md->i);
    for (int j = 0; j < N_JOINTS; j++) {
        /* eq. (1) at the link, minus the Coulomb friction actually acting (0 when off) */
        const double G = md->p.G[j];
        const double tau = G * md->p.Km[j] * md->i[j]
                           - G * G * (md->p.Jm[j] * md->qdd[j] + md->p.Bm[j] * qd[j]) - f[j];
        VAL(s, VR_q(j)) = q[j];
        VAL(s, VR_qd(j)) = qd[j];
        VAL(s, VR_i(j)) = md->i[j];
        VAL(s, VR_tau(j)) = tau;
        VAL(s, VR_q_enc(j)) = encoder(q[j], md->p.G[j], md->enc_counts);
    }
    /* an output that is not finite is an error, never a NaN with status OK */
    for (int j = 0; j < N_JOINTS; j++) {
        const int vrs[6] = {VR_q(j), VR_qd(j), VR_i(j), VR_tau(j), VR_q_enc(j), -1};
        for (int k = 0; k < 5; k++) {
            if (!isfinite(VAL(s, vrs[k]))) {
                fmu_log_error(inst, "t = %.17g: output %s = %g is not finite (q%d = %.17g, qd%d "
                              "= %.17g, q''%d = %g)", s->time, NAME(vrs[k]), VAL(s, vrs[k]),
                              j + 1, q[j], j + 1, qd[j], j + 1, md->qdd[j]);
                return ST_ERROR;
            }
        }
    }
    return ST_OK;
}

static bool all_finite(const double *v, int n)
{
    for (int j = 0; j < n; j++)
        if (!isfinite(v[j])) return false;
    return true;
}

/* outputs at the current time from x and the current inputs */
static Status compute_outputs(Instance *inst)
{
    InstanceState *s = fmu_state(inst);
    ModelData *md = &s->model;
    const double *q = md->x, *qd = md->x + N_JOINTS;
    double f[RB_MAX_JOINTS];
    hold_inputs(s);
    int rc = plant_dynamics(md, md->x, md->qdd, f);
    if (rc) {
        fmu_log_error(inst, "t = %.17g: mass matrix D(q) not positive definite at joint %d "
                      "(q%d = %g): cannot compute the outputs", s->time, rc, rc, q[rc - 1]);
        return ST_ERROR;
    }
    if (!PLANT_REEVALUATE_DYNAMICS && all_finite(md->qdd, N_JOINTS)) {
        /* f(x, u) = [q', q''] is the first stage of the next integration at this x and u */
        double *k0 = md->ode_work.k[0];
        memcpy(k0, qd, N_JOINTS * sizeof(double));
        memcpy(k0 + N_JOINTS, md->qdd, N_JOINTS * sizeof(double));
        memcpy(md->u_fsal, md->u, sizeof md->u);
        md->ode.fsal_valid = 1;
    }
    return set_outputs(inst, f);
}

/* Parameters -> model data, with the checks that need more than a per-variable range. */
static Status derive(Instance *inst)
{
    InstanceState *s = fmu_state(inst);
    ModelData *md = &s->model;
    char msg[320];
    RobotParams p;
    memset(&p, 0, sizeof p); /* no uninitialised padding in ModelData */
    rb_params_from_values(&p, s->values);
    if (rb_params_check(&p, msg, sizeof msg) != 0) {
        fmu_log_error(inst, "%s", msg);
        return ST_ERROR;
    }
    const int tol_vr[3] = {VR_rtol, VR_atol, VR_h_max};
    for (int k = 0; k < 3; k++) {
        double v = VAL(s, tol_vr[k]);
        if (!(v > 0.0) || !isfinite(v)) {
            fmu_log_error(inst, "%s = %g: integrator %s must be finite and > 0", NAME(tol_vr[k]), v,
                          k == 2 ? "maximum step [s]" : "tolerance");
            return ST_ERROR;
        }
    }
    if (VAL(s, VR_rtol) < 1e-14) {
        fmu_log_error(inst, "rtol = %g: below 1e-14 the integrator cannot meet it in double "
                      "precision", VAL(s, VR_rtol));
        return ST_ERROR;
    }
    double enc = VAL(s, VR_enc_counts);
    if (!(enc >= 0.0) || enc != floor(enc) || enc > 2147483647.0) {
        fmu_log_error(inst, "enc_counts = %g: must be a whole number of counts per motor "
                      "revolution >= 0 (0 = ideal encoder)", enc);
        return ST_ERROR;
    }
    md->p = p;
    md->dyn_valid = 0; /* new parameters */
    md->ode_opt.rtol = VAL(s, VR_rtol);
    md->ode_opt.atol = VAL(s, VR_atol);
    md->ode_opt.h_max = VAL(s, VR_h_max);
    md->ode_opt.max_steps = (long)VAL(s, VR_max_steps); /* Int32 >= 1 (VAR_TABLE range) */
    md->enc_counts = (int)enc;
    md->v_stick = fmax(PLANT_STICK_FACTOR * md->ode_opt.atol, PLANT_STICK_MIN);
    return ST_OK;
}

static Status check_mass_matrix(Instance *inst, const double *q, const char *where)
{
    ModelData *md = &fmu_state(inst)->model;
    md->dyn_valid = 0; /* work is used here */
    rb_mass_matrix(&md->p, q, md->D, &md->work);
    int rc = rb_ldlt(md->D, N_JOINTS);
    if (rc) {
        int j = rc - 1;
        fmu_log_error(inst, "mass matrix D(q) at %s is not positive definite (pivot of joint "
                      "%d): check %s = %g, %s = %g, %s = %g, %s = %g (link and motor inertia)",
                      where, rc, NAME(VR_m(j)), md->p.m[j], NAME(VR_Izz(j)), md->p.I[j][2],
                      NAME(VR_Jm(j)), md->p.Jm[j], NAME(VR_G(j)), md->p.G[j]);
        return ST_ERROR;
    }
    return ST_OK;
}

void model_reset(Instance *inst)
{
    ModelData *md = &fmu_state(inst)->model;
    memset(md, 0, sizeof *md);
    dp5_reset(&md->ode);
}

Status model_initialize(Instance *inst)
{
    InstanceState *s = fmu_state(inst);
    ModelData *md = &s->model;
    Status st = derive(inst);
    if (st != ST_OK) return st;
    for (int j = 0; j < N_JOINTS; j++) {
        md->x[j] = VAL(s, VR_q_start(j));
        md->x[N_JOINTS + j] = VAL(s, VR_qd_start(j));
    }
    st = check_mass_matrix(inst, md->x, "q_start");
    if (st != ST_OK) return st;
    dp5_reset(&md->ode);
    md->rhs_fail = 0;
    st = compute_outputs(inst);
    if (st != ST_OK) {
        int jmax = 0;
        for (int j = 1; j < N_JOINTS; j++)
            if (fabs(VAL(s, VR_qd_start(j))) > fabs(VAL(s, VR_qd_start(jmax)))) jmax = j;
        fmu_log_error(inst, "initial state q_start, qd_start gives outputs that are not finite "
                      "(largest initial velocity %s = %.17g rad/s)", NAME(VR_qd_start(jmax)),
                      VAL(s, VR_qd_start(jmax)));
    }
    return st;
}

Status model_parameters_changed(Instance *inst)
{
    fmu_state(inst)->model.ode.fsal_valid = 0; /* the right-hand side may have changed */
    Status st = derive(inst);
    if (st != ST_OK) return st;
    st = check_mass_matrix(inst, fmu_state(inst)->model.x, "the current q");
    if (st != ST_OK) return st;
    return compute_outputs(inst);
}

Status model_check_value(Instance *inst, int vr, double value)
{
    const char *rule = NULL;
    if (in_family(vr, VR_R(0)) && !(value > 0.0))
        rule = "an armature resistance must be > 0 Ohm";
    else if (in_family(vr, VR_Km(0)) && !(value > 0.0))
        rule = "a torque constant must be > 0 N.m/A";
    else if (in_family(vr, VR_G(0)) && value == 0.0)
        rule = "a gear ratio must not be zero";
    else if (in_family(vr, VR_V_max(0)) && !(value > 0.0))
        rule = "a voltage limit must be > 0 V";
    else if ((in_family(vr, VR_m(0)) || in_family(vr, VR_Jm(0)) || in_family(vr, VR_Bm(0))
              || in_family(vr, VR_Kb(0)) || in_family(vr, VR_Tc_pos(0)))
             && value < 0.0)
        rule = "must be >= 0";
    else if (in_family(vr, VR_Tc_neg(0)) && value > 0.0)
        rule = "must be <= 0 (friction torque for negative motor velocity)";
    else if ((vr == VR_rtol || vr == VR_atol || vr == VR_h_max) && !(value > 0.0))
        rule = vr == VR_h_max ? "the maximum integrator step must be > 0 s"
                              : "an integrator tolerance must be > 0";
    else if (vr == VR_enc_counts && value < 0.0)
        rule = "counts per motor revolution must be >= 0 (0 = ideal encoder)";
    if (rule) {
        fmu_log_error(inst, "%s = %g: %s", NAME(vr), value, rule);
        return ST_ERROR;
    }
    return ST_OK;
}

Status model_update_outputs(Instance *inst) { return compute_outputs(inst); }

/* What of ModelData a serialized state holds: the continuous state and the integrator's
 * step-size memory. The derived data (p, ode_opt, enc_counts, v_stick), the held input (from the
 * V inputs), the FSAL stage (recomputed: bit-identical) and the scratch are re-derived. */
const StateField MODEL_STATE_FIELDS[] = {
    {"x", SF_F64, offsetof(ModelData, x), 2 * N_JOINTS},
    {"h", SF_F64, offsetof(ModelData, ode.h), 1},
    {"err_old", SF_F64, offsetof(ModelData, ode.err_old), 1},
    {"h_last", SF_F64, offsetof(ModelData, ode.h_last), 1},
};
const int MODEL_N_STATE_FIELDS = (int)(sizeof MODEL_STATE_FIELDS / sizeof MODEL_STATE_FIELDS[0]);

Status model_state_restored(Instance *inst)
{
    InstanceState *s = fmu_state(inst);
    ModelData *md = &s->model;
    Status st = derive(inst); /* the parameters' cross-field checks, derived data */
    if (st != ST_OK) return st;
    const double h = md->ode.h, floor_h = dp5_step_floor(s->time);
    if (!(h == 0.0 || (h >= floor_h && h <= 1e300))) {
        fmu_log_error(inst, "integrator step size h = %.17g s: must be 0 (choose automatically) "
                      "or at least %g s (the resolution of t = %.17g)", h, floor_h, s->time);
        return ST_ERROR;
    }
    if (!(md->ode.err_old >= 1e-4 && md->ode.err_old <= 1.0)) {
        fmu_log_error(inst, "integrator memory err_old = %.17g: must lie in [1e-4, 1]",
                      md->ode.err_old);
        return ST_ERROR;
    }
    if (!(md->ode.h_last >= 0.0)) {
        fmu_log_error(inst, "integrator diagnostic h_last = %.17g: must be >= 0", md->ode.h_last);
        return ST_ERROR;
    }
    md->ode.fsal_valid = 0; /* the first stage is recomputed (the same bits) */
    st = check_mass_matrix(inst, md->x, "the restored q");
    if (st != ST_OK) return st;
    /* the outputs are derived from x and the inputs (Terminated mode serves them as stored) */
    return s->mode == MODE_TERMINATED ? ST_OK : compute_outputs(inst);
}

/* Bounded work: refuse at once a step that needs more than max_steps steps of h_max. */
Status model_check_step(Instance *inst, double t, double h)
{
    const ModelData *md = &fmu_cstate(inst)->model;
    const double need = ceil(h / md->ode_opt.h_max);
    if (need > (double)md->ode_opt.max_steps) {
        fmu_log_error(inst, "doStep [%.17g, %.17g]: h = %.17g s needs at least %.0f internal "
                      "steps of h_max = %g s, more than max_steps = %ld: take shorter "
                      "communication steps, or raise h_max or max_steps", t, t + h, h, need,
                      md->ode_opt.h_max, md->ode_opt.max_steps);
        return ST_ERROR;
    }
    return ST_OK;
}

Status model_do_step(Instance *inst, double t, double h)
{
    InstanceState *s = fmu_state(inst);
    ModelData *md = &s->model;
    double t_reached = t;
    hold_inputs(s);
    md->rhs_fail = 0;
    /* first-same-as-last across communication steps when the held input did not change (the
     * right-hand side is autonomous and x only changes by integration) */
    if (memcmp(md->u, md->u_fsal, sizeof md->u) != 0) md->ode.fsal_valid = 0;
    Dp5Status rc = dp5_integrate(plant_rhs, md, 2 * N_JOINTS, t, t + h, md->x, &md->ode_opt,
                                 &md->ode, &md->ode_work, &t_reached);
    if (rc != DP5_OK) {
        if (rc == DP5_ERR_RHS && md->rhs_fail) {
            int j = md->rhs_fail - 1;
            fmu_log_error(inst, "doStep [%.17g, %.17g]: integration failed at t = %.17g: mass "
                          "matrix D(q) not positive definite at joint %d (q%d = %g)", t, t + h,
                          t_reached, j + 1, j + 1, md->x[j]);
        } else {
            fmu_log_error(inst, "doStep [%.17g, %.17g]: integration failed at t = %.17g: %s "
                          "(rtol = %g, atol = %g, h_max = %g, last step size %g s, max_steps = %ld)%s",
                          t, t + h, t_reached, dp5_status_string(rc), md->ode_opt.rtol,
                          md->ode_opt.atol, md->ode_opt.h_max, md->ode.h_last,
                          md->ode_opt.max_steps,
                          md->p.coulomb_friction
                              ? "; coulomb_friction = true (stick-slip: try a smaller atol "
                                "or coulomb_friction = false)"
                              : "");
        }
        return ST_ERROR;
    }
    memcpy(md->u_fsal, md->u, sizeof md->u);
    if (PLANT_REEVALUATE_DYNAMICS) return compute_outputs(inst);
    /* the integrator's last stage is f at the end point: q'' from it, f from that evaluation */
    memcpy(md->qdd, md->ode_work.k[0] + N_JOINTS, N_JOINTS * sizeof(double));
    return set_outputs(inst, md->f_rhs);
}
