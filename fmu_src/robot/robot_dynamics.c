/*
 * robot_dynamics.c -- recursive Newton-Euler, composite-rigid-body mass matrix, eq. (13)-(15) of
 * the seed paper.
 * See robot_dynamics.h for the conventions.
 */
#include "robot_dynamics.h"

#include <math.h>
#include <string.h>

/* ---- small 3-vector helpers ----------------------------------------------------------------- */
static void cross(const double a[3], const double b[3], double c[3])
{
    double c0 = a[1] * b[2] - a[2] * b[1];
    double c1 = a[2] * b[0] - a[0] * b[2];
    double c2 = a[0] * b[1] - a[1] * b[0];
    c[0] = c0;
    c[1] = c1;
    c[2] = c2;
}

/* out = a + w' x r + w x (w x r): the acceleration of the point r of a body whose origin
 * accelerates by a, turning at w with w' */
static void point_acceleration(const double a[3], const double wd[3], const double w[3],
                               const double r[3], double out[3])
{
    double t[3], u[3];
    cross(wd, r, t);
    cross(w, r, u);
    cross(w, u, u);
    out[0] = a[0] + t[0] + u[0];
    out[1] = a[1] + t[1] + u[1];
    out[2] = a[2] + t[2] + u[2];
}

/* y = R x (frame j -> frame j-1) */
static void rot_mul(const double R[9], const double x[3], double y[3])
{
    double y0 = R[0] * x[0] + R[1] * x[1] + R[2] * x[2];
    double y1 = R[3] * x[0] + R[4] * x[1] + R[5] * x[2];
    double y2 = R[6] * x[0] + R[7] * x[1] + R[8] * x[2];
    y[0] = y0;
    y[1] = y1;
    y[2] = y2;
}

/* y = R^T x (frame j-1 -> frame j) */
static void rot_tmul(const double R[9], const double x[3], double y[3])
{
    double y0 = R[0] * x[0] + R[3] * x[1] + R[6] * x[2];
    double y1 = R[1] * x[0] + R[4] * x[1] + R[7] * x[2];
    double y2 = R[2] * x[0] + R[5] * x[1] + R[8] * x[2];
    y[0] = y0;
    y[1] = y1;
    y[2] = y2;
}

/* y = I x with I = [Ixx Iyy Izz Ixy Iyz Ixz] (symmetric) */
static void inertia_mul(const double I[6], const double x[3], double y[3])
{
    y[0] = I[0] * x[0] + I[3] * x[1] + I[5] * x[2];
    y[1] = I[3] * x[0] + I[1] * x[1] + I[4] * x[2];
    y[2] = I[5] * x[0] + I[4] * x[1] + I[2] * x[2];
}

/* C = A B for row-major 3x3 matrices (C may not alias A or B) */
static void mat_mul(const double A[9], const double B[9], double C[9])
{
    for (int i = 0; i < 3; i++)
        for (int k = 0; k < 3; k++)
            C[3 * i + k] = A[3 * i] * B[k] + A[3 * i + 1] * B[3 + k] + A[3 * i + 2] * B[6 + k];
}

/* B (row-major) with B e_z = a for a unit axis a: columns u, v, a, with u from Gram-Schmidt on
 * e_x (e_y for an axis near x) and v = a x u.  Exact for a coordinate axis; 1 for a = e_z. */
static void axis_frame(const double a[3], double B[9])
{
    const double ex = fabs(a[0]) > 0.9 ? 0.0 : 1.0, ey = 1.0 - ex;
    const double ea = ex * a[0] + ey * a[1];
    double u[3] = {ex - ea * a[0], ey - ea * a[1], -ea * a[2]}, v[3];
    const double nu = sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
    for (int k = 0; k < 3; k++) u[k] /= nu;
    cross(a, u, v);
    for (int k = 0; k < 3; k++) {
        B[3 * k] = u[k];
        B[3 * k + 1] = v[k];
        B[3 * k + 2] = a[k];
    }
}

