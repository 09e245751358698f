"""The C rigid-body dynamics (fmu_src/robot) against Pinocchio in the same run:

    python bench/dynamics_vs_pinocchio.py [--robots puma560 ur5 panda] [--count 200000] [--repeat 5]

Per robot, the same states, best of ``--repeat``:

* mass matrix: C ``rb_mass_matrix`` (composite-rigid-body algorithm + motor inertia) against
  ``pinocchio.crba`` (with ``armature`` = G^2 Jm);
* forward dynamics: C ``rb_forward_dynamics`` (CRBA + one Newton-Euler bias pass + LDL^T)
  against ``pinocchio.aba`` (articulated-body algorithm, armature set, torque u - b qd).

The C code runs in a C loop (``shim_*_loop`` in tests/_robot_clib.py, no call overhead);
Pinocchio from a Python loop, so its time includes the binding's per-call overhead. That
overhead is estimated by the same call on a one-joint model (``pin.crba``/``pin.aba`` on a
single revolute joint) and also reported subtracted ("net"). The URDF Pinocchio loads is the
one the description was converted from (ur5, panda) or written back from it
(``robotfmu.urdf.write_urdf``, puma560). Both give the same numbers (tests/test_urdf.py); here
only the time is measured. Run by hand (not in CI), on a quiet machine: the script prints
``uptime``.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from _robot_clib import build_clib, params_from_description  # noqa: E402

from robotfmu.description import load_robot  # noqa: E402
from robotfmu.urdf import write_urdf  # noqa: E402

URDF = ROOT / "src" / "robotfmu" / "robots" / "urdf"
SOURCE_URDF = {
    "ur5": ("ur5_robot.urdf", ()),
    "panda": ("panda.urdf", ("panda_finger_joint1", "panda_finger_joint2")),
}


def _best(fn, count: int, repeat: int) -> float:
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn(count)
        best = min(best, (time.perf_counter() - t0) / count)
    return best


def pin_model(name: str, tmp: Path):
    import pinocchio as pin

    if name in SOURCE_URDF:
        file, lock = SOURCE_URDF[name]
        model = pin.buildModelFromUrdf(str(URDF / file))
        if lock:
            ids = [model.getJointId(j) for j in lock]
            model = pin.buildReducedModel(model, ids, pin.neutral(model))
    else:
        path = tmp / f"{name}.urdf"
        path.write_text(write_urdf(load_robot(name)))
        model = pin.buildModelFromUrdf(str(path))
    return model


def bench(name: str, lib, tmp: Path, count: int, repeat: int) -> dict[str, float]:
    import pinocchio as pin

    robot = load_robot(name)
    p = params_from_description(robot)
    model = pin_model(name, tmp)
    model.armature = robot.reflected_motor_inertia
    data = model.createData()
    rng = np.random.default_rng(0)
    lo, hi = robot.sampling_limits()
    q = rng.uniform(lo, hi)
    qd = rng.uniform(-1, 1, robot.n)
    u = robot.input_gain * rng.uniform(-10, 10, robot.n)
    tau = u - robot.electrical_damping * qd
    assert np.allclose(lib.forward_dynamics(p, q, qd, u), pin.aba(model, data, q, qd, tau))
    n_py = max(count // 20, 1000)  # Python loops are slower: fewer calls

    def pin_crba(k):
        for _ in range(k):
            pin.crba(model, data, q)

    def pin_aba(k):
        for _ in range(k):
            pin.aba(model, data, q, qd, tau)

    one = pin.Model()  # a single revolute joint: the binding's per-call overhead
    one.appendBodyToJoint(
        one.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "j"),
        pin.Inertia.Random(),
        pin.SE3.Identity(),
    )
    one_data = one.createData()
    z1 = np.zeros(1)

    def pin_crba_1(k):
        for _ in range(k):
            pin.crba(one, one_data, z1)

    def pin_aba_1(k):
        for _ in range(k):
            pin.aba(one, one_data, z1, z1, z1)

    lib.mm_loop(p, q, 1000)  # warm-up
    lib.fd_loop(p, q, qd, u, 1000)
    pin_crba(100)
    pin_aba(100)
    return {
        "n": robot.n,
        "c_mm": _best(lambda k: lib.mm_loop(p, q, k), count, repeat),
        "c_fd": _best(lambda k: lib.fd_loop(p, q, qd, u, k), count, repeat),
        "pin_mm": _best(pin_crba, n_py, repeat),
        "pin_fd": _best(pin_aba, n_py, repeat),
        "pin_mm_1": _best(pin_crba_1, n_py, repeat),
        "pin_fd_1": _best(pin_aba_1, n_py, repeat),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", nargs="+", default=["puma560", "ur5", "panda"])
    ap.add_argument("--count", type=int, default=200000, help="calls per C-loop timing")
    ap.add_argument("--repeat", type=int, default=5, help="timings per case (best is kept)")
    args = ap.parse_args(argv)
    import pinocchio as pin

    print(f"uptime: {os.popen('uptime').read().strip()}")
    print(f"pinocchio {pin.__version__}; C compiled -O3 -ffp-contract=off (the FMU flags); "
          f"times per call, best of {args.repeat}")  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        lib = build_clib(Path(tmp))
        rows = [
            (name, bench(name, lib, Path(tmp), args.count, args.repeat)) for name in args.robots
        ]
    print()
    print("| robot | n | C rb_mass_matrix (CRBA) | pin.crba (net of call overhead) | pin / C "
          "(net) | C rb_forward_dynamics (CRBA + NE + LDL^T) | pin.aba (net) | pin / C "
          "(net) |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    us = 1e6
    for name, r in rows:
        mm_net, fd_net = r["pin_mm"] - r["pin_mm_1"], r["pin_fd"] - r["pin_fd_1"]
        print(
            f"| {name} | {r['n']} | {r['c_mm'] * us:.3f} us | {r['pin_mm'] * us:.3f} "
            f"({mm_net * us:.3f}) us | {r['pin_mm'] / r['c_mm']:.2f} ({mm_net / r['c_mm']:.2f}) | "
            f"{r['c_fd'] * us:.3f} us | {r['pin_fd'] * us:.3f} ({fd_net * us:.3f}) us | "
            f"{r['pin_fd'] / r['c_fd']:.2f} ({fd_net / r['c_fd']:.2f}) |"
        )
    print()
    print(
        "pin / C > 1: Pinocchio takes longer per call. Call overhead = the same Pinocchio call "
        "on a one-joint model from the same Python loop (it includes that joint's tiny work)."
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
