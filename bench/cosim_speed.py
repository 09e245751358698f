"""Speed of the co-simulation, side by side in one run: the python engine, the native engine,
ecos (when installed) and the FMUs' own compute time.

    python bench/cosim_speed.py [--robot puma560] [--t-end 10] [--repeat 5] [--fmu-dir DIR]

Scenario (the paper's, as in issue 10): the plant FMU and the default controller FMU
(backward-difference C(z), feedback linearization, the default quintic move) with their
default tolerances (plant rtol 1e-8, atol 1e-10), controller delay = 1, T_s = 0.01 s over
[0, t_end], connected q{j} -> controller, V{j} -> plant; the FMI 3 pair (the master ticks the
clock ``sample`` in Event Mode) and the FMI 2 pair (the controller samples itself).

One warm-up round, then ``--repeat`` rounds; a round runs every row below once, back to back,
so they share the machine's load. Each row: median (min-max) over the rounds; the target
ratios: the median over the rounds of the ratio within a round. Every row is a whole run in
one process, loading included, except the session run:

- ``python`` / ``native``: ``CoSimulation(...)``, ``add_fmu`` (reads the model descriptions),
  ``connect``, ``run(engine=...)`` (unzips, loads, instantiates, initializes, steps, frees),
  recording q only at t_end (``record_every`` = the number of steps) like the ecos run, with
  robotfmu's FMU caches warm (model descriptions and unzipped binaries, ``robotfmu.master.
  cachedir``; the bench's own cache folder, filled by the warm-up round);
- ``native, cold caches``: the same whole run as the first run in a fresh cache folder (only
  the compiled native kernel copied in: it is built once per installation) with the
  in-process tables cleared too (fmpy's C prototypes, the cache key's code hash, the loaded
  entries, the schedules and plans): fmpy reads both model descriptions, the binaries are
  unzipped into the cache, the entries written;
- ``native, caches off``: the whole run with ``ROBOTFMU_FMU_CACHE=0`` (every run reads the
  model descriptions with fmpy and unzips into temporary folders, as before the caches);
- ``native, new process``: the whole run as the first one of a new Python process, timed in
  it like ecos (from ``CoSimulation(...)`` to the result, after ``import robotfmu.master``),
  with the warm caches of the rows above, and with a fresh cache folder (``cold``);
- ``native, session``: one more ``Session.run`` on FMUs already loaded (reset + initialize +
  steps): what a study pays per run;
- ``native, full record``: ``robotfmu run``'s record list (q, qd, i, tau, V, e, q_ref, qd_ref,
  qdd_ref: 9 n variables) at every tick;
- ``ecos``: ecospy (C++) in a subprocess per repetition, run right after the two new-process
  runs (so the ratio of the first run of a new process to ecos compares processes started
  under the same load; ecos 0.7.2 aborts freeing an FMI 3 model with a <Clock>; the
  subprocess leaves by os._exit), timed inside it (after ``import ecospy``) from
  ``EcosSimulationStructure()`` to ``terminate()``: the same FMUs, parameter ``delay`` = 1,
  its Jacobi exchange (equal to the master's run with delay = 1; the final q are compared);
  ecos instantiates FMI 3 without event mode (the controller samples itself);
- ``FMU compute``: the native engine with ``profile=True``: the kernel times every FMU call in
  C; ``doStep`` = wall time inside the FMUs' doStep calls, ``all calls`` = inside every FMI call
  of the loop (doStep, get, set, clock).

Targets (issue 10), whole run, warm and cold caches: native <= 0.5 x ecos on the FMI 2 pair;
native <= 1.3 x the FMUs' own compute (the fair denominator is ``all calls``: the plant
evaluates its first right-hand side when V is set, outside doStep); real-time factor >= 400
for the FMI 3 pair with the clock ticked. Run by hand, never in CI; the numbers depend on the
machine's load (``uptime`` is printed before and after).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
import warnings
from pathlib import Path

import numpy as np

from robotfmu.closed_loop import ensure_fmus, robot_connections
from robotfmu.description import load_robot
from robotfmu.master import (
    CoSimulation,
    CoSimulationWarning,
    engine_native,
    fmi_calls,
    mdcache,
    schedule,
)

TS = 0.01  # s
CONTROLLER = {"delay": 1}

_ECOS = textwrap.dedent(
    """
    import json, os, sys, time
    from ecospy import EcosSimulation, EcosSimulationStructure
    cfg = json.loads(sys.argv[1])
    t0 = time.perf_counter()
    ss = EcosSimulationStructure()
    ss.add_model("plant", cfg["plant"])
    ss.add_model("controller", cfg["controller"])
    for src, dst in cfg["connections"]:
        ss.make_real_connection(src.replace(".", "::"), dst.replace(".", "::"))
    ss.add_parameter_set("p", {"controller::" + k: v for k, v in cfg["params"].items()})
    sim = EcosSimulation(structure=ss, step_size=cfg["step"])
    sim.init(parameter_set="p")
    for _ in range(cfg["steps"]):
        sim.step()
    q = [sim.get_real(f"plant::q{j}") for j in range(1, cfg["n"] + 1)]
    sim.terminate()
    wall = time.perf_counter() - t0
    freed = None
    if cfg["free"]:  # FMI 2 only: ecos 0.7.2 aborts freeing an FMI 3 model with a <Clock>
        del sim, ss
        import gc
        gc.collect()
        freed = time.perf_counter() - t0
    print(json.dumps({"wall": wall, "freed": freed, "q": q}))
    sys.stdout.flush()
    os._exit(0)
    """
)


_FRESH = textwrap.dedent(
    """
    import json, os, sys, time, warnings
    cfg = json.loads(sys.argv[1])
    os.environ["ROBOTFMU_CACHE_DIR"] = cfg["cache"]
    from robotfmu.master import CoSimulation, CoSimulationWarning
    warnings.simplefilter("ignore", CoSimulationWarning)
    t0 = time.perf_counter()
    sim = CoSimulation(step_size=cfg["step"], stop_time=cfg["t_end"])
    sim.add_fmu("plant", cfg["plant"])
    sim.add_fmu("controller", cfg["controller"], start_values=cfg["params"])
    sim.connect_all(cfg["connections"])
    res = sim.run(record=cfg["record"], record_every=cfg["steps"])
    wall = time.perf_counter() - t0
    q = [float(res[n][-1]) for n in cfg["record"]]
    print(json.dumps({"wall": wall, "engine": res.engine, "q": q}))
    """
)


def _fresh_once(cfg: dict, cache: Path) -> dict:
    """One whole run in a new process (see ``native, new process`` above)."""
    proc = subprocess.run(
        [sys.executable, "-c", _FRESH, json.dumps({**cfg, "cache": str(cache)})],
        capture_output=True,
        text=True,
        timeout=300,
    )
    if proc.returncode != 0:
        raise RuntimeError(f"the new-process run failed:\n{proc.stdout}\n{proc.stderr}")
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["engine"] == "native", out
    return out


def _simulation(robot, plant: Path, ctrl: Path, t_end: float) -> CoSimulation:
    sim = CoSimulation(step_size=TS, stop_time=t_end)
    sim.add_fmu("plant", str(plant))
    sim.add_fmu("controller", str(ctrl), start_values=CONTROLLER)
    sim.connect_all(robot_connections(robot.n))
    return sim


def _full_record(n: int) -> list[str]:
    return [
        f"{fmu}.{v}{j}"
        for fmu, names in (
            ("plant", ("q", "qd", "i", "tau")),
            ("controller", ("V", "e", "q_ref", "qd_ref", "qdd_ref")),
        )
        for v in names
        for j in range(1, n + 1)
    ]


def _ecos_once(cfg: dict) -> dict:
    proc = subprocess.run(
        [sys.executable, "-c", _ECOS, json.dumps(cfg)], capture_output=True, text=True, timeout=300
    )
    if proc.returncode != 0:
        raise RuntimeError(f"ecos failed:\n{proc.stdout}\n{proc.stderr}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


@contextlib.contextmanager
def cache_folder(folder: Path, *, cold: bool = False, clear: bool = True):
    """Run with ``folder`` as robotfmu's cache folder (the compiled kernel copied in); ``cold``:
    an empty one (made here, removed after), with the in-process tables cleared (``clear``)."""
    kernel = Path(engine_native.kernel_library()._name)
    folder.mkdir(parents=True, exist_ok=True)
    if not (folder / kernel.name).is_file():
        shutil.copy2(kernel, folder / kernel.name)
    if cold and clear:
        fmi_calls._C_SIGNATURES.clear()
        mdcache._code_version.cache_clear()
        mdcache.RECENT.clear()
        schedule.SCHEDULES.clear()
        schedule.PLANS.clear()
    old = os.environ.get("ROBOTFMU_CACHE_DIR")
    os.environ["ROBOTFMU_CACHE_DIR"] = str(folder)
    try:
        yield folder
    finally:
        if old is None:
            del os.environ["ROBOTFMU_CACHE_DIR"]
        else:
            os.environ["ROBOTFMU_CACHE_DIR"] = old
        if cold:
            shutil.rmtree(folder, ignore_errors=True)


@contextlib.contextmanager
def caches_off():
    """Run with ``ROBOTFMU_FMU_CACHE=0``."""
    old = os.environ.get("ROBOTFMU_FMU_CACHE")
    os.environ["ROBOTFMU_FMU_CACHE"] = "0"
    try:
        yield
    finally:
        if old is None:
            del os.environ["ROBOTFMU_FMU_CACHE"]
        else:
            os.environ["ROBOTFMU_FMU_CACHE"] = old


def _has_ecos() -> bool:
    try:
        import ecospy  # noqa: F401
    except ImportError:
        return False
    return True


def bench_pair(robot, fmu_dir: Path, cache: Path, version: int, t_end: float, repeat: int) -> dict:
    """One warm-up, then ``repeat`` rounds; each round runs every row once, in turn, so all
    rows see the same machine load. ``cache``: the folder for the warm caches (cold runs get
    a fresh one beside it)."""
    plant, ctrl = ensure_fmus(robot, fmu_dir, f"{version}.0")
    steps = round(t_end / TS)
    q_names = [f"plant.q{j}" for j in range(1, robot.n + 1)]
    full_record = _full_record(robot.n)
    ecos_cfg = {
        "plant": str(plant),
        "controller": str(ctrl),
        "connections": robot_connections(robot.n),
        "params": CONTROLLER,
        "step": TS,
        "steps": steps,
        "n": robot.n,
        "free": version == 2,
    }
    rows: dict[str, list[float]] = {}
    prof: list[dict] = []
    last: dict[str, object] = {}

    def timed(name, fn):
        t0 = time.perf_counter()
        last[name] = fn()
        rows.setdefault(name, []).append(time.perf_counter() - t0)

    def whole(engine, record=q_names, every=steps):
        sim = _simulation(robot, plant, ctrl, t_end)
        return sim.run(record=record, record_every=every, engine=engine)

    def cold(i):
        with cache_folder(cache.parent / f"cold-{version}-{i}", cold=True):
            timed("native, cold caches", lambda: whole("native"))
        whole("native")  # untimed: the in-process tables warm again for the rows that follow

    fresh_cfg = {
        "plant": str(plant),
        "controller": str(ctrl),
        "connections": robot_connections(robot.n),
        "params": CONTROLLER,
        "step": TS,
        "t_end": t_end,
        "steps": steps,
        "record": q_names,
    }

    def new_process(i):
        for label, folder in (("warm", cache), ("cold", cache.parent / f"fresh-{version}-{i}")):
            with cache_folder(folder, cold=label == "cold", clear=False):
                out = _fresh_once(fresh_cfg, folder)
            rows.setdefault(f"native, new process, {label}", []).append(out["wall"])
            last[f"new process, {label}"] = np.array(out["q"])

    with warnings.catch_warnings(), cache_folder(cache):
        warnings.simplefilter("ignore", CoSimulationWarning)  # external-reference inputs
        sim = _simulation(robot, plant, ctrl, t_end)
        with sim.session() as s:
            for i in range(repeat + 1):
                timed("python", lambda: whole("python"))
                timed("native", lambda: whole("native"))
                cold(i)
                with caches_off():
                    timed("native, caches off", lambda: whole("native"))
                new_process(i)
                if _has_ecos():  # right after the new processes: a new process of its own
                    e = _ecos_once(ecos_cfg)
                    rows.setdefault("ecos", []).append(e["wall"])
                    if e["freed"] is not None:
                        rows.setdefault("ecos, incl. free", []).append(e["freed"])
                    last["ecos"] = np.array(e["q"])
                timed("native, session", lambda: s.run(record=q_names, record_every=steps))
                timed("native, full record", lambda: whole("native", full_record, 1))
                prof.append(
                    s.run(record=q_names, record_every=steps, engine="native", profile=True).timing
                )
                if i == 0:  # warm-up: page cache, the native kernel's build, imports
                    rows.clear()
                    prof.clear()
    res, full = last["native"], last["native, full record"]
    assert res.engine == "native", res.engine_reason
    assert last["native, session"].engine == "native"
    assert last["native, cold caches"].engine == "native"
    q_final = np.array([res[n][-1] for n in q_names])
    for other in ("python", "native, cold caches", "native, caches off", "native, session"):
        q_other = np.array([last[other][n][-1] for n in q_names])
        assert np.array_equal(q_final, q_other), f"native != {other}"
    for other in ("new process, warm", "new process, cold"):
        assert np.array_equal(q_final, last[other]), f"native != {other}"
    e_max = max(float(np.max(np.abs(full[f"controller.e{j}"]))) for j in range(1, robot.n + 1))
    return {
        "version": version,
        "steps": steps,
        "rows": rows,
        "do_step": [p["do_step:plant"] + p["do_step:controller"] for p in prof],
        "do_step:plant": [p["do_step:plant"] for p in prof],
        "do_step:controller": [p["do_step:controller"] for p in prof],
        "all_calls": [p["fmu_total"] for p in prof],
        "loop": [p["loop_total"] for p in prof],
        "q_final": q_final,
        "q_ecos": last.get("ecos"),
        "e_max": e_max,
    }


def _med(values, scale=1.0) -> str:
    return (
        f"{statistics.median(values) * scale:8.1f} "
        f"({min(values) * scale:.1f}-{max(values) * scale:.1f})"
    )


def _uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    except OSError:
        return "uptime unavailable"


def report(results: list[dict], t_end: float, repeat: int, up: list[str]) -> None:
    print(
        f"\npaper scenario: default controller (backward difference, delay = 1) + plant, "
        f"default tolerances, T_s = {TS} s, t_end = {t_end:g} s; median (min-max) of {repeat} "
        "rounds after a warm-up (each round runs every row once, in turn); whole run in one "
        "process, FMU loading included (except 'native, session'); warm / cold: robotfmu's FMU "
        "caches filled / empty"
    )
    print(f"uptime before: {up[0]}\nuptime after:  {up[1]}")
    head = f"{'':28} {'FMI':>3} {'wall [ms]':>22} {'RT factor':>10} {'/ FMU calls':>12}"
    for r in results:
        v = r["version"]
        own = statistics.median(r["all_calls"])
        print(head)
        print("-" * len(head))
        by_kind = sorted(r["rows"].items(), key=lambda kv: kv[0].startswith("ecos"))
        for name, walls in by_kind:  # ecos last
            med = statistics.median(walls)
            label = f"ecos {ecospy_version()}" + name[4:] if name.startswith("ecos") else name
            label = "native, warm caches" if name == "native" else label
            print(
                f"{label:<28} {v:>3} {_med(walls, 1e3):>22} {t_end / med:>10.0f} {med / own:>12.2f}"
            )
        print(
            f"{'FMU compute: doStep':<28} {v:>3} {_med(r['do_step'], 1e3):>22}   (plant "
            f"{statistics.median(r['do_step:plant']) * 1e3:.1f}, controller "
            f"{statistics.median(r['do_step:controller']) * 1e3:.2f})"
        )
        print(
            f"{'FMU compute: all calls':<28} {v:>3} {_med(r['all_calls'], 1e3):>22}   "
            f"(the kernel's loop, timing every call: {statistics.median(r['loop']) * 1e3:.1f})"
        )
        print()
    print(
        "targets (issue 10); ratios: median over the rounds of the ratio within a round (the "
        "rows of one round ran back to back, under the same load), [min-max]:"
    )
    for r in results:
        v, rows = r["version"], r["rows"]

        def both(a, b):
            ratios = [x / y for x, y in zip(a, b, strict=True)]
            return f"{statistics.median(ratios):.2f} [{min(ratios):.2f}-{max(ratios):.2f}]"

        runs = {
            "whole run, warm caches": rows["native"],
            "whole run, cold caches": rows["native, cold caches"],
            "whole run, caches off": rows["native, caches off"],
            "new process, warm caches": rows["native, new process, warm"],
            "new process, cold caches": rows["native, new process, cold"],
            "session run": rows["native, session"],
        }

        def rtf(w):
            return f"{t_end / statistics.median(w):.0f} [{t_end / max(w):.0f}-{t_end / min(w):.0f}]"

        print(
            f"  FMI {v}: real-time factor: "
            + "; ".join(f"{k} {rtf(w)}" for k, w in runs.items())
            + " (target >= 400, FMI 3)"
        )
        for k, w in runs.items():
            print(
                f"  FMI {v}: native / FMU compute, {k}: {both(w, r['all_calls'])} x all calls "
                f"({both(w, r['do_step'])} x doStep) (target <= 1.3)"
            )
        for key in ("ecos", "ecos, incl. free"):
            if key in rows:
                print(
                    f"  FMI {v}: native / {key}: "
                    + "; ".join(f"{k} {both(w, rows[key])}" for k, w in runs.items())
                    + " (target <= 0.5, FMI 2)"
                )
        if r["q_ecos"] is not None:
            dq = float(np.max(np.abs(r["q_ecos"] - r["q_final"])))
            print(f"  FMI {v}: final q, ecos vs master: max difference {dq:.1e} rad")
        print(f"  FMI {v}: max |e| = {r['e_max']:.3g} rad (sanity: the loop tracks)")


def ecospy_version() -> str:
    try:
        from importlib.metadata import version

        return version("ecospy")
    except Exception:
        return ""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--robot", default="puma560")
    ap.add_argument("--t-end", type=float, default=10.0, help="simulated time [s]")
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--fmu-dir", type=Path, default=None, help="folder with built FMUs")
    ap.add_argument("--fmi", type=int, nargs="+", default=[3, 2], choices=[2, 3])
    args = ap.parse_args(argv)
    robot = load_robot(args.robot)
    up = [_uptime()]
    with tempfile.TemporaryDirectory(prefix="cosim_speed_") as tmp:
        fmu_dir = args.fmu_dir or Path(tmp) / "fmus"
        cache = Path(tmp) / "cache"
        results = [bench_pair(robot, fmu_dir, cache, v, args.t_end, args.repeat) for v in args.fmi]
    up.append(_uptime())
    report(results, args.t_end, args.repeat, up)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