static void transpose(const double A[9], double T[9])
{
    for (int a = 0; a < 3; a++)
        for (int b = 0; b < 3; b++) T[3 * a + b] = A[3 * b + a];
}

void rb_params_derive(RobotParams *p)
{
    double Bpt[9] = {1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0}; /* B_{j-1}^T (base: 1) */
    for (int j = 0; j < p->n; j++) {
        double B[9], Bt[9], T[9], Ic[9];
        axis_frame(p->ax[j], B);
        transpose(B, Bt);
        /* rotation (j-1)' <- j' = B_{j-1}^T E Rot(ax, q) B = B_{j-1}^T E B Rz(q) */
        mat_mul(Bpt, p->E[j], T);
        mat_mul(T, B, p->Ez[j]);
        rot_mul(Bpt, p->xyz[j], p->xyz_z[j]);
        rot_mul(Bt, p->r[j], p->r_z[j]);
        const double *I = p->I[j];
        const double Im[9] = {I[0], I[3], I[5], I[3], I[1], I[4], I[5], I[4], I[2]};
        mat_mul(Bt, Im, T);
        mat_mul(T, B, Ic);
        /* B^T I B is symmetric: its upper triangle */
        double *Iz = p->I_z[j];
        Iz[0] = Ic[0]; Iz[1] = Ic[4]; Iz[2] = Ic[8]; Iz[3] = Ic[1]; Iz[4] = Ic[5]; Iz[5] = Ic[2];
        memcpy(Bpt, Bt, sizeof Bpt);

        const double *r = p->r_z[j], m = p->m[j];
        const double rr = r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
        double *J = p->Jo[j];
        J[0] = Iz[0] + m * (rr - r[0] * r[0]);
        J[4] = Iz[1] + m * (rr - r[1] * r[1]);
        J[8] = Iz[2] + m * (rr - r[2] * r[2]);
        J[1] = J[3] = Iz[3] - m * r[0] * r[1];
        J[5] = J[7] = Iz[4] - m * r[1] * r[2];
        J[2] = J[6] = Iz[5] - m * r[0] * r[2];
        for (int k = 0; k < 3; k++) p->mr[j][k] = m * r[k];
        const double G = p->G[j];
        p->Jr[j] = G * G * p->Jm[j];
        p->damp[j] = G * G * (p->Bm[j] + p->Km[j] * p->Kb[j] / p->R[j]);
    }
}

int rb_params_prepare(RobotParams *p)
{
    int bad = 0;
    for (int j = 0; j < p->n && !bad; j++) {
        const double *a = p->axis[j];
        const double norm = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
        if (!(norm > 0.0) || !isfinite(norm)) {
            bad = j + 1;
            break;
        }
        for (int k = 0; k < 3; k++) p->ax[j][k] = a[k] / norm;
        /* Rz(yaw) Ry(pitch) Rx(roll) */
        const double cr = cos(p->rpy[j][0]), sr = sin(p->rpy[j][0]);
        const double cp = cos(p->rpy[j][1]), sp = sin(p->rpy[j][1]);
        const double cy = cos(p->rpy[j][2]), sy = sin(p->rpy[j][2]);
        double *E = p->E[j];
        E[0] = cy * cp; E[1] = cy * sp * sr - sy * cr; E[2] = cy * sp * cr + sy * sr;
        E[3] = sy * cp; E[4] = sy * sp * sr + cy * cr; E[5] = sy * sp * cr - cy * sr;
        E[6] = -sp;     E[7] = cp * sr;                E[8] = cp * cr;
    }
    rb_params_derive(p);
    return bad;
}

