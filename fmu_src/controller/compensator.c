/*
 * compensator.c -- coefficients of the discretized PD compensator C(z) (see compensator.h).
 *
 * The formulas come from the generated pd_formulas.h (robotfmu.design.discretize.PD_FORMULAS,
 * the same expressions robotfmu.design.pd_coefficients evaluates); this file only checks that
 * the inputs admit the method and dispatches.
 */
#include "compensator.h"

#include <math.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

int pd_coefficients(double kp, double kd, double ts, int method, double prewarp_omega,
                    PdCoefficients *c)
{
    if (!(ts > 0.0) || !isfinite(ts) || !isfinite(kp) || !isfinite(kd)) return 1;
    switch (method) {
    case PD_TUSTIN:
        pd_formula_tustin(kp, kd, ts, 0.0, &c->b0, &c->b1, &c->a1);
        return 0;
    case PD_PREWARP:
        if (!(prewarp_omega > 0.0) || !(prewarp_omega * ts < M_PI)) return 1;
        pd_formula_prewarp(kp, kd, ts, prewarp_omega, &c->b0, &c->b1, &c->a1);
        return 0;
    case PD_BACKWARD:
        pd_formula_backward(kp, kd, ts, 0.0, &c->b0, &c->b1, &c->a1);
        return 0;
    case PD_MATCHED:
        if (!(kd > 0.0) || !(kp > 0.0)) return 1;
        pd_formula_matched(kp, kd, ts, 0.0, &c->b0, &c->b1, &c->a1);
        return 0;
    default:
        return 1;
    }
}
