/*
 * dopri5.h -- adaptive Dormand-Prince 5(4) explicit Runge-Kutta integrator.
 *
 * Fifth-order solution propagated (local extrapolation), embedded fourth-order error estimate,
 * first-same-as-last (the derivative at the end of an accepted step is the first stage of the
 * next one), mixed error norm
 *     err = sqrt( mean_i ( e_i / (atol + rtol * max(|x_i|, |x_new_i|)) )^2 ),
 * step accepted when err <= 1, new step size by the PI controller of Hairer, Norsett & Wanner
 * (Solving ODEs I, sec. II.4, beta = 0.04, safety 0.9, factor limited to [0.2, 10]), capped at
 * h_max.  dp5_integrate advances exactly to t_end (the last step is shortened to land on it).
 *
 * All memory is in caller-owned, pointer-free structs (Dp5State carries the step size and the
 * controller memory across calls, Dp5Work the stages; with fsal_valid its k[0] carries the last
 * derivative into the next call -- keep both in the model data so they are part of an FMU state
 * snapshot).  No allocation, no global state.  C99.
 */
#ifndef ROBOTFMU_DOPRI5_H
#define ROBOTFMU_DOPRI5_H

#define DP5_MAX_DIM 16

/* Right-hand side dx = f(t, x); return 0 on success, nonzero to abort the integration. */
typedef int (*dp5_rhs)(double t, const double *x, double *dx, void *ctx);

typedef struct {
    double rtol;    /* relative tolerance (> 0) */
    double atol;    /* absolute tolerance (> 0) */
    double h_max;   /* maximum internal step (> 0) */
    long max_steps; /* maximum attempted steps per dp5_integrate call (> 0) */
} Dp5Options;

typedef struct {
    double h;       /* step size to try next; <= 0: choose an initial step automatically */
    double err_old; /* PI controller memory (error of the last accepted step) */
    double h_last;  /* diagnostic: the step size last attempted */
    int fsal_valid; /* Dp5Work.k[0] holds f(t, x) at the end of the last successful call; the
                       caller clears it when x or the right-hand side (inputs, parameters)
                       changes, dp5_reset clears it */
    /* statistics, cumulative */
    long n_accepted, n_rejected, n_rhs;
} Dp5State;

typedef struct {
    double k[7][DP5_MAX_DIM];
    double xs[DP5_MAX_DIM];
    double xn[DP5_MAX_DIM];
} Dp5Work;

typedef enum {
    DP5_OK = 0,
    DP5_ERR_DIM,            /* n outside 1..DP5_MAX_DIM */
    DP5_ERR_OPTIONS,        /* rtol, atol, h_max or max_steps not positive / not finite */
    DP5_ERR_RHS,            /* the right-hand side returned nonzero */
    DP5_ERR_NONFINITE,      /* the state or its derivative became NaN/Inf */
    DP5_ERR_STEP_UNDERFLOW, /* step size fell below the resolution of t */
    DP5_ERR_MAX_STEPS       /* more than max_steps attempts in one call */
} Dp5Status;

/* The smallest step size resolvable at time t: 16 eps max(|t|, 1). A step size kept in Dp5State
 * below it (e.g. after a sliver of a communication step) is discarded: the next call picks an
 * initial step anew. */
double dp5_step_floor(double t);

/* Reset the stepper memory (next call picks an initial step). */
void dp5_reset(Dp5State *s);

/* Integrate x' = f(t, x) from t0 to t_end (t_end >= t0) in place.  On error x holds the last
 * accepted state and *t_reached (if non-NULL) its time. */
Dp5Status dp5_integrate(dp5_rhs f, void *ctx, int n, double t0, double t_end, double *x,
                        const Dp5Options *opt, Dp5State *s, Dp5Work *w, double *t_reached);

/* Human-readable reason for a status. */
const char *dp5_status_string(Dp5Status st);

#endif /* ROBOTFMU_DOPRI5_H */
