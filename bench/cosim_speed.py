"""Benchmark of the co-simulation: the 10 s paper scenario through ``robotfmu.master``.

    python bench/cosim_speed.py [--robot puma560] [--t-end 10] [--repeat 5] [--rtol 1e-10]
                                [--fmu-dir DIR] [--fmi 3 2]

The project's default controller FMU (backward-difference C(z), feedback linearization, the
default quintic trajectory) on the plant FMU of ``--robot``, T_s = 0.01 s, over [0, t_end]: the
FMI 3 pair (clock ``sample`` ticked by the master in Event Mode) and the FMI 2 pair (the
controller samples itself inside doStep), with the start values ``robotfmu run`` uses
(``robotfmu.experiments.engine``: every robot parameter of both FMUs, plant rtol ``--rtol``,
atol = rtol / 100) and its record list (q, qd, i, tau, V, e, q_ref, qd_ref, qdd_ref: 9 n
variables).

Per repetition, two runs:
- plain: ``CoSimulation.run()`` timed from outside (wall time, including loading the FMUs,
  instantiation and initialization); the real-time factor is t_end / wall time;
- profiled: ``run(profile=True)`` -> ``Result.timing``: the stepping loop split into the time
  inside FMI calls (per FMU; includes fmpy's ctypes wrappers) and the master's own overhead
  (scheduling, get/set bookkeeping, recording), per communication step.
Prints the median and the spread (min - max) over ``--repeat`` repetitions.

FMUs are built into a temporary folder unless ``--fmu-dir`` holds them already. Run by hand, not
in CI; the numbers depend on the machine's load (print ``uptime`` alongside).
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from robotfmu.description import load_robot
from robotfmu.experiments.engine import controller_start_values, ensure_fmus, plant_start_values
from robotfmu.master import CoSimulation, CoSimulationWarning
from robotfmu.sampled import ControllerConfig, QuinticTrajectory

TS = 0.01  # s


def make_simulation(robot, plant_fmu: Path, ctrl_fmu: Path, t_end: float, rtol: float):
    """The CoSimulation of ``robotfmu run``'s default digital run, and its record list."""
    traj = QuinticTrajectory.for_robot(robot)
    pv = plant_start_values(robot, traj(0.0)[0], np.zeros(robot.n), rtol=rtol, atol=rtol / 100)
    cv = controller_start_values(ControllerConfig(), robot, TS)
    sim = CoSimulation(step_size=TS, stop_time=t_end)
    sim.add_fmu("plant", str(plant_fmu), start_values=pv)
    sim.add_fmu("controller", str(ctrl_fmu), start_values=cv)
    for j in range(1, robot.n + 1):
        sim.connect(f"plant.q{j}", f"controller.q{j}")
        sim.connect(f"plant.qd{j}", f"controller.qd{j}")
        sim.connect(f"controller.V{j}", f"plant.V{j}")
    record = [
        f"{fmu}.{v}{j}"
        for fmu, names in (
            ("plant", ("q", "qd", "i", "tau")),
            ("controller", ("V", "e", "q_ref", "qd_ref", "qdd_ref")),
        )
        for v in names
        for j in range(1, robot.n + 1)
    ]
    return sim, record


def bench_pair(robot, fmu_dir: Path, version: int, t_end: float, repeat: int, rtol: float):
    plant_fmu, ctrl_fmu = ensure_fmus(robot, fmu_dir, f"{version}.0")
    sim, record = make_simulation(robot, plant_fmu, ctrl_fmu, t_end, rtol)
    steps = round(t_end / TS)
    walls, loops, fmu, master, per_fmu = [], [], [], [], {"plant": [], "controller": []}
    with warnings.catch_warnings():
        # the controller's external-reference inputs stay unconnected on purpose
        warnings.simplefilter("ignore", CoSimulationWarning)
        res = sim.run(record=record)  # warm-up (page cache, imports)
        e_max = max(float(np.max(np.abs(res[f"controller.e{j}"]))) for j in range(1, robot.n + 1))
        for _ in range(repeat):
            t0 = time.perf_counter()
            sim.run(record=record)
            walls.append(time.perf_counter() - t0)
            tm = sim.run(record=record, profile=True).timing
            loops.append(tm["loop_total"])
            fmu.append(tm["fmu_total"])
            master.append(tm["master_overhead"])
            for k in per_fmu:
                per_fmu[k].append(tm[f"fmu:{k}"])
    return {
        "version": version,
        "n_ticks": res.n_ticks,
        "steps": steps,
        "e_max": e_max,
        "wall": walls,
        "loop": loops,
        "fmu": fmu,
        "master": master,
        **{f"fmu:{k}": v for k, v in per_fmu.items()},
    }


def _ms(values, scale=1.0) -> str:
    med = statistics.median(values) * scale
    return f"{med:8.3f} ({min(values) * scale:.3f}-{max(values) * scale:.3f})"


def report(rows: list[dict], t_end: float, repeat: int) -> None:
    load = os.getloadavg()
    print(
        f"\n10 s paper scenario = default controller (backward difference) + plant, T_s = {TS} s, "
        f"t_end = {t_end:g} s; median (min-max) of {repeat} repetitions; "
        f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}, {os.cpu_count()} CPUs"
    )
    head = (
        f"{'pair':<6} {'ticks':>5} {'wall [s]':>22} {'RT factor':>9} {'loop [s]':>22} "
        f"{'FMU/step [us]':>24} {'plant/step [us]':>24} {'ctrl/step [us]':>24} "
        f"{'master/step [us]':>24} {'master %':>8}"
    )
    print(head)
    print("-" * len(head))
    for r in rows:
        us = 1e6 / r["steps"]
        rt = t_end / statistics.median(r["wall"])
        shares = [m / lp for m, lp in zip(r["master"], r["loop"], strict=True)]
        share = 100 * statistics.median(shares)
        print(
            f"FMI {r['version']:<2} {r['n_ticks']:>5} {_ms(r['wall']):>22} {rt:>9.1f} "
            f"{_ms(r['loop']):>22} {_ms(r['fmu'], us):>24} {_ms(r['fmu:plant'], us):>24} "
            f"{_ms(r['fmu:controller'], us):>24} {_ms(r['master'], us):>24} {share:>7.1f}%"
        )
    for r in rows:
        print(f"FMI {r['version']}: max |e| = {r['e_max']:.3g} rad (sanity: the loop tracks)")
    print(
        "wall: CoSimulation.run() from outside (load + instantiate + initialize + loop); "
        "RT factor = t_end / wall; loop, FMU and master from run(profile=True) (Result.timing: "
        "FMU = time inside FMI calls incl. fmpy's ctypes wrappers; master = loop - FMU)."
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--robot", default="puma560")
    ap.add_argument("--t-end", type=float, default=10.0, help="simulated time [s]")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--rtol", type=float, default=1e-10, help="plant rtol (robotfmu run: 1e-10)")
    ap.add_argument("--fmu-dir", type=Path, default=None, help="folder with built FMUs")
    ap.add_argument("--fmi", type=int, nargs="+", default=[3, 2], choices=[2, 3])
    args = ap.parse_args(argv)
    robot = load_robot(args.robot)
    with tempfile.TemporaryDirectory(prefix="cosim_speed_") as tmp:
        fmu_dir = args.fmu_dir or Path(tmp)
        rows = [bench_pair(robot, fmu_dir, v, args.t_end, args.repeat, args.rtol) for v in args.fmi]
    report(rows, args.t_end, args.repeat)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
