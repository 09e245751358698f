"""Benchmark of the plant: one right-hand-side evaluation and a 10 s standalone FMU run.

    python bench/plant_speed.py [--robot puma560] [--count 200000] [--repeat 3]

1. RHS: the C ``rb_forward_dynamics`` (Newton-Euler bias + composite-rigid-body mass matrix +
   LDL^T, eq. (14)) called in a C loop through ctypes (library compiled with the FMUs' -O3
   and -ffp-contract=off in a temp dir); the numpy reference
   ``robotfmu.dynamics.forward_dynamics`` for comparison.
2. A 10 s standalone run of the plant FMU (``fmpy.simulate_fmu``, constant voltages,
   communication step 0.01 s, rtol 1e-8 (the FMU default) and 1e-10, atol = rtol/100), FMI 3.0
   and FMI 2.0; and the same 10 s run of the C integrator alone (ctypes), with its step counts.
Run by hand, not in CI.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from _robot_clib import build_clib, params_from_description  # noqa: E402

from robotfmu import dynamics  # noqa: E402
from robotfmu.description import load_robot  # noqa: E402

# constant voltages of the 10 s runs [V] (the same as tests/test_plant_fmu.py)
V_RUN = {"puma560": [2.0, -5.0, 3.0, 1.0, -1.0, 0.5], "planar2": [3.0, -2.0]}


def bench_rhs(robot_name: str, count: int, repeat: int) -> None:
    robot = load_robot(robot_name)
    with tempfile.TemporaryDirectory() as tmp:
        lib = build_clib(Path(tmp))
        p = params_from_description(robot)
        rng = np.random.default_rng(0)
        q, qd = rng.uniform(-1, 1, robot.n), rng.uniform(-1, 1, robot.n)
        u = robot.input_gain * rng.uniform(-10, 10, robot.n)
        lib.fd_loop(p, q, qd, u, 1000)  # warm-up
        best = np.inf
        for _ in range(repeat):
            t0 = time.perf_counter()
            lib.fd_loop(p, q, qd, u, count)
            best = min(best, (time.perf_counter() - t0) / count)
        t_c = best
        print(f"C rb_forward_dynamics ({robot_name}, n = {robot.n}): {best * 1e6:.3f} us per call "
              f"(best of {repeat} x {count})")  # fmt: skip
        # the FMU's integration alone: the same C dynamics + DOPRI5, 1000 steps of 0.01 s
        Vrun = np.array(V_RUN.get(robot_name, [1.0] * robot.n))
        q0 = robot.pose("qn") if "qn" in robot.poses else np.zeros(robot.n)
        x0 = np.concatenate([q0, np.zeros(robot.n)])
        for rtol in (1e-8, 1e-10):
            atol = rtol * 1e-2
            best = np.inf
            for _ in range(repeat):
                t0 = time.perf_counter()
                _, stats = lib.simulate(p, x0, Vrun, 10.0, 1000, rtol=rtol, atol=atol, h_max=0.01)
                best = min(best, time.perf_counter() - t0)
            print(f"C DOPRI5 10 s run (1000 communication steps, rtol {rtol:g}, atol {atol:g}, "
                  f"h_max 0.01): {best * 1e3:.1f} ms, {stats[0]} steps, {stats[1]} rejected, "
                  f"{stats[2]} RHS calls")  # fmt: skip
        V = u / robot.input_gain
        k = 200
        t0 = time.perf_counter()
        for _ in range(k):
            dynamics.forward_dynamics(robot, q, qd, V, saturate=False)
        t_np = (time.perf_counter() - t0) / k
        print(f"numpy robotfmu.dynamics.forward_dynamics: {t_np * 1e6:.1f} us per call "
              f"({t_np / t_c:.0f}x the C call)")  # fmt: skip


def bench_fmu(robot_name: str, repeat: int) -> None:
    import fmpy

    from robotfmu.builder import build_fmus  # the package's builder

    robot = load_robot(robot_name)
    V = V_RUN.get(robot_name, [1.0] * robot.n)
    with tempfile.TemporaryDirectory() as tmp:
        for version in (3, 2):
            (fmu,) = build_fmus(
                robot_name, fmi_versions=(str(version),), which=("plant",), out_dir=Path(tmp)
            )
            for rtol in (1e-8, 1e-10):
                start = {f"V{j + 1}": v for j, v in enumerate(V)} | {"rtol": rtol}
                if "qn" in robot.poses:
                    start |= {f"q_start{j + 1}": v for j, v in enumerate(robot.pose("qn"))}
                start |= {"atol": rtol * 1e-2}
                best = np.inf
                for _ in range(repeat):
                    t0 = time.perf_counter()
                    fmpy.simulate_fmu(
                        str(fmu), stop_time=10.0, output_interval=0.01, start_values=start
                    )
                    best = min(best, time.perf_counter() - t0)
                print(f"FMI {version} plant ({robot_name}), fmpy.simulate_fmu 10 s, 1000 "
                      f"doSteps of 0.01 s, rtol {rtol:g}: {best * 1e3:.1f} ms wall (best of "
                      f"{repeat}, incl. fmpy load/instantiate)")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="puma560")
    ap.add_argument("--count", type=int, default=200000, help="RHS calls per timing")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--skip-fmu", action="store_true", help="only the RHS timing")
    args = ap.parse_args()
    bench_rhs(args.robot, args.count, args.repeat)
    if not args.skip_fmu:
        bench_fmu(args.robot, args.repeat)


if __name__ == "__main__":
    main()
