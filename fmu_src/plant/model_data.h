/*
 * model_data.h -- private, pointer-free state of the plant FMU (see fmu_src/fmi/fmu.h).
 *
 * An FMU state snapshot is a plain copy of InstanceState, which embeds this struct: the
 * continuous state x = [q, q'], the integrator's step size, controller memory and last
 * derivative (Dp5Work.k[0], first-same-as-last across communication steps), so a run continued
 * from a restored snapshot takes the very same steps; and the parameters derived at
 * initialization.  The robot work arrays are scratch.
 */
#ifndef ROBOTFMU_PLANT_MODEL_DATA_H
#define ROBOTFMU_PLANT_MODEL_DATA_H

#include <stdbool.h>

#include "dopri5.h"
#include "robot_dynamics.h"

typedef struct {
    /* derived from parameters (model_initialize / model_parameters_changed) */
    RobotParams p;
    Dp5Options ode_opt; /* rtol, atol, h_max */
    int enc_counts;     /* encoder counts per motor revolution, 0 = ideal */
    double v_stick;     /* Coulomb stick band [rad/s] (see plant_model.c) */

    /* continuous state and integrator memory */
    double x[2 * RB_MAX_JOINTS]; /* [q (rad), q' (rad/s)] */
    Dp5State ode;                /* next step size, PI memory, statistics */

    /* input held over the current communication step (ZOH), after the amplifier */
    double V_applied[RB_MAX_JOINTS]; /* saturated voltage [V] */
    double u[RB_MAX_JOINTS];         /* diag(G Km / R) V_applied [N.m] */
    double u_fsal[RB_MAX_JOINTS];    /* u of the last integration (FSAL valid while equal) */

    /* scratch */
    int rhs_fail;         /* pivot (j+1) of the last failed LDL^T in the RHS, 0 if none */
    int dyn_valid;        /* work holds D's factor and h at x_dyn (plant_rhs, no Coulomb) */
    double x_dyn[2 * RB_MAX_JOINTS];
    double qdd[RB_MAX_JOINTS];
    double f_rhs[RB_MAX_JOINTS]; /* friction acting at the last right-hand-side evaluation */
    double i[RB_MAX_JOINTS];
    double D[RB_MAX_JOINTS * RB_MAX_JOINTS];
    RobotWork work;
    Dp5Work ode_work; /* stages; k[0] carries f(x) into the next step when ode.fsal_valid */
} ModelData;

#endif /* ROBOTFMU_PLANT_MODEL_DATA_H */
