/*
 * robot_dynamics.h -- rigid-body dynamics of a serial revolute chain driven by geared
 * permanent-magnet DC motors (the seed paper's eq. (1), (2), (13)-(15)).
 *
 *   D(q) q'' + h(q, q') = u,                                                  eq. (14)
 *   D(q)     = A(q) + diag(G^2 Jm)                                             eq. (15)
 *   h(q, q') = C(q, q') q' + g(q) + diag(G^2 (Bm + Km Kb / R)) q' [+ G Tc(G q')]
 *   u        = diag(G Km / R) V
 *
 * G is the motor:link gear ratio (theta_m = G q; the paper's r is 1/G).  One kinematic model for
 * every joint (robotfmu.joint_model): the frame of link j is the frame of link j-1 moved by a
 * fixed placement -- translation xyz_j, then rotation rpy_j (URDF roll-pitch-yaw,
 * Rz(yaw) Ry(pitch) Rx(roll)) -- and then rotated by q_j about the unit axis axis_j (a URDF
 * revolute joint; DH tables are converted into this form by the description loader).  Link
 * inertial data: mass m, centre of mass r in link frame j, inertia about the COM with axes
 * parallel to frame j.  Gravity is given in the base frame (e.g. [0, 0, -9.81]).
 *
 * The torques come from one recursive Newton-Euler pass (Luh-Walker-Paul, quantities in link
 * frames); the mass matrix A(q) from the composite-rigid-body algorithm (composite inertias
 * about the link origins, folded inwards; column j's joint wrench carried up the chain); the
 * forward dynamics solves D q'' = u - h by an in-place LDL^T (square-root-free Cholesky)
 * factorization.
 *
 * Coulomb friction (optional, RobotParams.coulomb_friction): motor-side torque Tc_pos for a
 * positive motor velocity G q' > 0, Tc_neg (a negative number) for G q' < 0, 0 at rest;
 * reflected to the link side multiplied by G.  Off by default: the default model is exactly
 * eq. (13).
 *
 * No allocation, no global state: every call works in the caller's RobotWork.  All matrices are
 * row-major n*n.  C99.
 */
#ifndef ROBOTFMU_ROBOT_DYNAMICS_H
#define ROBOTFMU_ROBOT_DYNAMICS_H

#include <stdbool.h>

#define RB_MAX_JOINTS 8

typedef struct {
    int n;            /* number of joints, 1..RB_MAX_JOINTS */
    bool coulomb_friction;
    double gravity[3]; /* gravitational acceleration in the base frame [m/s^2] */
    /* joint model: placement in the parent link frame, then rotation about the axis */
    double xyz[RB_MAX_JOINTS][3];  /* placement translation [m] */
    double rpy[RB_MAX_JOINTS][3];  /* placement rotation, roll-pitch-yaw [rad] */
    double axis[RB_MAX_JOINTS][3]; /* joint axis in the joint frame (nonzero; normalized) */
    /* derived by rb_params_prepare: placement rotation (row-major; columns = axes of the joint
     * frame in the parent frame) and the unit axis */
    double E[RB_MAX_JOINTS][9];
    double ax[RB_MAX_JOINTS][3];
    /* link inertial parameters */
    double m[RB_MAX_JOINTS];     /* [kg] */
    double r[RB_MAX_JOINTS][3];  /* centre of mass in link frame [m] */
    double I[RB_MAX_JOINTS][6];  /* about the COM: Ixx Iyy Izz Ixy Iyz Ixz [kg.m2] */
    /* drive train (motor side) */
    double G[RB_MAX_JOINTS];      /* gear ratio motor:link */
    double Jm[RB_MAX_JOINTS];     /* rotor inertia [kg.m2] */
    double Bm[RB_MAX_JOINTS];     /* viscous friction [N.m.s/rad] */
    double Tc_pos[RB_MAX_JOINTS]; /* Coulomb friction, positive motor velocity [N.m] (>= 0) */
    double Tc_neg[RB_MAX_JOINTS]; /* Coulomb friction, negative motor velocity [N.m] (<= 0) */
    /* electrical */
    double Km[RB_MAX_JOINTS];    /* torque constant [N.m/A] */
    double Kb[RB_MAX_JOINTS];    /* back-EMF constant [V.s/rad] */
    double R[RB_MAX_JOINTS];     /* armature resistance [Ohm] */
    double V_max[RB_MAX_JOINTS]; /* amplifier voltage limit [V] */
    /* derived by rb_params_derive (called by rb_params_prepare): the constants of every
     * dynamics call.  The dynamics run in link frames turned so that every joint axis is z:
     * frame j' = frame j B_j with B_j e_z = ax_j (B_j = 1 where ax_j = e_z already, as in a DH
     * chain), which leaves the joint-space results unchanged. */
    double Ez[RB_MAX_JOINTS][9];   /* placement rotation frame (j-1)' <- j' at q = 0 */
    double xyz_z[RB_MAX_JOINTS][3]; /* placement translation in frame (j-1)' */
    double r_z[RB_MAX_JOINTS][3];  /* centre of mass in frame j' */
    double I_z[RB_MAX_JOINTS][6];  /* inertia about the COM in frame j' (same order as I) */
    double Jo[RB_MAX_JOINTS][9];   /* inertia about the link origin in frame j' (row-major) */
    double mr[RB_MAX_JOINTS][3];   /* first moment m r_z */
    double Jr[RB_MAX_JOINTS];      /* reflected rotor inertia G^2 Jm */
    double damp[RB_MAX_JOINTS];    /* link-side viscous + electrical damping G^2 (Bm + Km Kb / R) */
} RobotParams;

