/*
 * robot_dynamics.c -- recursive Newton-Euler, mass matrix, eq. (13)-(15) of the seed paper.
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

/* ---- kinematics: rotations and link offsets at q (shared by every RNE pass at this q) ------- */
static void kinematics(const RobotParams *p, const double *q, RobotWork *w)
{
    for (int j = 0; j < p->n; j++) {
        double th = q[j] + p->offset[j];
        double ct = cos(th), st = sin(th);
        double ca = cos(p->alpha[j]), sa = sin(p->alpha[j]);
        double *R = w->Rot[j];
        if (!p->modified_dh) {
            /* Rz(theta) Rx(alpha); joint j turns about z_{j-1} */
            R[0] = ct; R[1] = -st * ca; R[2] = st * sa;
            R[3] = st; R[4] = ct * ca;  R[5] = -ct * sa;
            R[6] = 0.0; R[7] = sa;      R[8] = ca;
            /* O_{j-1} -> O_j expressed in frame j */
            w->pstar[j][0] = p->a[j];
            w->pstar[j][1] = p->d[j] * sa;
            w->pstar[j][2] = p->d[j] * ca;
            /* z_{j-1} in frame j: third row of R */
            w->zaxis[j][0] = 0.0;
            w->zaxis[j][1] = sa;
            w->zaxis[j][2] = ca;
        } else {
            /* Rx(alpha_{j-1}) Rz(theta_j); joint j turns about z_j */
            R[0] = ct;      R[1] = -st;      R[2] = 0.0;
            R[3] = ca * st; R[4] = ca * ct;  R[5] = -sa;
            R[6] = sa * st; R[7] = sa * ct;  R[8] = ca;
            /* O_{j-1} -> O_j expressed in frame j-1 */
            w->pstar[j][0] = p->a[j];
            w->pstar[j][1] = -sa * p->d[j];
            w->pstar[j][2] = ca * p->d[j];
            w->zaxis[j][0] = 0.0;
            w->zaxis[j][1] = 0.0;
            w->zaxis[j][2] = 1.0;
        }
    }
}

