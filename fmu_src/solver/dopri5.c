/*
 * dopri5.c -- Dormand-Prince 5(4) with PI step-size control.  See dopri5.h.
 *
 * Coefficients: J. R. Dormand, P. J. Prince, "A family of embedded Runge-Kutta formulae",
 * J. Comp. Appl. Math. 6 (1980); step-size control as described in Hairer, Norsett & Wanner,
 * Solving Ordinary Differential Equations I, 2nd ed., sec. II.4 (initial step: ibid., II.4).
 */
#include "dopri5.h"

#include <float.h>
#include <math.h>

/* Butcher tableau */
static const double C2 = 1.0 / 5.0, C3 = 3.0 / 10.0, C4 = 4.0 / 5.0, C5 = 8.0 / 9.0;
static const double A21 = 1.0 / 5.0;
static const double A31 = 3.0 / 40.0, A32 = 9.0 / 40.0;
static const double A41 = 44.0 / 45.0, A42 = -56.0 / 15.0, A43 = 32.0 / 9.0;
static const double A51 = 19372.0 / 6561.0, A52 = -25360.0 / 2187.0, A53 = 64448.0 / 6561.0,
                    A54 = -212.0 / 729.0;
static const double A61 = 9017.0 / 3168.0, A62 = -355.0 / 33.0, A63 = 46732.0 / 5247.0,
                    A64 = 49.0 / 176.0, A65 = -5103.0 / 18656.0;
/* fifth-order weights (= row 7, FSAL) */
static const double B1 = 35.0 / 384.0, B3 = 500.0 / 1113.0, B4 = 125.0 / 192.0,
                    B5 = -2187.0 / 6784.0, B6 = 11.0 / 84.0;
/* error weights: fifth- minus fourth-order solution */
static const double E1 = 71.0 / 57600.0, E3 = -71.0 / 16695.0, E4 = 71.0 / 1920.0,
                    E5 = -17253.0 / 339200.0, E6 = 22.0 / 525.0, E7 = -1.0 / 40.0;

/* controller constants */
#define DP5_SAFE 0.9
#define DP5_BETA 0.04
#define DP5_FAC_MIN 0.2  /* h_new >= 0.2 h */
#define DP5_FAC_MAX 10.0 /* h_new <= 10 h */

double dp5_step_floor(double t) { return 16.0 * DBL_EPSILON * (fabs(t) > 1.0 ? fabs(t) : 1.0); }

void dp5_reset(Dp5State *s)
{
    s->h = 0.0;
    s->err_old = 1e-4;
    s->h_last = 0.0;
    s->fsal_valid = 0;
    s->n_accepted = 0;
    s->n_rejected = 0;
    s->n_rhs = 0;
}

const char *dp5_status_string(Dp5Status st)
{
    switch (st) {
    case DP5_OK: return "ok";
    case DP5_ERR_DIM: return "state dimension out of range";
    case DP5_ERR_OPTIONS: return "invalid integrator options (rtol, atol, h_max, max_steps)";
    case DP5_ERR_RHS: return "the right-hand side failed (e.g. mass matrix not positive definite)";
    case DP5_ERR_NONFINITE: return "the state became non-finite (NaN or Inf)";
    case DP5_ERR_STEP_UNDERFLOW: return "step size underflow (stiff or singular dynamics?)";
    case DP5_ERR_MAX_STEPS: return "too many internal steps in one communication step";
    }
    return "unknown";
}

static double max_d(double a, double b) { return a > b ? a : b; }
static double min_d(double a, double b) { return a < b ? a : b; }

static int all_finite(const double *x, int n)
{
    for (int i = 0; i < n; i++)
        if (!isfinite(x[i])) return 0;
    return 1;
}

/* weighted RMS norm of v with scale from x */
static double wnorm(const double *v, const double *x, int n, const Dp5Options *o)
{
    double s = 0.0;
    for (int i = 0; i < n; i++) {
        double sc = o->atol + o->rtol * fabs(x[i]);
        double r = v[i] / sc;
        s += r * r;
    }
    return sqrt(s / n);
}