/* ---- kinematics: rotations frame j-1 <- j at q (shared by every pass at this q) ------------ */
static void kinematics(const RobotParams *restrict p, const double *restrict q,
                       RobotWork *restrict w)
{
    for (int j = 0; j < p->n; j++) {
        const double c = cos(q[j]), s = sin(q[j]);
        const double *E = p->Ez[j];
        double *R = w->Rot[j];
        for (int i = 0; i < 3; i++) { /* Ez Rz(q) */
            R[3 * i] = E[3 * i] * c + E[3 * i + 1] * s;
            R[3 * i + 1] = E[3 * i + 1] * c - E[3 * i] * s;
            R[3 * i + 2] = E[3 * i + 2];
        }
    }
}

/* One Newton-Euler pass on the kinematics in w, in the z-axis link frames (joint j turns link j
 * about z of frame j').  qd non-NULL; qdd NULL = zero; grav NULL = no gravity.  Link j's origin
 * lies on joint j's axis; moments are taken about it.  Inlined into each caller, so the
 * zero-acceleration pass drops the qdd terms. */
static inline void rne_core(const RobotParams *restrict p, RobotWork *restrict w,
                            const double *restrict qd, const double *restrict qdd,
                            const double *grav, double *restrict tau)
{
    const int n = p->n;
    double wp[3], wdp[3], vdp[3] = {0.0, 0.0, 0.0};
    if (grav) {
        /* base accelerating upwards = gravity acting on every link */
        vdp[0] = -grav[0];
        vdp[1] = -grav[1];
        vdp[2] = -grav[2];
    }
    /* outward recursion: velocities and accelerations of every link in its own frame */
    for (int j = 0; j < n; j++) {
        const double *R = w->Rot[j], *ps = p->xyz_z[j];
        double *wj = w->w[j], *wdj = w->wd[j], *vdj = w->vd[j];
        double t[3], s[3];
        if (j == 0) { /* the base is at rest: w_{-1} = w'_{-1} = 0 */
            rot_tmul(R, vdp, vdj);
            wj[0] = wj[1] = 0.0;
            wj[2] = qd[j];
            wdj[0] = wdj[1] = 0.0;
            wdj[2] = qdd ? qdd[j] : 0.0;
        } else {
            /* acceleration of the new origin, a point of link j-1 */
            point_acceleration(vdp, wdp, wp, ps, s);
            rot_tmul(R, s, vdj);
            rot_tmul(R, wp, wj);
            rot_tmul(R, wdp, wdj);
            /* w_j = R^T w_{j-1} + z qd_j; w'_j = R^T w'_{j-1} + (R^T w_{j-1}) x z qd_j + z qdd_j */
            wdj[0] += wj[1] * qd[j];
            wdj[1] += -(wj[0] * qd[j]);
            if (qdd) wdj[2] += qdd[j];
            wj[2] += qd[j];
        }
        /* COM acceleration, inertial force and moment */
        const double *r = p->r_z[j];
        double vc[3], Iw[3], Iwd[3];
        point_acceleration(vdj, wdj, wj, r, vc);
        w->F[j][0] = p->m[j] * vc[0];
        w->F[j][1] = p->m[j] * vc[1];
        w->F[j][2] = p->m[j] * vc[2];
        inertia_mul(p->I_z[j], wj, Iw);
        inertia_mul(p->I_z[j], wdj, Iwd);
        cross(wj, Iw, t);
        w->N[j][0] = Iwd[0] + t[0];
        w->N[j][1] = Iwd[1] + t[1];
        w->N[j][2] = Iwd[2] + t[2];
        wp[0] = wj[0]; wp[1] = wj[1]; wp[2] = wj[2];
        wdp[0] = wdj[0]; wdp[1] = wdj[1]; wdp[2] = wdj[2];
        vdp[0] = vdj[0]; vdp[1] = vdj[1]; vdp[2] = vdj[2];
    }
    /* inward recursion: force f and moment nm (about link j's origin) exerted on link j by
     * link j-1; the joint torque is nm's z component */
    double f[3] = {0.0, 0.0, 0.0}, nm[3] = {0.0, 0.0, 0.0};
    for (int j = n - 1; j >= 0; j--) {
        double fR[3] = {0.0, 0.0, 0.0}, nR[3] = {0.0, 0.0, 0.0}, t[3], c[3] = {0.0, 0.0, 0.0};
        if (j < n - 1) {
            rot_mul(w->Rot[j + 1], f, fR);
            rot_mul(w->Rot[j + 1], nm, nR);
            cross(p->xyz_z[j + 1], fR, c); /* link j+1 attached at its placement */
        }
        const double *F = w->F[j], *N = w->N[j];
        cross(p->r_z[j], F, t);
        nm[0] = N[0] + nR[0] + t[0] + c[0];
        nm[1] = N[1] + nR[1] + t[1] + c[1];
        nm[2] = N[2] + nR[2] + t[2] + c[2];
        f[0] = fR[0] + F[0];
        f[1] = fR[1] + F[1];
        f[2] = fR[2] + F[2];
        tau[j] = nm[2];
    }
}

