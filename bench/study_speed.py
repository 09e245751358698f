"""Benchmark of ``robotfmu.study`` on Dask: many runs of the 3 s paper scenario.

    python bench/study_speed.py [--runs 10000] [--runs-1 2000] [--serial 200] [--batch N]
                                [--fmu-dir DIR] [--tasks-1 400]

The paper scenario (PUMA 560, default backward-difference controller, every joint 0 -> 1 rad
in 2 s, T_s = 0.01 s, 3 s, FMI 3.0 pair through robotfmu.master's fastest engine) with the
controller's link masses drawn per run (normal, 1 %), so no two runs are the same. Measured:

1. serial: ``--serial`` runs in this process on one FmuRunner (one master session reused) --
   the per-run cost without Dask, split into the master's run (FMUs + stepping engine) and the
   study's Python around it (scenario -> start values, metrics);
2. 1 worker: ``--runs-1`` runs on a LocalCluster of 1 worker process (1 thread);
3. 2 workers: ``--runs`` runs on a LocalCluster of 2 worker processes (1 thread each) -- the
   issue's target is 10,000 runs in <= 120 s wall;
4. per run, the time inside the runs on the workers (their ``wall_time_s`` column, summed) and
   the scheduler's overhead: (wall x workers - that sum) / runs, with the automatic task size
   and with one run per task (``--tasks-1`` runs); and the worker processes' CPU time per run
   (if it stays while the time inside the runs grows with 2 workers, the workers did not get a
   core each: other load on the machine).

Speed-up = rate on 2 workers / rate on 1 worker (target >= 1.8). The clusters are started
before the clock starts (their start-up is printed apart). Run by hand, not in CI; numbers
depend on the machine's load: ``uptime`` is printed before and after.
"""

from __future__ import annotations

import argparse
import subprocess
import tempfile
import time
import warnings
from pathlib import Path


def spec_for(runs: int):
    from robotfmu.study import study_from_dict

    return study_from_dict(
        {
            "name": "bench",
            "title": "3 s paper scenario, nominal link masses drawn (1 %)",
            "seed": 1,
            "samples": runs,
            "base": {"t_end": 3.0, "ts": 0.01},
            "factors": {
                "nominal_mass_scale": {
                    "distribution": "normal",
                    "mean": 1.0,
                    "std": 0.01,
                    "low": 0.95,
                    "high": 1.05,
                },  # fmt: skip
            },
        }
    )


def uptime() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def serial(spec, fmu_dir: Path, runs: int) -> dict:
    """Runs in this process, each split into scenario -> start values, the master's run and
    the metrics (the same steps as robotfmu.study.worker.execute_run)."""
    from robotfmu.closed_loop import ensure_fmus
    from robotfmu.study.metrics import run_metrics
    from robotfmu.study.runs import run_point
    from robotfmu.study.scenario import scenario
    from robotfmu.study.worker import FmuPair, FmuPlugin, execute_run

    pf, cf = ensure_fmus(spec.robot, fmu_dir, "3.0")
    plugin = FmuPlugin(FmuPair.from_files(pf, cf, spec.robot.n, "3.0"))
    plugin.setup()
    runner = plugin.runner()
    execute_run(runner, spec, 0)  # warm-up: loads and instantiates the FMUs once
    t_scen = t_sim = t_met = 0.0
    errors, engine = [], ""
    for i in range(runs):
        t0 = time.perf_counter()
        scen = scenario(spec.robot, run_point(spec, i).values)
        t1 = time.perf_counter()
        arrays, engine = runner.simulate(scen)
        t2 = time.perf_counter()
        m = run_metrics(arrays, ts=scen.ts, voltage_limit=scen.voltage_limit,
                        amplifier_limit=scen.plant.voltage_limit,
                        resistance=scen.plant.resistance)  # fmt: skip
        t3 = time.perf_counter()
        t_scen, t_sim, t_met = t_scen + t1 - t0, t_sim + t2 - t1, t_met + t3 - t2
        errors.append(m["max_error_rad"])
    plugin.teardown()
    return {
        "per_run": (t_scen + t_sim + t_met) / runs,
        "scenario": t_scen / runs,
        "master": t_sim / runs,
        "metrics": t_met / runs,
        "engine": engine,
        "max_error": max(errors),
    }