/* Initial step (Hairer et al. II.4): h0 from |x| / |f|, refined by one Euler step. k[0] = f(t0, x)
 * must be set.  Uses k[1], xs.  Not limited by the span to t_end: a short interval truncates
 * the step taken, but the step size carried into the next call is the natural one (a sliver of
 * a first communication step must not leave a sliver of a step size). */
static int initial_step(dp5_rhs f, void *ctx, int n, double t0, const double *x,
                        const Dp5Options *o, Dp5State *s, Dp5Work *w, double *h_out)
{
    double d0 = wnorm(x, x, n, o), d1 = wnorm(w->k[0], x, n, o);
    double h0 = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
    h0 = min_d(h0, o->h_max);
    for (int i = 0; i < n; i++) w->xs[i] = x[i] + h0 * w->k[0][i];
    if (f(t0 + h0, w->xs, w->k[1], ctx)) return DP5_ERR_RHS;
    s->n_rhs++;
    for (int i = 0; i < n; i++) w->xn[i] = w->k[1][i] - w->k[0][i];
    double d2 = wnorm(w->xn, x, n, o) / h0;
    double dm = max_d(d1, d2);
    double h1 = dm <= 1e-15 ? max_d(1e-6, h0 * 1e-3) : pow(0.01 / dm, 1.0 / 5.0);
    double h = min_d(100.0 * h0, h1);
    h = min_d(h, o->h_max);
    if (!(h > 0.0) || !isfinite(h)) h = min_d(1e-6, o->h_max);
    h = max_d(h, 4.0 * dp5_step_floor(t0 + h));
    *h_out = h;
    return DP5_OK;
}

