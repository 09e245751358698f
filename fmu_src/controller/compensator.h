/*
 * compensator.h -- the discretized PD compensator C(z) of the controller FMU (paper eq. 25-26).
 *
 * C(s) = Kd s + Kp, discretized to C(z) = (b0 z + b1) / (z + a1), i.e. the difference equation
 *     w_k = b0 e_k + b1 e_{k-1} - a1 w_{k-1}.
 * The coefficient formulas are not written here: the builder generates pd_formulas.h from
 * robotfmu.design.discretize.PD_FORMULAS, the one definition that robotfmu.design.pd_coefficients
 * evaluates too (methods in the order of robotfmu.design.METHODS: 0 tustin (paper eq. 26),
 * 1 prewarp (Fig. 11), 2 backward, 3 matched).
 */
#ifndef ROBOTFMU_COMPENSATOR_H
#define ROBOTFMU_COMPENSATOR_H

#include "pd_formulas.h" /* generated: PdMethod (PD_TUSTIN ...), PD_N_METHODS, the formulas */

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
