/*
 * reference.c -- rest-to-rest quintic reference (see reference.h).
 */
#include "reference.h"

void quintic_reference(double t, double q0, double q1, double t0, double duration, double *q,
                       double *qd, double *qdd)
{
    const double dq = q1 - q0;
    const double s = (t - t0) / duration;
    if (s <= 0.0) {
        *q = q0;
        *qd = 0.0;
        *qdd = 0.0;
        return;
    }
    if (s >= 1.0) {
        *q = q1;
        *qd = 0.0;
        *qdd = 0.0;
        return;
    }
    const double s2 = s * s, s3 = s2 * s;
    *q = q0 + dq * s3 * (10.0 + s * (-15.0 + 6.0 * s));
    *qd = dq * s2 * (30.0 + s * (-60.0 + 30.0 * s)) / duration;
    *qdd = dq * s * (60.0 + s * (-180.0 + 120.0 * s)) / (duration * duration);
}