/* ---- public API ----------------------------------------------------------------------------- */
void rb_rne(const RobotParams *p, const double *q, const double *qd, const double *qdd,
            double *tau, RobotWork *w)
{
    memset(w->qz, 0, sizeof w->qz);
    kinematics(p, q, w);
    if (qdd)
        rne_core(p, w, qd ? qd : w->qz, qdd, p->gravity, tau);
    else
        rne_core(p, w, qd ? qd : w->qz, NULL, p->gravity, tau);
}

void rb_motor_damping(const RobotParams *p, const double *qd, double *f)
{
    for (int j = 0; j < p->n; j++) {
        const double G = p->G[j];
        f[j] = p->damp[j] * qd[j];
        if (p->coulomb_friction) {
            double wm = G * qd[j]; /* motor velocity */
            double tc = wm > 0.0 ? p->Tc_pos[j] : (wm < 0.0 ? p->Tc_neg[j] : 0.0);
            f[j] += G * tc;
        }
    }
}

void rb_inverse_dynamics(const RobotParams *p, const double *q, const double *qd,
                         const double *qdd, double *u, RobotWork *w)
{
    rb_rne(p, q, qd, qdd, u, w);
    if (qd) {
        rb_motor_damping(p, qd, w->col);
        for (int j = 0; j < p->n; j++) u[j] += w->col[j];
    }
    if (qdd) {
        for (int j = 0; j < p->n; j++) u[j] += p->Jr[j] * qdd[j];
    }
}

/* Mass matrix on the kinematics already in w: the composite-rigid-body algorithm.
 * Composite of links j..n in frame j about its origin: mass Mc, first moment hc, rotational
 * inertia Jc.  Folding composite j+1 (at placement p, rotation R) into frame j:
 *   hc_j += R hc + Mc p,   Jc_j += R Jc R^T + Mc (|p|^2 1 - p p^T) + 2 (p.h) 1 - p h^T - h p^T
 * with h = R hc.  A unit acceleration of joint j (axis through the origin) needs the wrench
 * F = a x hc_j, n = Jc_j a; D_ij = a_i . n after carrying it to frame i (n += p x F). */
