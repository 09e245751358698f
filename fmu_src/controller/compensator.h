/*
 * compensator.h -- the discretized PD compensator C(z) of the controller FMU (paper eq. 25-26).
 *
 * C(s) = Kd s + Kp, discretized to C(z) = (b0 z + b1) / (z + a1), i.e. the difference equation
 *     w_k = b0 e_k + b1 e_{k-1} - a1 w_{k-1}.
 * The coefficient formulas mirror robotfmu.design.pd_coefficients (Python) one for one; the
 * test tests/test_controller_fmu.py checks this FMU's compensator step response against the
 * toolkit's C(z) (scipy dlsim) to 1e-12 for every method, so the two definitions cannot drift.
 */
#ifndef ROBOTFMU_COMPENSATOR_H
#define ROBOTFMU_COMPENSATOR_H

typedef enum {
    PD_TUSTIN = 0,   /* s = (2/T)(z-1)/(z+1)                        (paper eq. 26) */
    PD_PREWARP = 1,  /* s = (w/tan(wT/2))(z-1)/(z+1), exact at w     (paper Fig. 11) */
    PD_BACKWARD = 2, /* s = (z-1)/(T z)                                               */
    PD_MATCHED = 3   /* matched pole-zero                                             */
} PdMethod;

#define PD_N_METHODS 4

typedef struct {
    double b0, b1, a1;
} PdCoefficients;

/* Coefficients of C(z) for C(s) = kd s + kp at sample period ts [s]; prewarp_omega [rad/s] is
 * used by PD_PREWARP only. Returns 0 on success, nonzero if the method is unknown or the inputs
 * do not admit the method (ts <= 0, prewarp_omega*ts/2 outside (0, pi/2), kd = 0 for matched);
 * callers range-check first and report the variable and value. */
int pd_coefficients(double kp, double kd, double ts, int method, double prewarp_omega,
                    PdCoefficients *c);

#endif
