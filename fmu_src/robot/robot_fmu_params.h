/*
 * robot_fmu_params.h -- RobotParams from the robot-description FMU parameters (the joint
 * placements px{j} py{j} pz{j} roll{j} pitch{j} yaw{j}, axes ax{j} ay{j} az{j}, m{j}, rx{j},
 * Ixx{j}, G{j}, Km{j}, ..., gravity_x, coulomb_friction), shared by the plant and the controller
 * FMU.  Needs the generated fmu_vars.h (VR_<family>(j), N_JOINTS).
 */
#ifndef ROBOTFMU_ROBOT_FMU_PARAMS_H
#define ROBOTFMU_ROBOT_FMU_PARAMS_H

#include <stddef.h>

#include "robot_dynamics.h"

/* Fill p (n = N_JOINTS) from values[vr] (every variable's value indexed by value reference),
 * with its derived members (rb_params_prepare): the one function that turns FMU values into
 * RobotParams (also after an FMU state is restored). */
void rb_params_from_values(RobotParams *p, const double *values);

/* Physical consistency of a parameter set (beyond per-variable ranges): gear ratio nonzero,
 * R > 0, Km > 0, Kb >= 0, m >= 0, Jm >= 0, Bm >= 0, Tc_pos >= 0, Tc_neg <= 0, V_max > 0, every
 * value finite, every joint axis nonzero, every link inertia positive semi-definite.  Returns 0 if fine; otherwise writes a
 * message naming the FMU variable and its value into msg (size len) and returns nonzero. */
int rb_params_check(const RobotParams *p, char *msg, size_t len);

#endif /* ROBOTFMU_ROBOT_FMU_PARAMS_H */
