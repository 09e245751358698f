/*
 * robot_fmu_params.c -- RobotParams from FMU parameter values.  See robot_fmu_params.h.
 */
#include "robot_fmu_params.h"

#include <math.h>
#include <stdio.h>

#include "fmu.h" /* the generated fmu_vars.h: VR_<name>, VR_<family>(j), N_JOINTS */

#if N_JOINTS > RB_MAX_JOINTS
#error "N_JOINTS exceeds RB_MAX_JOINTS"
#endif

void rb_params_from_values(RobotParams *p, const double *v)
{
    p->n = N_JOINTS;
    p->coulomb_friction = v[VR_coulomb_friction] != 0.0;
    p->gravity[0] = v[VR_gravity_x];
    p->gravity[1] = v[VR_gravity_y];
    p->gravity[2] = v[VR_gravity_z];
    for (int j = 0; j < N_JOINTS; j++) {
        p->xyz[j][0] = v[VR_px(j)];
        p->xyz[j][1] = v[VR_py(j)];
        p->xyz[j][2] = v[VR_pz(j)];
        p->rpy[j][0] = v[VR_roll(j)];
        p->rpy[j][1] = v[VR_pitch(j)];
        p->rpy[j][2] = v[VR_yaw(j)];
        p->axis[j][0] = v[VR_ax(j)];
        p->axis[j][1] = v[VR_ay(j)];
        p->axis[j][2] = v[VR_az(j)];
        p->m[j] = v[VR_m(j)];
        p->r[j][0] = v[VR_rx(j)];
        p->r[j][1] = v[VR_ry(j)];
        p->r[j][2] = v[VR_rz(j)];
        p->I[j][0] = v[VR_Ixx(j)];
        p->I[j][1] = v[VR_Iyy(j)];
        p->I[j][2] = v[VR_Izz(j)];
        p->I[j][3] = v[VR_Ixy(j)];
        p->I[j][4] = v[VR_Iyz(j)];
        p->I[j][5] = v[VR_Ixz(j)];
        p->G[j] = v[VR_G(j)];
        p->Jm[j] = v[VR_Jm(j)];
        p->Bm[j] = v[VR_Bm(j)];
        p->Tc_pos[j] = v[VR_Tc_pos(j)];
        p->Tc_neg[j] = v[VR_Tc_neg(j)];
        p->Km[j] = v[VR_Km(j)];
        p->Kb[j] = v[VR_Kb(j)];
        p->R[j] = v[VR_R(j)];
        p->V_max[j] = v[VR_V_max(j)];
    }
    for (int j = N_JOINTS; j < RB_MAX_JOINTS; j++) { /* keep unused slots defined */
        for (int k = 0; k < 3; k++) p->xyz[j][k] = p->rpy[j][k] = p->axis[j][k] = p->ax[j][k] = 0.0;
        p->axis[j][2] = p->ax[j][2] = 1.0;
        for (int k = 0; k < 9; k++) p->E[j][k] = k % 4 == 0 ? 1.0 : 0.0;
        p->m[j] = 0.0;
        p->r[j][0] = p->r[j][1] = p->r[j][2] = 0.0;
        for (int k = 0; k < 6; k++) p->I[j][k] = 0.0;
        p->G[j] = 1.0;
        p->Jm[j] = p->Bm[j] = p->Tc_pos[j] = p->Tc_neg[j] = 0.0;
        p->Km[j] = p->Kb[j] = 0.0;
        p->R[j] = p->V_max[j] = 1.0;
    }
    /* E, ax from rpy, axis; a zero or non-finite axis is reported by rb_params_check */
    (void)rb_params_prepare(p);
}

#define FAIL(...)                              \
    do {                                       \
        if (msg && len) snprintf(msg, len, __VA_ARGS__); \
        return 1;                              \
    } while (0)

