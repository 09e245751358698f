"""ctypes binding of the C robot dynamics and integrator (fmu_src/robot, fmu_src/solver).

Compiles ``robot_dynamics.c`` + ``dopri5.c`` + a small test shim into a shared library in a
temporary directory (gcc, the FMU's warning flags) so tests and ``bench/plant_speed.py`` can call
the C code directly, without building an FMU.
"""

from __future__ import annotations

import ctypes
import subprocess
from pathlib import Path

import numpy as np

from robotfmu.builder.robot_params import RB_MAX_JOINTS  # read from the C header
from robotfmu.description import RobotDescription
from robotfmu.joint_model import rpy_to_matrix

ROOT = Path(__file__).resolve().parents[1]
FMU_SRC = ROOT / "fmu_src"

_SHIM = r"""
#include <stddef.h>
#include <string.h>
#include "robot_dynamics.h"
#include "dopri5.h"

size_t shim_sizeof_params(void) { return sizeof(RobotParams); }
size_t shim_sizeof_work(void) { return sizeof(RobotWork); }

typedef struct { const RobotParams *p; RobotWork w; double u[RB_MAX_JOINTS]; } Ctx;

static int rhs(double t, const double *x, double *dx, void *vctx)
{
    (void)t;
    Ctx *c = (Ctx *)vctx;
    int n = c->p->n;
    memcpy(dx, x + n, (size_t)n * sizeof(double));
    return rb_forward_dynamics(c->p, x, x + n, c->u, dx + n, &c->w);
}

/* x0[2n]; V[n] (no saturation); out[(n_comm + 1) * 2n]; stats[3] accepted/rejected/rhs */
int shim_simulate(const RobotParams *p, const double *x0, const double *V, double t_end,
                  int n_comm, double rtol, double atol, double h_max, double *out, long *stats)
{
    Ctx c;
    Dp5State s;
    Dp5Work w;
    Dp5Options o = {rtol, atol, h_max, 1000000};
    int n = p->n;
    double x[2 * RB_MAX_JOINTS];
    c.p = p;
    rb_input_torque(p, V, c.u);
    dp5_reset(&s);
    memcpy(x, x0, 2 * (size_t)n * sizeof(double));
    memcpy(out, x, 2 * (size_t)n * sizeof(double));
    for (int k = 0; k < n_comm; k++) {
        double t0 = t_end * k / n_comm, t1 = t_end * (k + 1) / n_comm;
        int st = dp5_integrate(rhs, &c, 2 * n, t0, t1, x, &o, &s, &w, NULL);
        if (st) return st;
        memcpy(out + (size_t)(k + 1) * 2 * n, x, 2 * (size_t)n * sizeof(double));
    }
    stats[0] = s.n_accepted;
    stats[1] = s.n_rejected;
    stats[2] = s.n_rhs;
    return 0;
}

/* rb_forward_dynamics called `count` times (benchmark) */
int shim_fd_loop(const RobotParams *p, const double *q, const double *qd, const double *u,
                 double *qdd, long count)
{
    RobotWork w;
    int rc = 0;
    for (long k = 0; k < count; k++) rc |= rb_forward_dynamics(p, q, qd, u, qdd, &w);
    return rc;
}

/* rb_mass_matrix called `count` times (benchmark) */
void shim_mm_loop(const RobotParams *p, const double *q, double *D, long count)
{
    RobotWork w;
    for (long k = 0; k < count; k++) rb_mass_matrix(p, q, D, &w);
}

/* dopri5 on a scalar test equation x' = lam x, for the integrator's own tests */
static int lin_rhs(double t, const double *x, double *dx, void *ctx)
{
    (void)t;
    const double *lam = (const double *)ctx;
    dx[0] = lam[0] * x[0] + lam[1] * x[1];
    dx[1] = lam[2] * x[0] + lam[3] * x[1];
    return 0;
}
int shim_dp5_linear(const double *A, double *x, double t0, double t1, double rtol, double atol,
                    double h_max, long max_steps, double *h_inout, long *stats)
{
    Dp5State s;
    Dp5Work w;
    Dp5Options o = {rtol, atol, h_max, max_steps};
    dp5_reset(&s);
    s.h = *h_inout;
    int st = dp5_integrate(lin_rhs, (void *)A, 2, t0, t1, x, &o, &s, &w, NULL);
    *h_inout = s.h;
    stats[0] = s.n_accepted;
    stats[1] = s.n_rejected;
    stats[2] = s.n_rhs;
    return st;
}
"""

