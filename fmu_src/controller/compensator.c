/*
 * compensator.c -- coefficients of the discretized PD compensator C(z) (see compensator.h).
 *
 * The formulas come from the generated pd_formulas.h (robotfmu.design.discretize.PD_FORMULAS,
 * the same expressions robotfmu.design.pd_coefficients evaluates, with their admissibility
 * checks PD_CONDITIONS and the dispatch pd_formula); this file only checks the common inputs.
 */
#include "compensator.h"

#include <math.h>

int pd_coefficients(double kp, double kd, double ts, int method, double prewarp_omega,
                    PdCoefficients *c)
{
    if (!(ts > 0.0) || !isfinite(ts) || !isfinite(kp) || !isfinite(kd)) return 1;
    return pd_formula(method, kp, kd, ts, prewarp_omega, &c->b0, &c->b1, &c->a1);
}
