#!/usr/bin/env python3
"""How fast the FMUs refuse unbounded work, and what the caps allow at most (issue 9).

    python bench/hardening_limits.py [--fmu-dir DIR] [--repeat 3]

Builds the PUMA 560 FMUs (FMI 3.0) into a temporary directory unless --fmu-dir holds them, then
times, in wall-clock seconds (best of --repeat):

- the refusals: Ts = 1e-12 on the controller, h_max = 1e-9 on the plant, doStep(0, 1e6) on
  both, and a doStep needing more than max_steps steps;
- the worst doStep the default caps allow: the plant with max_steps = 10000 steps of h_max
  (doStep(0, 10) at h_max = 1e-3), the controller with 100000 ticks (doStep(0, 1000) at
  Ts = 0.01 without event mode).

Run by hand (timings never go in tests); note `uptime`.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from fmi_helpers import FMICallException, LowLevelFmu  # noqa: E402


def _timed(fn) -> tuple[float, str]:
    t0 = time.perf_counter()
    try:
        fn()
        outcome = "OK"
    except FMICallException:
        outcome = "Error"
    return time.perf_counter() - t0, outcome


def cases(plant: str, ctl: str) -> dict:
    def ts_tiny():
        c = LowLevelFmu(ctl)
        c.enter_init()
        try:
            return _timed(lambda: c.set("Ts", 1e-12))
        finally:
            c.free()

    def h_max_tiny():
        p = LowLevelFmu(plant)
        p.enter_init()
        try:
            return _timed(lambda: p.set("h_max", 1e-9))
        finally:
            p.free()

    def huge_step(path, **params):
        f = LowLevelFmu(path)
        f.initialize(**params)
        try:
            return _timed(lambda: f.do_step(0.0, 1e6))
        finally:
            f.free()

    def worst_plant():
        p = LowLevelFmu(plant)
        p.initialize(h_max=1e-3)
        try:
            return _timed(lambda: p.do_step(0.0, 10.0))  # 1e4 steps of h_max (max_steps)
        finally:
            p.free()

    def worst_ctl():
        c = LowLevelFmu(ctl)
        c.initialize()
        try:
            return _timed(lambda: c.do_step(0.0, 1000.0 - 0.005))  # 1e5 ticks
        finally:
            c.free()

    return {
        "controller: set Ts = 1e-12": ts_tiny,
        "plant: set h_max = 1e-9": h_max_tiny,
        "plant: doStep(0, 1e6)": lambda: huge_step(plant),
        "controller: doStep(0, 1e6)": lambda: huge_step(ctl),
        "plant: largest doStep allowed by default (1e4 steps of h_max = 1e-3)": worst_plant,
        "controller: largest doStep allowed (1e5 ticks, Ts = 0.01)": worst_ctl,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fmu-dir", default=None, help="directory with puma560_*_fmi3.fmu")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    if args.fmu_dir:
        d = Path(args.fmu_dir)
    else:
        from robotfmu.builder import build_fmus

        d = Path(tempfile.mkdtemp(prefix="hardening_bench_"))
        build_fmus("puma560", fmi_versions=("3.0",), out_dir=d)
    plant, ctl = str(d / "puma560_plant_fmi3.fmu"), str(d / "puma560_controller_fmi3.fmu")
    print(f"{'case':<72} {'status':>6} {'best [s]':>10}")
    for name, fn in cases(plant, ctl).items():
        runs = [fn() for _ in range(args.repeat)]
        best = min(t for t, _ in runs)
        print(f"{name:<72} {runs[0][1]:>6} {best:>10.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
