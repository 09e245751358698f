/*
 * reference.h -- the controller's internal reference generator: a rest-to-rest quintic per joint.
 */
#ifndef ROBOTFMU_REFERENCE_H
#define ROBOTFMU_REFERENCE_H

/* Rest-to-rest quintic from q0 (t <= t0) to q1 (t >= t0 + duration), zero velocity and
 * acceleration at both ends: q = q0 + (q1 - q0)(10 s^3 - 15 s^4 + 6 s^5), s = (t - t0)/duration.
 * Held at q1 after the end. duration must be > 0 (checked by the caller). */
void quintic_reference(double t, double q0, double q1, double t0, double duration, double *q,
                       double *qd, double *qdd);

#endif