static void mass_matrix_core(const RobotParams *restrict p, double *restrict D,
                             RobotWork *restrict w)
{
    const int n = p->n;
    /* the outermost composite is link n-1 alone, about its own origin */
    memcpy(w->Jc[n - 1], p->Jo[n - 1], sizeof w->Jc[n - 1]);
    memcpy(w->hc[n - 1], p->mr[n - 1], sizeof w->hc[n - 1]);
    w->Mc[n - 1] = p->m[n - 1];
    for (int j = n - 1; j > 0; j--) { /* composite j-1 = link j-1 + composite j folded in */
        const double *R = w->Rot[j], *ps = p->xyz_z[j], *Jj = w->Jc[j], M = w->Mc[j];
        double h[3], RJ[9];
        rot_mul(R, w->hc[j], h);
        mat_mul(R, Jj, RJ);
        const double pp = ps[0] * ps[0] + ps[1] * ps[1] + ps[2] * ps[2];
        const double ph2 = 2.0 * (ps[0] * h[0] + ps[1] * h[1] + ps[2] * h[2]);
        const double *Jo = p->Jo[j - 1], *mr = p->mr[j - 1];
        double *J = w->Jc[j - 1];
        /* R J R^T and the shift terms are symmetric: the upper triangle, mirrored (Jc stays
         * exactly symmetric) */
        for (int a = 0; a < 3; a++) {
            const double *ra = RJ + 3 * a;
            for (int b = a; b < 3; b++) {
                const double *rb = R + 3 * b;
                const double rjr = ra[0] * rb[0] + ra[1] * rb[1] + ra[2] * rb[2];
                if (a == b) {
                    J[4 * a] = Jo[4 * a] + (rjr + M * (pp - ps[a] * ps[a]) + ph2 - ps[a] * h[a]
                                            - h[a] * ps[a]);
                } else {
                    J[3 * a + b] = Jo[3 * a + b] + (rjr - M * (ps[a] * ps[b]) - ps[a] * h[b]
                                                    - h[a] * ps[b]);
                    J[3 * b + a] = J[3 * a + b];
                }
            }
            w->hc[j - 1][a] = mr[a] + (h[a] + M * ps[a]);
        }
        w->Mc[j - 1] = p->m[j - 1] + M;
    }
    for (int j = 0; j < n; j++) {
        /* unit acceleration of joint j (axis z): wrench F = z x hc_j, nm = Jc_j z */
        const double *J = w->Jc[j], *hc = w->hc[j];
        double F[3] = {-hc[1], hc[0], 0.0}, nm[3] = {J[2], J[5], J[8]}, t[3];
        D[j * n + j] = nm[2] + p->Jr[j];
        for (int i = j - 1; i > 0; i--) { /* carry the wrench from frame (i+1)' to frame i' */
            rot_mul(w->Rot[i + 1], F, F);
            rot_mul(w->Rot[i + 1], nm, nm);
            cross(p->xyz_z[i + 1], F, t);
            nm[0] += t[0];
            nm[1] += t[1];
            nm[2] += t[2];
            D[i * n + j] = nm[2];
            D[j * n + i] = nm[2];
        }
        if (j > 0) { /* into frame 0': only the z component of the moment is needed */
            const double *R = w->Rot[1], *ps = p->xyz_z[1];
            const double F0 = R[0] * F[0] + R[1] * F[1] + R[2] * F[2];
            const double F1 = R[3] * F[0] + R[4] * F[1] + R[5] * F[2];
            const double n2 = R[6] * nm[0] + R[7] * nm[1] + R[8] * nm[2];
            const double d0j = n2 + (ps[0] * F1 - ps[1] * F0);
            D[j] = d0j;
            D[j * n] = d0j;
        }
    }
}

void rb_mass_matrix(const RobotParams *p, const double *q, double *D, RobotWork *w)
{
    kinematics(p, q, w);
    mass_matrix_core(p, D, w);
}

static void bias_core(const RobotParams *p, const double *qd, double *h, RobotWork *w)
{
    rne_core(p, w, qd, NULL, p->gravity, h);
    rb_motor_damping(p, qd, w->col);
    for (int j = 0; j < p->n; j++) h[j] += w->col[j];
}

void rb_bias(const RobotParams *p, const double *q, const double *qd, double *h, RobotWork *w)
{
    kinematics(p, q, w);
    bias_core(p, qd, h, w);
}

/* The factorization and the solve as inline bodies: rb_ldlt and rb_ldlt_solve call them with a
 * constant n for every n up to RB_MAX_JOINTS, so the compiler unrolls the short loops.  LDL^T
 * (the square-root-free Cholesky) with 1/d_j kept on the diagonal: no square root, and no
 * division in the solve, whose chain of dependent operations ends every right-hand side. */