_D = ctypes.c_double
_DA = ctypes.c_double * RB_MAX_JOINTS


class RobotParams(ctypes.Structure):
    """Mirror of ``RobotParams`` in robot_dynamics.h (size checked against the C sizeof)."""

    _fields_ = [
        ("n", ctypes.c_int),
        ("coulomb_friction", ctypes.c_bool),
        ("gravity", _D * 3),
        ("xyz", (_D * 3) * RB_MAX_JOINTS),
        ("rpy", (_D * 3) * RB_MAX_JOINTS),
        ("axis", (_D * 3) * RB_MAX_JOINTS),
        ("E", (_D * 9) * RB_MAX_JOINTS),
        ("ax", (_D * 3) * RB_MAX_JOINTS),
        ("m", _DA),
        ("r", (_D * 3) * RB_MAX_JOINTS),
        ("I", (_D * 6) * RB_MAX_JOINTS),
        ("G", _DA),
        ("Jm", _DA),
        ("Bm", _DA),
        ("Tc_pos", _DA),
        ("Tc_neg", _DA),
        ("Km", _DA),
        ("Kb", _DA),
        ("R", _DA),
        ("V_max", _DA),
        ("Ez", (_D * 9) * RB_MAX_JOINTS),
        ("xyz_z", (_D * 3) * RB_MAX_JOINTS),
        ("r_z", (_D * 3) * RB_MAX_JOINTS),
        ("I_z", (_D * 6) * RB_MAX_JOINTS),
        ("Jo", (_D * 9) * RB_MAX_JOINTS),
        ("mr", (_D * 3) * RB_MAX_JOINTS),
        ("Jr", _DA),
        ("damp", _DA),
    ]


def params_from_description(robot: RobotDescription, coulomb: bool = False) -> RobotParams:
    """RobotParams holding the numbers of a robot description, with the derived placement
    rotations E and unit axes ax computed in numpy (the C rb_params_prepare is checked against
    them in test_c_dynamics.py); the other derived constants are set by ``rb_params_derive``,
    which every :class:`CRobotLib` call runs first."""
    p = RobotParams()
    n = robot.n
    p.n = n
    p.coulomb_friction = coulomb
    p.gravity[:] = [float(g) for g in robot.gravity]
    for j in range(n):
        p.xyz[j][:] = [float(c) for c in robot.joint_xyz[j]]
        p.rpy[j][:] = [float(c) for c in robot.joint_rpy[j]]
        p.axis[j][:] = [float(c) for c in robot.joint_axis[j]]
        p.ax[j][:] = [float(c) for c in robot.joint_axis[j]]
        p.E[j][:] = [float(c) for c in rpy_to_matrix(robot.joint_rpy[j]).ravel()]
    fields = {
        "m": robot.mass,
        "G": robot.gear_ratio,
        "Jm": robot.motor_inertia,
        "Bm": robot.viscous_friction,
        "Tc_pos": robot.coulomb_friction_pos,
        "Tc_neg": robot.coulomb_friction_neg,
        "Km": robot.torque_constant,
        "Kb": robot.back_emf_constant,
        "R": robot.resistance,
        "V_max": robot.voltage_limit,
    }
    for name, values in fields.items():
        arr = getattr(p, name)
        for j in range(n):
            arr[j] = float(values[j])
    for j in range(n):
        p.r[j][:] = [float(c) for c in robot.com[j]]
        p.I[j][:] = [float(c) for c in robot.inertia[j]]
    return p


def _ptr(a: np.ndarray):
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


