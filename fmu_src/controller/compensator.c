/*
 * compensator.c -- coefficients of the discretized PD compensator C(z) (see compensator.h).
 *
 * One definition, two implementations: these formulas mirror robotfmu.design.pd_coefficients
 * line for line, and tests/test_controller_fmu.py checks the FMU's compensator step response
 * against the toolkit's C(z) to 1e-12 for every method.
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
    case PD_TUSTIN: {
        const double k = 2.0 / ts; /* s -> k (z - 1)/(z + 1) */
        c->b0 = kp + k * kd;
        c->b1 = kp - k * kd;
        c->a1 = 1.0;
        return 0;
    }
    case PD_PREWARP: {
        if (!(prewarp_omega > 0.0) || !(prewarp_omega * ts < M_PI)) return 1;
        const double k = prewarp_omega / tan(prewarp_omega * ts / 2.0); /* s -> k (z-1)/(z+1) */
        c->b0 = kp + k * kd;
        c->b1 = kp - k * kd;
        c->a1 = 1.0;
        return 0;
    }
    case PD_BACKWARD: {
        /* s -> (z - 1)/(ts z) */
        c->b0 = kp + kd / ts;
        c->b1 = -kd / ts;
        c->a1 = 0.0;
        return 0;
    }
    case PD_MATCHED: {
        /* the finite zero s = -kp/kd -> z = alpha = exp(-(kp/kd) ts); the pole at s = infinity
         * (C is improper) -> z = 0 (not z = -1, which would cancel the ZOH plant's zero at -1
         * like Tustin); gain matched at low frequency, C(1) = C(0) = kp:
         * C(z) = k (z - alpha)/z, k = kp/(1 - alpha). */
        if (!(kd > 0.0) || !(kp > 0.0)) return 1;
        const double alpha = exp(-(kp / kd) * ts);
        const double k = kp / (1.0 - alpha);
        c->b0 = k;
        c->b1 = -k * alpha;
        c->a1 = 0.0;
        return 0;
    }
    default:
        return 1;
    }
}