int rb_params_check(const RobotParams *p, char *msg, size_t len)
{
    if (p->n < 1 || p->n > RB_MAX_JOINTS) FAIL("number of joints %d outside 1..%d", p->n, RB_MAX_JOINTS);
    static const char *gname[3] = {"gravity_x", "gravity_y", "gravity_z"};
    for (int k = 0; k < 3; k++)
        if (!isfinite(p->gravity[k])) FAIL("%s = %g: must be finite", gname[k], p->gravity[k]);
    for (int j = 0; j < p->n; j++) {
        const int J = j + 1;
        const struct { const char *name; double value; } fin[] = {
            {"px", p->xyz[j][0]}, {"py", p->xyz[j][1]}, {"pz", p->xyz[j][2]},
            {"roll", p->rpy[j][0]}, {"pitch", p->rpy[j][1]}, {"yaw", p->rpy[j][2]},
            {"ax", p->axis[j][0]}, {"ay", p->axis[j][1]}, {"az", p->axis[j][2]},
            {"m", p->m[j]}, {"rx", p->r[j][0]},
            {"ry", p->r[j][1]}, {"rz", p->r[j][2]}, {"Ixx", p->I[j][0]}, {"Iyy", p->I[j][1]},
            {"Izz", p->I[j][2]}, {"Ixy", p->I[j][3]}, {"Iyz", p->I[j][4]}, {"Ixz", p->I[j][5]},
            {"G", p->G[j]}, {"Jm", p->Jm[j]}, {"Bm", p->Bm[j]}, {"Tc_pos", p->Tc_pos[j]},
            {"Tc_neg", p->Tc_neg[j]}, {"Km", p->Km[j]}, {"Kb", p->Kb[j]}, {"R", p->R[j]},
            {"V_max", p->V_max[j]},
        };
        for (size_t k = 0; k < sizeof fin / sizeof fin[0]; k++)
            if (!isfinite(fin[k].value)) FAIL("%s%d = %g: must be finite", fin[k].name, J, fin[k].value);
        const double *a = p->axis[j];
        if (!(a[0] * a[0] + a[1] * a[1] + a[2] * a[2] > 1e-24))
            FAIL("ax%d = %g, ay%d = %g, az%d = %g: the axis of joint %d must be a nonzero vector",
                 J, a[0], J, a[1], J, a[2], J);
        if (p->G[j] == 0.0) FAIL("G%d = %g: a gear ratio must not be zero", J, p->G[j]);
        if (!(p->R[j] > 0.0)) FAIL("R%d = %g: an armature resistance must be > 0", J, p->R[j]);
        if (!(p->Km[j] > 0.0)) FAIL("Km%d = %g: a torque constant must be > 0", J, p->Km[j]);
        if (p->Kb[j] < 0.0) FAIL("Kb%d = %g: a back-EMF constant must be >= 0", J, p->Kb[j]);
        if (p->m[j] < 0.0) FAIL("m%d = %g: a mass must be >= 0", J, p->m[j]);
        if (p->Jm[j] < 0.0) FAIL("Jm%d = %g: a motor inertia must be >= 0", J, p->Jm[j]);
        if (p->Bm[j] < 0.0) FAIL("Bm%d = %g: viscous friction must be >= 0", J, p->Bm[j]);
        if (p->Tc_pos[j] < 0.0) FAIL("Tc_pos%d = %g: must be >= 0", J, p->Tc_pos[j]);
        if (p->Tc_neg[j] > 0.0) FAIL("Tc_neg%d = %g: must be <= 0", J, p->Tc_neg[j]);
        if (!(p->V_max[j] > 0.0)) FAIL("V_max%d = %g: a voltage limit must be > 0", J, p->V_max[j]);
        /* inertia about the COM positive semi-definite: all principal minors >= 0 (with a
         * relative tolerance for rounding) */
        const double *I = p->I[j];
        double s = fabs(I[0]) + fabs(I[1]) + fabs(I[2]) + fabs(I[3]) + fabs(I[4]) + fabs(I[5]);
        double tol1 = 1e-12 * s, tol2 = 1e-12 * s * s, tol3 = 1e-12 * s * s * s;
        double m2a = I[0] * I[1] - I[3] * I[3], m2b = I[1] * I[2] - I[4] * I[4],
               m2c = I[0] * I[2] - I[5] * I[5];
        double det = I[0] * (I[1] * I[2] - I[4] * I[4]) - I[3] * (I[3] * I[2] - I[4] * I[5])
                     + I[5] * (I[3] * I[4] - I[1] * I[5]);
        if (I[0] < -tol1 || I[1] < -tol1 || I[2] < -tol1 || m2a < -tol2 || m2b < -tol2
            || m2c < -tol2 || det < -tol3)
            FAIL("link %d inertia (Ixx%d = %g, Iyy%d = %g, Izz%d = %g, Ixy%d = %g, Iyz%d = %g, "
                 "Ixz%d = %g) is not positive semi-definite",
                 J, J, I[0], J, I[1], J, I[2], J, I[3], J, I[4], J, I[5]);
    }
    return 0;
}