class CRobotLib:
    """The compiled C library with numpy-friendly wrappers."""

    def __init__(self, path: Path) -> None:
        self.lib = ctypes.CDLL(str(path))
        self.lib.shim_sizeof_params.restype = ctypes.c_size_t
        self.lib.shim_sizeof_work.restype = ctypes.c_size_t
        if self.lib.shim_sizeof_params() != ctypes.sizeof(RobotParams):
            raise RuntimeError(
                f"ctypes RobotParams has {ctypes.sizeof(RobotParams)} bytes, "
                f"C has {self.lib.shim_sizeof_params()}: update tests/_robot_clib.py"
            )
        self.work = ctypes.create_string_buffer(int(self.lib.shim_sizeof_work()))
        for name in ("rb_forward_dynamics", "rb_forward_dynamics_stick", "rb_ldlt",
                     "rb_params_prepare",
                     "shim_simulate", "shim_fd_loop"):  # fmt: skip
            getattr(self.lib, name).restype = ctypes.c_int
        self.lib.shim_dp5_linear.restype = ctypes.c_int

    def _p(self, p: RobotParams):
        """p by reference, its derived constants (rb_params_derive) brought up to date: a test
        may have changed a parameter since."""
        self.lib.rb_params_derive(ctypes.byref(p))
        return ctypes.byref(p)

    def rne(self, p: RobotParams, q, qd=None, qdd=None) -> np.ndarray:
        q = np.ascontiguousarray(q, float)
        tau = np.zeros(p.n)
        qd_a = None if qd is None else np.ascontiguousarray(qd, float)
        qdd_a = None if qdd is None else np.ascontiguousarray(qdd, float)
        args = [None if v is None else _ptr(v) for v in (qd_a, qdd_a)]
        self.lib.rb_rne(self._p(p), _ptr(q), args[0], args[1], _ptr(tau), self.work)
        return tau

    def inverse_dynamics(self, p: RobotParams, q, qd, qdd) -> np.ndarray:
        q, qd, qdd = (np.ascontiguousarray(v, float) for v in (q, qd, qdd))
        u = np.zeros(p.n)
        self.lib.rb_inverse_dynamics(self._p(p), _ptr(q), _ptr(qd), _ptr(qdd), _ptr(u), self.work)
        return u

    def mass_matrix(self, p: RobotParams, q) -> np.ndarray:
        q = np.ascontiguousarray(q, float)
        D = np.zeros((p.n, p.n))
        self.lib.rb_mass_matrix(self._p(p), _ptr(q), _ptr(D), self.work)
        return D

    def bias(self, p: RobotParams, q, qd) -> np.ndarray:
        q, qd = (np.ascontiguousarray(v, float) for v in (q, qd))
        h = np.zeros(p.n)
        self.lib.rb_bias(self._p(p), _ptr(q), _ptr(qd), _ptr(h), self.work)
        return h

    def forward_dynamics(self, p: RobotParams, q, qd, u) -> np.ndarray:
        q, qd, u = (np.ascontiguousarray(v, float) for v in (q, qd, u))
        qdd = np.zeros(p.n)
        rc = self.lib.rb_forward_dynamics(
            self._p(p), _ptr(q), _ptr(qd), _ptr(u), _ptr(qdd), self.work
        )
        if rc:
            raise ArithmeticError(f"rb_forward_dynamics: D not positive definite (pivot {rc})")
        return qdd

    def forward_dynamics_stick(self, p: RobotParams, q, qd, u, v_stick: float):
        """rb_forward_dynamics_stick: (qdd, link-side friction f)."""
        q, qd, u = (np.ascontiguousarray(v, float) for v in (q, qd, u))
        qdd, f = np.zeros(p.n), np.zeros(p.n)
        rc = self.lib.rb_forward_dynamics_stick(
            self._p(p), _ptr(q), _ptr(qd), _ptr(u), _D(v_stick), _ptr(qdd), _ptr(f),
            self.work,
        )  # fmt: skip
        if rc:
            raise ArithmeticError(f"rb_forward_dynamics_stick: D not positive definite ({rc})")
        return qdd, f

    def input_torque(self, p: RobotParams, V) -> np.ndarray:
        V = np.ascontiguousarray(V, float)
        u = np.zeros(p.n)
        self.lib.rb_input_torque(self._p(p), _ptr(V), _ptr(u))
        return u

    def motor_current(self, p: RobotParams, V, qd) -> np.ndarray:
        V, qd = (np.ascontiguousarray(v, float) for v in (V, qd))
        i = np.zeros(p.n)
        self.lib.rb_motor_current(self._p(p), _ptr(V), _ptr(qd), _ptr(i))
        return i

    def load_torque(self, p: RobotParams, i, qd, qdd) -> np.ndarray:
        i, qd, qdd = (np.ascontiguousarray(v, float) for v in (i, qd, qdd))
        tau = np.zeros(p.n)
        self.lib.rb_load_torque(self._p(p), _ptr(i), _ptr(qd), _ptr(qdd), _ptr(tau))
        return tau

    def simulate(
        self, p: RobotParams, x0, V, t_end: float, n_comm: int, rtol=1e-10, atol=1e-12, h_max=0.1
    ) -> tuple[np.ndarray, np.ndarray]:
        """DOPRI5 over n_comm equal communication steps, constant V: states (n_comm+1, 2n)."""
        x0, V = (np.ascontiguousarray(v, float) for v in (x0, V))
        out = np.zeros((n_comm + 1, 2 * p.n))
        stats = (ctypes.c_long * 3)()
        rc = self.lib.shim_simulate(
            self._p(p), _ptr(x0), _ptr(V), _D(t_end), n_comm, _D(rtol), _D(atol),
            _D(h_max), _ptr(out), stats,
        )  # fmt: skip
        if rc:
            raise RuntimeError(f"dp5_integrate failed with status {rc}")
        return out, np.array(stats[:])

    def dp5_linear(self, A, x0, t0, t1, rtol, atol, h_max, max_steps=100000, h0=0.0):
        """Integrate x' = A x (2x2) with dopri5: (status, x, h_next, stats)."""
        A = np.ascontiguousarray(A, float).ravel()
        x = np.ascontiguousarray(x0, float).copy()
        h = _D(h0)
        stats = (ctypes.c_long * 3)()
        rc = self.lib.shim_dp5_linear(
            _ptr(A), _ptr(x), _D(t0), _D(t1), _D(rtol), _D(atol), _D(h_max),
            ctypes.c_long(max_steps), ctypes.byref(h), stats,
        )  # fmt: skip
        return rc, x, h.value, np.array(stats[:])

    def prepare(self, p: RobotParams) -> int:
        """rb_params_prepare on p (in place): E and ax from rpy and axis; 0 or joint + 1."""
        return int(self.lib.rb_params_prepare(ctypes.byref(p)))

    def mm_loop(self, p: RobotParams, q, count: int) -> None:
        q = np.ascontiguousarray(q, float)
        D = np.zeros((p.n, p.n))
        self.lib.shim_mm_loop(self._p(p), _ptr(q), _ptr(D), ctypes.c_long(count))

    def fd_loop(self, p: RobotParams, q, qd, u, count: int) -> None:
        q, qd, u = (np.ascontiguousarray(v, float) for v in (q, qd, u))
        qdd = np.zeros(p.n)
        self.lib.shim_fd_loop(
            self._p(p), _ptr(q), _ptr(qd), _ptr(u), _ptr(qdd), ctypes.c_long(count)
        )