static inline int ldlt_n(double *restrict A, const int n)
{
    for (int j = 0; j < n; j++) {
        double s = A[j * n + j];
        for (int k = 0; k < j; k++) s -= A[j * n + k] * A[k * n + j];
        if (!(s > 0.0) || !isfinite(s)) return j + 1;
        const double inv = 1.0 / s;
        A[j * n + j] = inv;
        for (int i = j + 1; i < n; i++) {
            double t = A[i * n + j];
            for (int k = 0; k < j; k++) t -= A[i * n + k] * A[k * n + j];
            A[j * n + i] = t; /* L_ij d_j, for the pivots and rows below */
            A[i * n + j] = t * inv;
        }
    }
    return 0;
}

static inline void ldlt_solve_n(const double *restrict L, const int n, double *restrict b)
{
    for (int i = 1; i < n; i++) { /* L y = b */
        double s = b[i];
        for (int k = 0; k < i; k++) s -= L[i * n + k] * b[k];
        b[i] = s;
    }
    for (int i = 0; i < n; i++) b[i] *= L[i * n + i];
    for (int i = n - 2; i >= 0; i--) { /* L^T x = y */
        double s = b[i];
        for (int k = i + 1; k < n; k++) s -= L[k * n + i] * b[k];
        b[i] = s;
    }
}

#if RB_MAX_JOINTS != 8
#error "rb_ldlt's cases are written for RB_MAX_JOINTS = 8"
#endif

int rb_ldlt(double *A, int n)
{
    switch (n) {
    case 1: return ldlt_n(A, 1);
    case 2: return ldlt_n(A, 2);
    case 3: return ldlt_n(A, 3);
    case 4: return ldlt_n(A, 4);
    case 5: return ldlt_n(A, 5);
    case 6: return ldlt_n(A, 6);
    case 7: return ldlt_n(A, 7);
    case 8: return ldlt_n(A, 8);
    default: return ldlt_n(A, n);
    }
}

void rb_ldlt_solve(const double *L, int n, double *b)
{
    switch (n) {
    case 1: ldlt_solve_n(L, 1, b); return;
    case 2: ldlt_solve_n(L, 2, b); return;
    case 3: ldlt_solve_n(L, 3, b); return;
    case 4: ldlt_solve_n(L, 4, b); return;
    case 5: ldlt_solve_n(L, 5, b); return;
    case 6: ldlt_solve_n(L, 6, b); return;
    case 7: ldlt_solve_n(L, 7, b); return;
    case 8: ldlt_solve_n(L, 8, b); return;
    default: ldlt_solve_n(L, n, b); return;
    }
}

int rb_forward_dynamics(const RobotParams *p, const double *q, const double *qd, const double *u,
                        double *qdd, RobotWork *w)
{
    const int n = p->n;
    kinematics(p, q, w);
    bias_core(p, qd, w->h, w);
    mass_matrix_core(p, w->D, w);
    int rc = rb_ldlt(w->D, n);
    if (rc) return rc;
    for (int j = 0; j < n; j++) qdd[j] = u[j] - w->h[j];
    rb_ldlt_solve(w->D, n, qdd);
    return 0;
}

void rb_forward_dynamics_resolve(const RobotParams *p, const double *u, double *qdd,
                                 const RobotWork *w)
{
    for (int j = 0; j < p->n; j++) qdd[j] = u[j] - w->h[j];
    rb_ldlt_solve(w->D, p->n, qdd);
}

void rb_input_torque(const RobotParams *p, const double *V, double *u)
{
    for (int j = 0; j < p->n; j++) u[j] = p->G[j] * p->Km[j] / p->R[j] * V[j];
}

void rb_motor_current(const RobotParams *p, const double *V, const double *qd, double *i)
{
    for (int j = 0; j < p->n; j++) i[j] = (V[j] - p->Kb[j] * p->G[j] * qd[j]) / p->R[j];
}