/* Pre-sized workspace (pointer-free: it may live inside an FMU state snapshot). Its content
 * between calls carries no information. */
typedef struct {
    double Rot[RB_MAX_JOINTS][9]; /* rotation frame (j-1)' <- j' (columns: axes of j' in (j-1)') */
    double w[RB_MAX_JOINTS][3], wd[RB_MAX_JOINTS][3], vd[RB_MAX_JOINTS][3];
    double F[RB_MAX_JOINTS][3], N[RB_MAX_JOINTS][3];
    /* composite rigid bodies (links j..n) in frame j, about its origin */
    double Mc[RB_MAX_JOINTS];
    double hc[RB_MAX_JOINTS][3];   /* first moment sum m c */
    double Jc[RB_MAX_JOINTS][9];   /* rotational inertia about the origin (row-major) */
    double D[RB_MAX_JOINTS * RB_MAX_JOINTS];
    double h[RB_MAX_JOINTS];
    double e[RB_MAX_JOINTS];
    double col[RB_MAX_JOINTS];
    double qz[RB_MAX_JOINTS];
    /* stick-slip solver (rb_forward_dynamics_stick) */
    double Lsub[RB_MAX_JOINTS * RB_MAX_JOINTS];
    double r[RB_MAX_JOINTS];
    double f[RB_MAX_JOINTS];
    int idx[RB_MAX_JOINTS];
    int stuck[RB_MAX_JOINTS];
} RobotWork;

/* E and ax from rpy and axis, then rb_params_derive (call after setting every parameter).
 * Returns 0, or j+1 if the axis of joint j is zero or not finite (ax is then left as given, and
 * so are E and ax of the joints after it). */
int rb_params_prepare(RobotParams *p);

/* Derive Ez, xyz_z, r_z, I_z, Jo, mr, Jr, damp from E, ax and the other parameters (the rest of
 * rb_params_prepare, for a caller that sets E and ax itself).  Every dynamics call reads them:
 * call again after changing any parameter. */
void rb_params_derive(RobotParams *p);

/* Rigid-arm inverse dynamics with gravity (eq. (2)): tau = A(q) qdd + C(q, qd) qd + g(q).
 * No motor terms.  qd or qdd may be NULL (= zero). */
void rb_rne(const RobotParams *p, const double *q, const double *qd, const double *qdd,
            double *tau, RobotWork *w);

/* Motor-augmented inverse dynamics: u = D(q) qdd + h(q, qd) (eq. (14)) in one Newton-Euler pass. */
void rb_inverse_dynamics(const RobotParams *p, const double *q, const double *qd,
                         const double *qdd, double *u, RobotWork *w);