Dp5Status dp5_integrate(dp5_rhs f, void *ctx, int n, double t0, double t_end, double *x,
                        const Dp5Options *opt, Dp5State *s, Dp5Work *w, double *t_reached)
{
    double t = t0;
    if (t_reached) *t_reached = t;
    if (n < 1 || n > DP5_MAX_DIM) return DP5_ERR_DIM;
    if (!(opt->rtol > 0.0) || !(opt->atol > 0.0) || !(opt->h_max > 0.0) || !isfinite(opt->rtol)
        || !isfinite(opt->atol) || !isfinite(opt->h_max) || opt->max_steps < 1)
        return DP5_ERR_OPTIONS;
    if (!(t_end >= t0)) return DP5_ERR_OPTIONS;
    if (t_end == t0) return DP5_OK;
    if (!all_finite(x, n)) return DP5_ERR_NONFINITE;

    /* first stage at t0: the last call's final derivative (FSAL) if the caller vouches that
     * neither x nor f changed since (s->fsal_valid), else evaluated */
    const int reuse = s->fsal_valid;
    s->fsal_valid = 0; /* set again only on success */
    if (!reuse) {
        if (f(t, x, w->k[0], ctx)) return DP5_ERR_RHS;
        s->n_rhs++;
        if (!all_finite(w->k[0], n)) return DP5_ERR_NONFINITE;
    }

    double h = s->h;
    if (!(h >= dp5_step_floor(t)) || !isfinite(h)) {
        Dp5Status st = (Dp5Status)initial_step(f, ctx, n, t, x, opt, s, w, &h);
        if (st != DP5_OK) return st;
    }
    h = min_d(h, opt->h_max);

    int last_rejected = 0, last_nonfinite = 0;
    long attempts = 0;
    double *k1 = w->k[0], *k2 = w->k[1], *k3 = w->k[2], *k4 = w->k[3], *k5 = w->k[4],
           *k6 = w->k[5], *k7 = w->k[6];
    while (t < t_end) {
        if (++attempts > opt->max_steps) {
            if (t_reached) *t_reached = t;
            return DP5_ERR_MAX_STEPS;
        }
        /* land exactly on t_end; avoid a sliver of a last step */
        double remaining = t_end - t;
        int truncated = 0;
        double h_try = h;
        if (h_try >= remaining || t + 1.01 * h_try >= t_end) {
            h_try = remaining;
            truncated = 1;
        }
        if (h_try <= 16.0 * DBL_EPSILON * max_d(fabs(t), 1.0) && !truncated) {
            if (t_reached) *t_reached = t;
            return last_nonfinite ? DP5_ERR_NONFINITE : DP5_ERR_STEP_UNDERFLOW;
        }
        const double hh = h_try;
        s->h_last = hh;
        int i;
        for (i = 0; i < n; i++) w->xs[i] = x[i] + hh * A21 * k1[i];
        if (f(t + C2 * hh, w->xs, k2, ctx)) goto rhs_fail;
        for (i = 0; i < n; i++) w->xs[i] = x[i] + hh * (A31 * k1[i] + A32 * k2[i]);
        if (f(t + C3 * hh, w->xs, k3, ctx)) goto rhs_fail;
        for (i = 0; i < n; i++) w->xs[i] = x[i] + hh * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i]);
        if (f(t + C4 * hh, w->xs, k4, ctx)) goto rhs_fail;
        for (i = 0; i < n; i++)
            w->xs[i] = x[i] + hh * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i]);
        if (f(t + C5 * hh, w->xs, k5, ctx)) goto rhs_fail;
        for (i = 0; i < n; i++)
            w->xs[i] = x[i]
                       + hh * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i]
                               + A65 * k5[i]);
        const double t_new = truncated ? t_end : t + hh;
        if (f(t + hh, w->xs, k6, ctx)) goto rhs_fail;
        for (i = 0; i < n; i++)
            w->xn[i] = x[i]
                       + hh * (B1 * k1[i] + B3 * k3[i] + B4 * k4[i] + B5 * k5[i] + B6 * k6[i]);
        if (f(t_new, w->xn, k7, ctx)) goto rhs_fail;
        s->n_rhs += 6;
        /* error estimate (into xs) */
        double err = 0.0;
        for (i = 0; i < n; i++) {
            double e = hh * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i]
                             + E7 * k7[i]);
            double sc = opt->atol + opt->rtol * max_d(fabs(x[i]), fabs(w->xn[i]));
            double r = e / sc;
            err += r * r;
        }
        err = sqrt(err / n);
        int finite = isfinite(err) && all_finite(w->xn, n) && all_finite(k7, n);
        if (!finite) {
            /* reject and shrink hard */
            s->n_rejected++;
            last_rejected = 1;
            last_nonfinite = 1;
            h = hh * DP5_FAC_MIN;
            if (truncated && h >= remaining) h = 0.5 * remaining;
            if (h <= 16.0 * DBL_EPSILON * max_d(fabs(t), 1.0)) {
                if (t_reached) *t_reached = t;
                return DP5_ERR_NONFINITE;
            }
            continue;
        }
        last_nonfinite = 0;
        /* PI controller: fac = err^(0.2 - 0.75 beta) / err_old^beta / safe, limited */
        double fac11 = pow(err, 0.2 - 0.75 * DP5_BETA);
        if (err <= 1.0) {
            double fac = fac11 / pow(s->err_old, DP5_BETA) / DP5_SAFE;
            fac = max_d(1.0 / DP5_FAC_MAX, min_d(1.0 / DP5_FAC_MIN, fac));
            double h_new = hh / fac;
            if (last_rejected) h_new = min_d(h_new, hh);
            s->err_old = max_d(err, 1e-4);
            s->n_accepted++;
            /* accept */
            for (i = 0; i < n; i++) {
                x[i] = w->xn[i];
                k1[i] = k7[i]; /* FSAL */
            }
            t = t_new;
            last_rejected = 0;
            /* a step shortened to hit t_end says nothing new about the natural step size:
             * keep the larger of the proposal and the step we meant to take */
            h = truncated ? max_d(h_new, h) : h_new;
            h = min_d(h, opt->h_max);
        } else {
            double fac = min_d(1.0 / DP5_FAC_MIN, fac11 / DP5_SAFE);
            h = hh / fac;
            s->n_rejected++;
            last_rejected = 1;
        }
    }
    s->h = h >= dp5_step_floor(t) ? h : 0.0; /* below the resolution: choose anew next time */
    s->fsal_valid = 1; /* k[0] = f(t_end, x) */
    if (t_reached) *t_reached = t;
    return DP5_OK;

rhs_fail:
    if (t_reached) *t_reached = t;
    return DP5_ERR_RHS;
}