void rb_load_torque(const RobotParams *p, const double *i, const double *qd, const double *qdd,
                    double *tau_l)
{
    for (int j = 0; j < p->n; j++) {
        double G = p->G[j];
        tau_l[j] = G * p->Km[j] * i[j] - G * G * (p->Jm[j] * qdd[j] + p->Bm[j] * qd[j]);
        if (p->coulomb_friction) {
            double wm = G * qd[j];
            double tc = wm > 0.0 ? p->Tc_pos[j] : (wm < 0.0 ? p->Tc_neg[j] : 0.0);
            tau_l[j] -= G * tc;
        }
    }
}

/* ---- Coulomb friction with sticking ------------------------------------------------------- */
static void coulomb_limits(const RobotParams *p, int j, double *lo, double *hi)
{
    double a = p->G[j] * p->Tc_neg[j], b = p->G[j] * p->Tc_pos[j];
    *lo = a < b ? a : b;
    *hi = a < b ? b : a;
}

int rb_forward_dynamics_stick(const RobotParams *p, const double *q, const double *qd,
                              const double *u, double v_stick, double *qdd, double *f_out,
                              RobotWork *w)
{
    const int n = p->n;
    if (!p->coulomb_friction) {
        int rc = rb_forward_dynamics(p, q, qd, u, qdd, w);
        if (f_out)
            for (int j = 0; j < n; j++) f_out[j] = 0.0;
        return rc;
    }
    kinematics(p, q, w);
    rne_core(p, w, qd, NULL, p->gravity, w->h); /* C qd + g */
    mass_matrix_core(p, w->D, w);
    for (int j = 0; j < n; j++) {
        const double G = p->G[j];
        const double h0 = w->h[j] + p->damp[j] * qd[j];
        w->r[j] = u[j] - h0; /* = D qdd + f */
        w->stuck[j] = fabs(qd[j]) < v_stick;
        if (!w->stuck[j]) {
            double wm = G * qd[j];
            w->f[j] = G * (wm > 0.0 ? p->Tc_pos[j] : (wm < 0.0 ? p->Tc_neg[j] : 0.0));
        }
    }
    for (int iter = 0; iter <= n; iter++) {
        /* free joints F: D_FF a_F = r_F - f_F; stuck joints: a_S = 0 */
        int nf = 0;
        for (int j = 0; j < n; j++)
            if (!w->stuck[j]) w->idx[nf++] = j;
        for (int a = 0; a < nf; a++)
            for (int b = 0; b < nf; b++) w->Lsub[a * nf + b] = w->D[w->idx[a] * n + w->idx[b]];
        for (int j = 0; j < n; j++) qdd[j] = 0.0;
        if (nf > 0) {
            int rc = rb_ldlt(w->Lsub, nf);
            if (rc) return w->idx[rc - 1] + 1;
            for (int a = 0; a < nf; a++) w->e[a] = w->r[w->idx[a]] - w->f[w->idx[a]];
            rb_ldlt_solve(w->Lsub, nf, w->e);
            for (int a = 0; a < nf; a++) qdd[w->idx[a]] = w->e[a];
        }
        /* friction that holds each stuck joint; release the worst violation */
        int worst = -1;
        double worst_excess = 0.0, worst_f = 0.0;
        for (int j = 0; j < n; j++) {
            if (!w->stuck[j]) continue;
            double fr = w->r[j];
            for (int k = 0; k < n; k++) fr -= w->D[j * n + k] * qdd[k];
            double lo, hi;
            coulomb_limits(p, j, &lo, &hi);
            double excess = fr > hi ? fr - hi : (fr < lo ? lo - fr : 0.0);
            w->f[j] = fr;
            if (excess > worst_excess) {
                worst_excess = excess;
                worst = j;
                worst_f = fr > hi ? hi : lo;
            }
        }
        if (worst < 0) break;
        w->stuck[worst] = 0; /* breaks away, sliding friction at the limit */
        w->f[worst] = worst_f;
    }
    if (f_out)
        for (int j = 0; j < n; j++) f_out[j] = w->f[j];
    return 0;
}