def on_cluster(spec, fmu_dir: Path, workers: int, runs: int, batch: int | None) -> dict:
    from distributed import Client, LocalCluster

    from robotfmu.study.runner import run_study
    from robotfmu.study.table import read_rows

    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cluster = LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
        )
    client = Client(cluster)
    startup = time.perf_counter() - t0
    try:
        client.wait_for_workers(workers)
        cpu0 = client.run(time.process_time)
        with tempfile.TemporaryDirectory() as out:
            t0 = time.perf_counter()
            res = run_study(spec, out, limit=runs, client=client, fmu_dir=fmu_dir,
                            batch_size=batch, figures=False)  # fmt: skip
            wall = time.perf_counter() - t0
            in_runs = sum(r["wall_time_s"] for r in read_rows(res.table))
        cpu1 = client.run(time.process_time)
        cpu = sum(cpu1[w] - cpu0[w] for w in cpu1 if w in cpu0)
    finally:
        client.close()
        cluster.close()
    return {
        "startup": startup,
        "wall": wall,
        "done": res.done,
        "failed": res.failed,
        "in_runs": in_runs,  # the workers' time inside execute_run, summed over the runs
        "cpu": cpu,  # the worker processes' CPU time, summed
        "workers": workers,
    }


def _overhead(what: str, r: dict) -> None:
    """Per run: the time a worker spent inside the runs, and what the cluster added on top
    (worker-seconds of wall time not inside a run: scheduling, transfer, client, idling)."""
    inside = r["in_runs"] / r["done"]
    over = (r["wall"] * r["workers"] - r["in_runs"]) / r["done"]
    print(
        f"  {what}: {1e3 * inside:.2f} ms per run inside the workers' runs (worker CPU "
        f"{1e3 * r['cpu'] / r['done']:.2f} ms per run), {1e3 * over:.2f} ms per run of "
        "scheduler/transfer/idle overhead (worker-seconds)"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=10_000, help="runs on 2 workers (10000)")
    ap.add_argument("--runs-1", type=int, default=2000, help="runs on 1 worker (2000)")
    ap.add_argument("--serial", type=int, default=200, help="runs in this process (200)")
    ap.add_argument("--tasks-1", type=int, default=400, help="runs with one run per task (400)")
    ap.add_argument("--batch", type=int, default=None, help="runs per task (default: automatic)")
    ap.add_argument("--fmu-dir", default=None, help="FMU folder (default: a temporary one)")
    args = ap.parse_args()
    print(f"before: {uptime()}")
    tmp = tempfile.TemporaryDirectory()
    fmu_dir = Path(args.fmu_dir or tmp.name)
    spec = spec_for(max(args.runs, args.runs_1, args.serial, args.tasks_1))
    s = serial(spec, fmu_dir, args.serial)
    print(
        f"serial ({args.serial} runs, one process): {1e3 * s['per_run']:.2f} ms per run = "
        f"master run {1e3 * s['master']:.2f} ms (engine {s['engine']}) + scenario -> start "
        f"values {1e3 * s['scenario']:.2f} ms + metrics {1e3 * s['metrics']:.2f} ms; max |e| "
        f"over the runs {s['max_error']:.3g} rad"
    )
    rate1 = None
    if args.runs_1 > 0:
        one = on_cluster(spec, fmu_dir, 1, args.runs_1, args.batch)
        rate1 = one["done"] / one["wall"]
        print(
            f"1 worker: {one['done']} runs in {one['wall']:.1f} s ({1e3 / rate1:.2f} ms per run; "
            f"cluster start-up {one['startup']:.1f} s), {one['failed']} failed"
        )
        _overhead("1 worker, automatic task size", one)
    if args.runs > 0:
        two = on_cluster(spec, fmu_dir, 2, args.runs, args.batch)
        rate2 = two["done"] / two["wall"]
        print(
            f"2 workers: {two['done']} runs in {two['wall']:.1f} s ({1e3 / rate2:.2f} ms per "
            f"run; cluster start-up {two['startup']:.1f} s), {two['failed']} failed; target "
            "<= 120 s for 10,000 runs"
        )
        _overhead("2 workers, automatic task size", two)
        if rate1:
            print(f"speed-up 1 -> 2 workers: {rate2 / rate1:.2f} (target >= 1.8)")
    if args.tasks_1 > 0:
        single = on_cluster(spec, fmu_dir, 1, args.tasks_1, 1)
        _overhead(f"1 worker, one run per task ({single['done']} runs)", single)
    print(f"after: {uptime()}")


if __name__ == "__main__":
    main()