def build_clib(out_dir: Path, opt: str | None = None) -> CRobotLib:
    """Compile the C dynamics + integrator + shim into out_dir and load it; with the FMUs'
    optimization level and -ffp-contract=off (:data:`robotfmu.builder.platforms.COMMON_CFLAGS`)
    unless ``opt`` names another level."""
    from robotfmu.builder.platforms import COMMON_CFLAGS

    fmu_flags = [f for f in COMMON_CFLAGS if f.startswith(("-O", "-ffp-contract"))]
    if opt is not None:
        fmu_flags = [opt if f.startswith("-O") else f for f in fmu_flags]
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    shim = out_dir / "shim.c"
    shim.write_text(_SHIM)
    lib = out_dir / "librobot_dyn.so"
    cmd = [
        "gcc", "-std=c99", *fmu_flags, "-Wall", "-Wextra", "-Werror", "-fPIC", "-shared",
        f"-I{FMU_SRC / 'robot'}", f"-I{FMU_SRC / 'solver'}",
        str(FMU_SRC / "robot" / "robot_dynamics.c"), str(FMU_SRC / "solver" / "dopri5.c"),
        str(shim), "-o", str(lib), "-lm",
    ]  # fmt: skip
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode:
        raise RuntimeError(f"gcc failed:\n{' '.join(cmd)}\n{res.stderr}")
    return CRobotLib(lib)