/* D(q) = A(q) + diag(G^2 Jm) (eq. (15)) by the composite-rigid-body algorithm, row-major n*n,
 * exactly symmetric. D may not alias w->D. */
void rb_mass_matrix(const RobotParams *p, const double *q, double *D, RobotWork *w);

/* h(q, qd) of eq. (15): C(q, qd) qd + g(q) + diag(G^2 (Bm + Km Kb / R)) qd [+ Coulomb]. */
void rb_bias(const RobotParams *p, const double *q, const double *qd, double *h, RobotWork *w);

/* Link-side motor friction and electrical damping alone (the part of h added to the rigid
 * arm's C qd + g): diag(G^2 (Bm + Km Kb / R)) qd [+ G Tc(G qd)]. */
void rb_motor_damping(const RobotParams *p, const double *qd, double *f);

/* Forward dynamics qdd = D(q)^-1 (u - h(q, qd)) (eq. (14)).  Returns 0 on success, j+1 if the
 * LDL^T factorization fails at pivot j (D not positive definite, or non-finite). */
int rb_forward_dynamics(const RobotParams *p, const double *q, const double *qd, const double *u,
                        double *qdd, RobotWork *w);

/* qdd = D(q)^-1 (u - h(q, qd)) for a new u at the q, qd of the last successful
 * rb_forward_dynamics call on w (or rb_forward_dynamics_stick without Coulomb friction): the
 * LDL^T factor and h it left in w, the same numbers as calling it again.  The caller keeps
 * track of which q, qd that was and that w was not used since. */
void rb_forward_dynamics_resolve(const RobotParams *p, const double *u, double *qdd,
                                 const RobotWork *w);

/* Forward dynamics with Coulomb friction and sticking (Karnopp's stick band, generalized to the
 * coupled chain), for RobotParams.coulomb_friction = true; identical to rb_forward_dynamics
 * otherwise.  A joint with |qd_j| < v_stick [rad/s] is tentatively stuck: q''_j = 0 and its
 * friction is whatever holds it, solved from the coupled equations D q'' = u - h0 - f
 * (h0 = h without Coulomb); if that exceeds the static limit G*[Tc-, Tc+] the joint breaks away
 * with the limit friction (largest violation first, repeated until consistent).  Outside the
 * band friction is G Tc(G qd) exactly as in rb_bias.  Without the band, a joint coming to rest
 * against a load below its friction switches sign at every integrator step (a sliding mode an
 * explicit integrator cannot resolve).  f_out (may be NULL): the link-side friction torque
 * applied [N.m].  Returns 0, or j+1 if an LDL^T factorization fails. */
int rb_forward_dynamics_stick(const RobotParams *p, const double *q, const double *qd,
                              const double *u, double v_stick, double *qdd, double *f_out,
                              RobotWork *w);

/* u = diag(G Km / R) V (eq. (15)).  No saturation here. */
void rb_input_torque(const RobotParams *p, const double *V, double *u);

/* Motor current i = (V - Kb G qd) / R (eq. (1), inductance neglected). */
void rb_motor_current(const RobotParams *p, const double *V, const double *qd, double *i);

/* Load torque at the link (eq. (1) multiplied by G): tau_l = G Km i - G^2 (Jm qdd + Bm qd)
 * [- G Tc(G qd) with Coulomb friction]. */
void rb_load_torque(const RobotParams *p, const double *i, const double *qd, const double *qdd,
                    double *tau_l);

/* In-place LDL^T factorization D = L diag(d) L^T of the symmetric row-major n*n A (read from its
 * lower triangle): L (unit lower triangular) below the diagonal, 1/d_j on it, the upper triangle
 * scratch.  Returns 0, or j+1 if pivot d_j is not positive (or not finite): A is positive
 * definite exactly when every pivot is. */
int rb_ldlt(double *A, int n);
/* Solve L diag(d) L^T x = b in place (b overwritten by x) with the factor from rb_ldlt. */
void rb_ldlt_solve(const double *L, int n, double *b);

#endif /* ROBOTFMU_ROBOT_DYNAMICS_H */
