/*
 * model_data.h -- private, pointer-free state of the controller FMU (see fmu_src/fmi/fmu.h).
 *
 * An FMU state snapshot is a plain copy of InstanceState, which embeds this struct: everything
 * here is plain data (no pointers), so get/set FMU state round-trips exactly.
 */
#ifndef ROBOTFMU_CONTROLLER_MODEL_DATA_H
#define ROBOTFMU_CONTROLLER_MODEL_DATA_H

#include <stdbool.h>

#include "compensator.h"
#include "robot_dynamics.h"

typedef struct {
    /* derived from parameters (model_initialize / model_parameters_changed) */
    RobotParams nominal; /* the controller's nominal model: its own robot-description params */
    RobotWork work;      /* scratch for the dynamics calls (no information between calls) */
    PdCoefficients pd;   /* C(z) = (b0 z + b1)/(z + a1) */
    double ts;           /* sample period T_s [s] in use */

    /* discrete state, advanced once per tick by model_sample_commit */
    bool have_prev;               /* a tick has been committed (backward difference available) */
    double q_prev[N_JOINTS];      /* q_{k-1} [rad] */
    double e_prev[N_JOINTS];      /* e_{k-1} [rad] */
    double w_prev[N_JOINTS];      /* w_{k-1} = (C(z) e)_{k-1} [rad/s2] */
    double V_prev[N_JOINTS];      /* saturated command of tick k-1 [V] (computation delay) */
    double integral[N_JOINTS];    /* PID baseline: sum of Ts e_i up to tick k-1 [rad.s] */

    /* results of model_sample_evaluate for the pending tick (committed by model_sample_commit) */
    double q_now[N_JOINTS];
    double e_now[N_JOINTS];
    double w_now[N_JOINTS];
    double V_cmd[N_JOINTS];       /* saturated command of tick k, before the delay */
    double integral_now[N_JOINTS];
} ModelData;

#endif