/* One Newton-Euler pass on the kinematics in w.  qd, qdd non-NULL; grav NULL = no gravity. */
static void rne_core(const RobotParams *p, RobotWork *w, const double *qd, const double *qdd,
                     const double *grav, double *tau)
{
    const int n = p->n;
    double wp[3] = {0.0, 0.0, 0.0}, wdp[3] = {0.0, 0.0, 0.0}, vdp[3] = {0.0, 0.0, 0.0};
    if (grav) {
        /* base accelerating upwards = gravity acting on every link */
        vdp[0] = -grav[0];
        vdp[1] = -grav[1];
        vdp[2] = -grav[2];
    }
    /* outward recursion: velocities and accelerations of every link in its own frame */
    for (int j = 0; j < n; j++) {
        const double *R = w->Rot[j];
        const double *ps = w->pstar[j];
        double *wj = w->w[j], *wdj = w->wd[j], *vdj = w->vd[j];
        double t[3], u[3];
        if (!p->modified_dh) {
            double a[3] = {wp[0], wp[1], wp[2] + qd[j]};
            double b[3];
            /* w_{j-1} x (z qd_j) = qd_j [w_y, -w_x, 0] */
            b[0] = wdp[0] + qd[j] * wp[1];
            b[1] = wdp[1] - qd[j] * wp[0];
            b[2] = wdp[2] + qdd[j];
            rot_tmul(R, a, wj);
            rot_tmul(R, b, wdj);
            rot_tmul(R, vdp, vdj);
            cross(wdj, ps, t);
            cross(wj, ps, u);
            cross(wj, u, u);
            vdj[0] += t[0] + u[0];
            vdj[1] += t[1] + u[1];
            vdj[2] += t[2] + u[2];
        } else {
            double s[3];
            /* linear acceleration of O_j from link j-1 */
            cross(wdp, ps, t);
            cross(wp, ps, u);
            cross(wp, u, u);
            s[0] = t[0] + u[0] + vdp[0];
            s[1] = t[1] + u[1] + vdp[1];
            s[2] = t[2] + u[2] + vdp[2];
            rot_tmul(R, s, vdj);
            double wr[3];
            rot_tmul(R, wp, wr);
            rot_tmul(R, wdp, wdj);
            /* (R^T w_{j-1}) x (z qd_j) = qd_j [wr_y, -wr_x, 0] */
            wdj[0] += qd[j] * wr[1];
            wdj[1] += -qd[j] * wr[0];
            wdj[2] += qdd[j];
            wj[0] = wr[0];
            wj[1] = wr[1];
            wj[2] = wr[2] + qd[j];
        }
        /* COM acceleration, inertial force and moment */
        const double *r = p->r[j];
        double vc[3], Iw[3], Iwd[3];
        cross(wdj, r, t);
        cross(wj, r, u);
        cross(wj, u, u);
        vc[0] = vdj[0] + t[0] + u[0];
        vc[1] = vdj[1] + t[1] + u[1];
        vc[2] = vdj[2] + t[2] + u[2];
        w->F[j][0] = p->m[j] * vc[0];
        w->F[j][1] = p->m[j] * vc[1];
        w->F[j][2] = p->m[j] * vc[2];
        inertia_mul(p->I[j], wj, Iw);
        inertia_mul(p->I[j], wdj, Iwd);
        cross(wj, Iw, t);
        w->N[j][0] = Iwd[0] + t[0];
        w->N[j][1] = Iwd[1] + t[1];
        w->N[j][2] = Iwd[2] + t[2];
        wp[0] = wj[0]; wp[1] = wj[1]; wp[2] = wj[2];
        wdp[0] = wdj[0]; wdp[1] = wdj[1]; wdp[2] = wdj[2];
        vdp[0] = vdj[0]; vdp[1] = vdj[1]; vdp[2] = vdj[2];
    }
    /* inward recursion: force f and moment nm exerted on link j by link j-1 */
    double f[3] = {0.0, 0.0, 0.0}, nm[3] = {0.0, 0.0, 0.0};
    for (int j = n - 1; j >= 0; j--) {
        double fR[3] = {0.0, 0.0, 0.0}, nR[3] = {0.0, 0.0, 0.0}, t[3], c[3];
        if (j < n - 1) {
            rot_mul(w->Rot[j + 1], f, fR);
            rot_mul(w->Rot[j + 1], nm, nR);
        }
        const double *F = w->F[j], *N = w->N[j], *r = p->r[j];
        if (!p->modified_dh) {
            /* moments about O_{j-1} (on the axis of joint j); COM at pstar_j + r_j */
            const double *ps = w->pstar[j];
            double pr[3] = {ps[0] + r[0], ps[1] + r[1], ps[2] + r[2]};
            cross(pr, F, t);
            cross(ps, fR, c);
        } else {
            /* moments about O_j (on the axis of joint j); link j+1 attached at pstar_{j+1} */
            cross(r, F, t);
            if (j < n - 1)
                cross(w->pstar[j + 1], fR, c);
            else
                c[0] = c[1] = c[2] = 0.0;
        }
        nm[0] = N[0] + nR[0] + t[0] + c[0];
        nm[1] = N[1] + nR[1] + t[1] + c[1];
        nm[2] = N[2] + nR[2] + t[2] + c[2];
        f[0] = fR[0] + F[0];
        f[1] = fR[1] + F[1];
        f[2] = fR[2] + F[2];
        const double *z = w->zaxis[j];
        tau[j] = nm[0] * z[0] + nm[1] * z[1] + nm[2] * z[2];
    }
}

/* ---- public API ----------------------------------------------------------------------------- */
void rb_rne(const RobotParams *p, const double *q, const double *qd, const double *qdd,
            double *tau, RobotWork *w)
{
    memset(w->qz, 0, sizeof w->qz);
    kinematics(p, q, w);
    rne_core(p, w, qd ? qd : w->qz, qdd ? qdd : w->qz, p->gravity, tau);
}

void rb_motor_damping(const RobotParams *p, const double *qd, double *f)
{
    for (int j = 0; j < p->n; j++) {
        double G = p->G[j];
        f[j] = G * G * (p->Bm[j] + p->Km[j] * p->Kb[j] / p->R[j]) * qd[j];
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
        for (int j = 0; j < p->n; j++) u[j] += p->G[j] * p->G[j] * p->Jm[j] * qdd[j];
    }
}

/* mass matrix on the kinematics already in w */
static void mass_matrix_core(const RobotParams *p, double *D, RobotWork *w)
{
    const int n = p->n;
    memset(w->qz, 0, sizeof w->qz);
    memset(w->e, 0, sizeof w->e);
    for (int k = 0; k < n; k++) {
        w->e[k] = 1.0;
        rne_core(p, w, w->qz, w->e, NULL, w->col);
        w->e[k] = 0.0;
        for (int i = 0; i < n; i++) D[i * n + k] = w->col[i];
    }
    /* symmetrize (the two triangles agree to rounding) and add the motor inertia */
    for (int i = 0; i < n; i++) {
        for (int k = i + 1; k < n; k++) {
            double s = 0.5 * (D[i * n + k] + D[k * n + i]);
            D[i * n + k] = s;
            D[k * n + i] = s;
        }
        D[i * n + i] += p->G[i] * p->G[i] * p->Jm[i];
    }
}

void rb_mass_matrix(const RobotParams *p, const double *q, double *D, RobotWork *w)
{
    kinematics(p, q, w);
    mass_matrix_core(p, D, w);
}

static void bias_core(const RobotParams *p, const double *qd, double *h, RobotWork *w)
{
    memset(w->qz, 0, sizeof w->qz);
    rne_core(p, w, qd, w->qz, p->gravity, h);
    rb_motor_damping(p, qd, w->col);
    for (int j = 0; j < p->n; j++) h[j] += w->col[j];
}

void rb_bias(const RobotParams *p, const double *q, const double *qd, double *h, RobotWork *w)
{
    kinematics(p, q, w);
    bias_core(p, qd, h, w);
}

int rb_cholesky(double *A, int n)
{
    for (int j = 0; j < n; j++) {
        double s = A[j * n + j];
        for (int k = 0; k < j; k++) s -= A[j * n + k] * A[j * n + k];
        if (!(s > 0.0) || !isfinite(s)) return j + 1;
        double ljj = sqrt(s);
        A[j * n + j] = ljj;
        for (int i = j + 1; i < n; i++) {
            double t = A[i * n + j];
            for (int k = 0; k < j; k++) t -= A[i * n + k] * A[j * n + k];
            A[i * n + j] = t / ljj;
        }
        for (int k = j + 1; k < n; k++) A[j * n + k] = 0.0; /* clear the upper triangle */
    }
    return 0;
}

void rb_cholesky_solve(const double *L, int n, double *b)
{
    for (int i = 0; i < n; i++) { /* L y = b */
        double s = b[i];
        for (int k = 0; k < i; k++) s -= L[i * n + k] * b[k];
        b[i] = s / L[i * n + i];
    }
    for (int i = n - 1; i >= 0; i--) { /* L^T x = y */
        double s = b[i];
        for (int k = i + 1; k < n; k++) s -= L[k * n + i] * b[k];
        b[i] = s / L[i * n + i];
    }
}

int rb_forward_dynamics(const RobotParams *p, const double *q, const double *qd, const double *u,
                        double *qdd, RobotWork *w)
{
    const int n = p->n;
    kinematics(p, q, w);
    bias_core(p, qd, w->h, w);
    mass_matrix_core(p, w->D, w);
    int rc = rb_cholesky(w->D, n);
    if (rc) return rc;
    for (int j = 0; j < n; j++) qdd[j] = u[j] - w->h[j];
    rb_cholesky_solve(w->D, n, qdd);
    return 0;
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
    memset(w->qz, 0, sizeof w->qz);
    rne_core(p, w, qd, w->qz, p->gravity, w->h); /* C qd + g */
    mass_matrix_core(p, w->D, w);
    for (int j = 0; j < n; j++) {
        double G = p->G[j];
        double h0 = w->h[j] + G * G * (p->Bm[j] + p->Km[j] * p->Kb[j] / p->R[j]) * qd[j];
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
            int rc = rb_cholesky(w->Lsub, nf);
            if (rc) return w->idx[rc - 1] + 1;
            for (int a = 0; a < nf; a++) w->e[a] = w->r[w->idx[a]] - w->f[w->idx[a]];
            rb_cholesky_solve(w->Lsub, nf, w->e);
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
