"""robotfmu.study on Dask: one LocalCluster of 2 worker processes for the module.

- a 12-run study equals the same 12 runs done one by one through ``robotfmu.master.cosimulate``,
  row for row, and the table is the same for other task sizes (completion orders);
- a run the FMU refuses is a row with status "error" and the FMU's message;
- a worker killed mid-study still gives every row exactly once, with the same numbers;
- a rerun into the same folder runs only the missing runs (after a cut-off last line);
- a bad FMU parameter name is refused before any run;
- the energy drawn closes the energy balance of the arm (physics, not the same formula).
"""

from __future__ import annotations

import math
import os
import re
import signal
import warnings
from collections import Counter

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")

from dask_client import local_client  # noqa: E402
from doc_claims import (  # noqa: E402
    NUMBER,
    STUDIES_MD,
    check_digits,
    printed,
    same_digits,
    table,
    to_float,
)

from robotfmu.analysis import ALTERNATING_FLOOR_V  # noqa: E402
from robotfmu.study import StudyError, study_from_dict  # noqa: E402
from robotfmu.study.runs import run_point  # noqa: E402
from robotfmu.study.scenario import scenario  # noqa: E402
from robotfmu.study.table import read_rows  # noqa: E402

SPEC = {
    "name": "twelve",
    "seed": 7,
    "samples": 3,
    "base": {"t_end": 1.0, "duration": 0.8, "goal": 0.4},  # the paper's speeds
    "factors": {
        "payload_mass": [0.0, 1.5],
        "nominal_km_scale": {
            "distribution": "normal",
            "mean": 1.0,
            "std": 0.05,
            "low": 0.9,
            "high": 1.1,
        },  # fmt: skip
    },
    "variants": [{"name": "backward"}, {"name": "tustin", "method": "tustin", "delay": 1}],
}


@pytest.fixture(scope="module")
def client():
    with local_client(2) as c:
        yield c


@pytest.fixture(scope="module")
def spec():
    return study_from_dict(SPEC)


@pytest.fixture(scope="module")
def study(spec, client, fmu_dir, tmp_path_factory):
    """The 12-run study, run once for the module: (output folder, rows)."""
    from robotfmu.study.runner import run_study

    out = tmp_path_factory.mktemp("study12")
    res = run_study(spec, out, client=client, fmu_dir=fmu_dir, progress=lambda *a, **k: None)
    assert res.done == 12 and res.new == 12 and res.failed == 0
    return out, read_rows(res.table)


def _numbers(rows):
    """The rows without the wall time (the only column that depends on the machine); NaN as a
    string so that equal rows compare equal."""
    return [{k: ("nan" if v != v else v) for k, v in r.items() if k != "wall_time_s"} for r in rows]


def test_the_local_workers_run_with_the_study_configuration(client):
    """Each worker process of the study's LocalCluster holds WORKER_CONFIG (handed on by its
    nanny) and glibc's heap settings in its environment, and the scheduler its tick."""
    import dask

    def seen():
        keys = ("distributed.worker.profile.enabled", "distributed.admin.tick.interval",
                "distributed.worker.memory.monitor-interval")  # fmt: skip
        env = ("MALLOC_TRIM_THRESHOLD_", "MALLOC_MMAP_THRESHOLD_")
        return {k: dask.config.get(k) for k in keys}, {k: os.environ.get(k) for k in env}

    per_worker = client.run(seen)
    assert len(per_worker) == 2
    for config, env in per_worker.values():
        assert config == {
            "distributed.worker.profile.enabled": False,
            "distributed.admin.tick.interval": "500ms",
            "distributed.worker.memory.monitor-interval": "500ms",
        }
        assert env == {"MALLOC_TRIM_THRESHOLD_": str(64 * 2**20),
                       "MALLOC_MMAP_THRESHOLD_": str(16 * 2**20)}  # fmt: skip
    monitor = client.run(
        lambda dask_worker: dask_worker.periodic_callbacks["monitor"].callback_time
    )
    assert set(monitor.values()) == {2000.0}  # [ms]
    tick = client.run_on_scheduler(lambda dask_scheduler: dask_scheduler._tick_interval)
    assert tick == 0.5


def test_the_local_cluster_leaves_this_process_environment_as_it_was(monkeypatch):
    """The nannies put the workers' MALLOC_* variables into the spawning process's environment;
    local_cluster takes them out again (a value there before stays)."""
    from robotfmu.study.scheduler import local_cluster

    monkeypatch.delenv("MALLOC_MMAP_THRESHOLD_", raising=False)
    monkeypatch.setenv("MALLOC_TRIM_THRESHOLD_", "12345")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        client, cluster = local_cluster(1)
    try:
        assert "MALLOC_MMAP_THRESHOLD_" not in os.environ
        assert os.environ["MALLOC_TRIM_THRESHOLD_"] == "12345"
        got = client.run(lambda: os.environ.get("MALLOC_MMAP_THRESHOLD_"))
        assert list(got.values()) == [str(16 * 2**20)]
    finally:
        client.close()
        cluster.close()


def test_a_worker_started_by_hand_takes_the_study_configuration_from_its_yaml(tmp_path):
    """``python -m robotfmu.study.scheduler`` writes WORKER_CONFIG as Dask YAML; a ``dask
    worker`` started with it (DASK_CONFIG) holds the same settings and environment as the
    local cluster's workers."""
    import subprocess
    import sys

    import dask
    from distributed import Client, LocalCluster

    from robotfmu.study.scheduler import WORKER_CONFIG

    text = subprocess.run([sys.executable, "-m", "robotfmu.study.scheduler"], check=True,
                          capture_output=True, text=True).stdout  # fmt: skip
    (tmp_path / "robotfmu.yaml").write_text(text)
    collected = dask.config.collect(paths=[str(tmp_path)], env={})
    for key, value in WORKER_CONFIG.items():
        assert dask.config.get(key, config=collected) == value, key
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cluster = LocalCluster(n_workers=0, processes=True, dashboard_address=None)
    env = {**os.environ, "DASK_CONFIG": str(tmp_path)}
    worker = subprocess.Popen(
        [sys.executable, "-m", "dask", "worker", cluster.scheduler_address, "--nthreads", "1"],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        with Client(cluster) as client:
            client.wait_for_workers(1, timeout=60)
            seen = client.run(
                lambda: (
                    dask.config.get("distributed.admin.tick.interval"),
                    os.environ.get("MALLOC_MMAP_THRESHOLD_"),
                )  # fmt: skip
            )
        assert list(seen.values()) == [("500ms", str(16 * 2**20))]
    finally:
        worker.terminate()
        worker.wait(timeout=30)
        cluster.close()


def test_study_equals_runs_one_by_one_through_the_master(spec, study, fmu_dir):
    from robotfmu.master import cosimulate
    from robotfmu.study.metrics import run_metrics

    out, rows = study
    assert [r["run"] for r in rows] == list(range(12))
    assert {r["variant"] for r in rows} == {"backward", "tustin"}
    assert (out / "spec.toml").is_file() and (out / "summary.md").is_file()
    assert (out / "stability_map.png").is_file() and (out / "metrics_vs_payload_mass.png").is_file()
    n = spec.robot.n
    conn = []
    for j in range(1, n + 1):
        conn += [
            (f"plant.q_enc{j}", f"controller.q{j}"),
            (f"plant.qd{j}", f"controller.qd{j}"),
            (f"controller.V{j}", f"plant.V{j}"),
        ]
    fams = {"e": "controller.e", "V": "controller.V", "i": "plant.i"}
    record = [f"{p}{j}" for p in fams.values() for j in range(1, n + 1)]
    paths = {k: str(next(fmu_dir.glob(f"*_{k}_fmi3.fmu"))) for k in ("plant", "controller")}
    for row in rows:
        point = run_point(spec, row["run"])
        assert row["payload_mass"] == point.values["payload_mass"]
        assert row["nominal_km_scale"] == point.values["nominal_km_scale"]
        scen = scenario(spec.robot, point.values)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = cosimulate(
                paths, conn, scen.ts, scen.t_end, start_values=scen.start_values, record=record
            )
        arrays = {"t": res.time}
        for key, prefix in fams.items():
            arrays[key] = np.column_stack([res[f"{prefix}{j}"] for j in range(1, n + 1)])
        ref = run_metrics(
            arrays,
            ts=scen.ts,
            voltage_limit=scen.voltage_limit,
            amplifier_limit=scen.plant.voltage_limit,
            resistance=scen.plant.resistance,
        )
        assert row["status"] == "ok" and row["error"] == "" and row["engine"] == res.engine
        for key, value in ref.items():
            same = row[key] == value or (value != value and row[key] != row[key])  # NaN == NaN
            assert same, f"run {row['run']} {key}: {row[key]!r} != {value!r}"
    # the factors matter: the payload raises the error
    e = {(r["variant"], r["payload_mass"]): r["max_error_rad"] for r in rows}
    assert e[("backward", 1.5)] > 3 * e[("backward", 0.0)]
    # backward: the z = -1 component stays under the floor; Tustin with a one-sample delay
    # shows it, decaying (0.96-0.97 per tick)
    assert {r["verdict"] for r in rows if r["variant"] == "backward"} == {"below floor"}
    assert all(0.9 < r["growth_per_tick"] < 0.99 for r in rows if r["variant"] == "tustin")


def test_same_table_for_other_task_sizes(spec, study, client, fmu_dir, tmp_path):
    from robotfmu.study.runner import run_study

    res = run_study(spec, tmp_path, client=client, fmu_dir=fmu_dir, batch_size=1, figures=False,
                    progress=lambda *a, **k: None)  # fmt: skip
    assert _numbers(read_rows(res.table)) == _numbers(study[1])


def test_a_killed_worker_still_gives_every_row_once(spec, study, client, fmu_dir, tmp_path):
    """The worker running run 3 dies there, the first time only (a marker file: the same on
    any machine load, no race with a busy worker): Dask runs the lost task again on another
    worker, and every row is there once, with the numbers of the undisturbed study."""
    from robotfmu.study.runner import run_study
    from robotfmu.study.worker import run_batch

    marker = tmp_path / "killed"

    def dies_once_at_run_3(spec, indices, name):
        if 3 in indices:
            try:
                os.close(os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
            except FileExistsError:
                pass  # the second time: runs
            else:
                os.kill(os.getpid(), signal.SIGKILL)  # the worker process dies here
        return run_batch(spec, indices, name)

    quiet = {"figures": False, "progress": lambda *a, **k: None}
    res = run_study(spec, tmp_path / "out", client=client, fmu_dir=fmu_dir, batch_size=1,
                    task=dies_once_at_run_3, **quiet)  # fmt: skip
    assert marker.exists()  # a worker died at run 3
    rows = read_rows(res.table)
    assert [r["run"] for r in rows] == list(range(12))  # every row, once, in order
    assert all(r["status"] == "ok" for r in rows) and res.failed == 0
    assert _numbers(rows) == _numbers(study[1])
    text = res.table.read_text().splitlines()
    assert len(text) == 13 and len(set(text[1:])) == 12


def test_a_run_that_kills_its_worker_is_an_error_row(spec, study, fmu_dir, tmp_path):
    """A task whose run 5 kills the worker process (as a crashing FMU would): Dask gives up on
    it (KilledWorker; allowed-failures = 0 here to keep it short), its batch is split into
    single runs, and only run 5 becomes an error row; every other row is there, once."""
    import dask
    from distributed import Client, LocalCluster

    from robotfmu.study.runner import run_study
    from robotfmu.study.worker import run_batch

    def deadly(spec, indices, name):
        if 5 in indices:
            os._exit(1)
        return run_batch(spec, indices, name)

    with dask.config.set({"distributed.scheduler.allowed-failures": 0}), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cluster = LocalCluster(
            n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None
        )
        with Client(cluster) as c:
            res = run_study(spec, tmp_path, limit=8, client=c, fmu_dir=fmu_dir, batch_size=4,
                            figures=False, progress=lambda *a, **k: None, task=deadly)  # fmt: skip
        cluster.close()
    rows = read_rows(res.table)
    assert [r["run"] for r in rows] == list(range(8)) and res.failed == 1
    assert rows[5]["status"] == "error"
    assert rows[5]["error"].startswith("the worker running it died")
    ok = [r for r in rows if r["run"] != 5]
    assert all(r["status"] == "ok" for r in ok)
    assert _numbers(ok) == _numbers([r for r in study[1][:8] if r["run"] != 5])


def test_rerun_resumes(spec, study, client, fmu_dir, tmp_path):
    from robotfmu.study.runner import run_study

    quiet = {"client": client, "fmu_dir": fmu_dir, "figures": False,
             "progress": lambda *a, **k: None}  # fmt: skip
    first = run_study(spec, tmp_path, limit=5, **quiet)
    assert first.done == 5 and len(read_rows(first.table)) == 5
    with first.table.open("a") as fh:  # a write cut short by a killed client
        fh.write("5,backward,0.0,0.98")
    seen = []
    again = run_study(spec, tmp_path, on_batch=lambda rows: seen.extend(r["run"] for r in rows),
                      **quiet)  # fmt: skip
    assert sorted(seen) == list(range(5, 12)) and again.new == 7
    assert _numbers(read_rows(again.table)) == _numbers(study[1])
    nothing = run_study(spec, tmp_path, **quiet)
    assert nothing.new == 0 and nothing.done == 12
    other = study_from_dict({**SPEC, "seed": 8})
    with pytest.raises(StudyError, match="holds the runs of another study.*seed"):
        run_study(other, tmp_path, **quiet)


def test_a_failing_run_is_a_row_with_the_fmu_message(client, fmu_dir, tmp_path):
    from robotfmu.study.runner import run_study

    spec = study_from_dict({"name": "err", "base": {"t_end": 0.2},
                            "factors": {"plant.rtol": [1e-10, 1e-15, 1e-9]}})  # fmt: skip
    res = run_study(spec, tmp_path, client=client, fmu_dir=fmu_dir, progress=lambda *a, **k: None)
    rows = read_rows(res.table)
    assert [r["status"] for r in rows] == ["ok", "error", "ok"] and res.failed == 1
    bad = rows[1]
    assert bad["plant.rtol"] == 1e-15
    assert "rtol = 1.0000000000000001e-15 is below its minimum 1e-14" in bad["error"]
    assert "fmi3SetFloat64" in bad["error"] and np.isnan(bad["max_error_rad"])
    assert "run 1 (base): FMU instance 'plant'" in (tmp_path / "summary.md").read_text()


def test_failure_counts_after_a_resume(client, fmu_dir, tmp_path, capsys):
    """A first pass with an error row (run 1), then a resume: the result, the progress line and
    the CLI line count that row (runs.csv and summary.md hold it)."""
    from robotfmu.cli import main
    from robotfmu.study.runner import run_study

    text = 'name = "err"\n[base]\nt_end = 0.2\n[factors]\n"plant.rtol" = [1e-10, 1e-15, 1e-9]\n'
    path = tmp_path / "err.toml"
    path.write_text(text)
    spec = study_from_dict({"name": "err", "base": {"t_end": 0.2},
                            "factors": {"plant.rtol": [1e-10, 1e-15, 1e-9]}})  # fmt: skip
    out = tmp_path / "out"
    first = run_study(spec, out, limit=2, client=client, fmu_dir=fmu_dir, figures=False,
                      progress=lambda *a, **k: None)  # fmt: skip
    assert (first.done, first.failed, first.new) == (2, 1, 2)
    seen = []

    def show(p, final=False):
        seen.append((p.done, p.failed, p.line()))

    again = run_study(spec, out, client=client, fmu_dir=fmu_dir, figures=False, progress=show)
    assert (again.done, again.failed, again.new) == (3, 1, 1)
    assert seen[-1][:2] == (3, 1) and "failed 1," in seen[-1][2]
    assert all(f == 1 for _, f, _ in seen)  # never 0 on the way
    argv = ["study", str(path), "--scheduler", client.scheduler.address, "--out", str(out),
            "--fmu-dir", str(fmu_dir)]  # fmt: skip
    assert main(argv) == 0
    assert "(3 runs, 1 failed; nothing left to run" in capsys.readouterr().out
    assert "3 of 3 runs in the table, 1 failed" in (out / "summary.md").read_text()


def test_unknown_fmu_parameter_is_refused_before_any_run(client, fmu_dir, tmp_path):
    from robotfmu.study.runner import run_study

    spec = study_from_dict({"name": "typo", "base": {"t_end": 0.2},
                            "factors": {"controller.Kpp": [1.0, 2.0]}})  # fmt: skip
    with pytest.raises(StudyError, match=r"controller FMU .* has no variable 'Kpp'.*'Kp'"):
        run_study(spec, tmp_path, client=client, fmu_dir=fmu_dir)
    assert not (tmp_path / "runs.csv").exists()
    spec = study_from_dict({"name": "typo", "base": {"t_end": 0.2, "plant.enc_counts": 1.5}})
    with pytest.raises(StudyError, match=r"plant.enc_counts = 1.5: it is an integer"):
        run_study(spec, tmp_path, client=client, fmu_dir=fmu_dir)


def test_cli_on_an_existing_scheduler(client, fmu_dir, tmp_path, capsys):
    """``robotfmu study PATH.toml --scheduler ADDRESS``: the existing cluster's workers run it."""
    from robotfmu.cli import main

    spec = tmp_path / "tiny.toml"
    spec.write_text(
        'name = "tiny"\n[base]\nt_end = 0.2\n[factors]\nts = [0.01, 0.005]\n'
        "encoder_counts = [0, 4096]\n"
    )
    out = tmp_path / "out"
    argv = ["study", str(spec), "--scheduler", client.scheduler.address, "--out", str(out),
            "--fmu-dir", str(fmu_dir), "--no-figures"]  # fmt: skip
    assert main(argv) == 0
    assert f"table: {out / 'runs.csv'} (4 runs, 0 failed; 4 runs in " in capsys.readouterr().out
    rows = read_rows(out / "runs.csv")
    assert [(r["ts"], r["encoder_counts"]) for r in rows] == [
        (0.01, 0), (0.01, 4096), (0.005, 0), (0.005, 4096)
    ]  # fmt: skip
    # a 4096-count encoder quantizes q: the error differs from the ideal encoder's
    assert rows[1]["max_error_rad"] != rows[0]["max_error_rad"]
    assert (out / "spec.toml").read_text() == spec.read_text()
    assert main(argv) == 0  # a rerun: nothing left to do
    assert "(4 runs, 0 failed; nothing left to run, every run was in the table)" in (
        capsys.readouterr().out
    )


def _rows_one_by_one(spec, fmu_dir, runs: int) -> list[dict]:
    """Runs 0 .. runs-1 of ``spec`` in this process, on one runner (one reused session)."""
    from robotfmu.study.worker import FmuPair, FmuPlugin, execute_run

    paths = [next(fmu_dir.glob(f"*_{k}_fmi3.fmu")) for k in ("plant", "controller")]
    plugin = FmuPlugin(FmuPair.from_files(*paths, spec.robot.n, "3.0"))
    plugin.setup()
    try:
        return [execute_run(plugin.runner(), spec, i) for i in range(runs)]
    finally:
        plugin.teardown()


def test_base_runs_reproduce_the_experiments_engine(fmu_dir):
    """The study's runs (plant q_enc wired, one master session reused) against
    robotfmu.experiments.engine.simulate_fmu (fresh co-simulation per run, plant q wired) at the
    same tolerances: Tustin, backward, Tustin with Kb = 0 -- the README's 91.1 / 1.23 / 0.066
    mrad, and the z = -1 verdicts."""
    from robotfmu.control import ControllerConfig
    from robotfmu.experiments.engine import simulate_fmu

    variants = [
        {"name": "tustin", "method": "tustin"},
        {"name": "backward"},
        {"name": "kb0", "method": "tustin", "kb_scale": 0.0},
    ]
    base = {"t_end": 3.0, "rtol": 1e-10, "atol": 1e-12}
    spec = study_from_dict({"name": "paper", "base": base, "variants": variants})
    rows = _rows_one_by_one(spec, fmu_dir, 3)
    robot = spec.robot
    plants = [robot, robot, robot.replace(back_emf_constant=0.0)]
    for row, plant, method in zip(rows, plants, ("tustin", "backward", "tustin"), strict=True):
        ref = simulate_fmu(plant, ControllerConfig(method=method), 0.01, 3.0, fmu_dir=fmu_dir)
        m = ref.metrics()
        assert row["max_error_rad"] == pytest.approx(float(np.max(m["max_error"])), rel=1e-9)
        assert row["peak_voltage_V"] == pytest.approx(float(np.max(m["peak_voltage"])), rel=1e-9)
        assert row["saturation_time_s"] == pytest.approx(float(np.max(m["saturation_time"])))
    assert [round(1e3 * r["max_error_rad"], 3) for r in rows] == [91.141, 1.229, 0.066]
    # the z = -1 component: grows (Tustin), stays under the 1 mV floor (backward: nothing to
    # measure), decays barely inside the unit circle within 3 s (Tustin, Kb = 0)
    assert [r["verdict"] for r in rows] == ["unstable", "below floor", "stable"]
    assert rows[0]["growth_per_tick"] > 1.04 and np.isnan(rows[1]["growth_per_tick"])
    assert 0.99 < rows[2]["growth_per_tick"] < 1.0


def test_a_ts_factor_that_does_not_divide_the_xml_period_runs(fmu_dir):
    """T_s = 3 ms and 7 ms (the controller FMU's XML period is 0.01 s) on one reused session:
    rows "ok" that equal a fresh co-simulation at that T_s (were: every such run an error row,
    refused against the XML's period before loading)."""
    from robotfmu.control import ControllerConfig
    from robotfmu.experiments.engine import simulate_fmu

    base = {"t_end": 0.21, "rtol": 1e-10, "atol": 1e-12}
    spec = study_from_dict({"name": "ts", "base": base, "factors": {"ts": [0.003, 0.007]}})
    rows = _rows_one_by_one(spec, fmu_dir, 2)
    got = [(r["ts"], r["status"], r["error"]) for r in rows]
    assert got == [(0.003, "ok", ""), (0.007, "ok", "")]
    for row in rows:
        ref = simulate_fmu(spec.robot, ControllerConfig(), row["ts"], 0.21, fmu_dir=fmu_dir)
        m = ref.metrics()
        assert row["max_error_rad"] == pytest.approx(float(np.max(m["max_error"])), rel=1e-9)
    assert rows[0]["max_error_rad"] < rows[1]["max_error_rad"]  # a faster loop tracks closer


def test_energy_drawn_closes_the_energy_balance(fmu_dir):
    """E = int sum V i dt (the study's column) against the arm's energy balance from the same
    run's other signals: Joule losses int i^2 R, viscous losses int G^2 Bm qd^2, and the change of
    potential and kinetic energy (robotfmu.dynamics). Km = Kb (SI) on the PUMA 560, so the
    back-EMF's electrical power is the motors' mechanical power."""
    from robotfmu import dynamics
    from robotfmu.master import cosimulate
    from robotfmu.study.metrics import run_metrics

    spec = study_from_dict({"name": "energy", "base": {"t_end": 2.5, "ts": 0.0025}})
    robot = spec.robot
    assert np.array_equal(robot.torque_constant, robot.back_emf_constant)
    scen = scenario(robot, dict(spec.base))
    n = robot.n
    conn = [(f"plant.q_enc{j}", f"controller.q{j}") for j in range(1, n + 1)]
    conn += [(f"plant.qd{j}", f"controller.qd{j}") for j in range(1, n + 1)]
    conn += [(f"controller.V{j}", f"plant.V{j}") for j in range(1, n + 1)]
    fams = {"e": "controller.e", "V": "controller.V", "i": "plant.i", "q": "plant.q",
            "qd": "plant.qd"}  # fmt: skip
    record = [f"{p}{j}" for p in fams.values() for j in range(1, n + 1)]
    paths = {k: str(next(fmu_dir.glob(f"*_{k}_fmi3.fmu"))) for k in ("plant", "controller")}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = cosimulate(paths, conn, scen.ts, scen.t_end, start_values=scen.start_values,
                         record=record)  # fmt: skip
    a = {k: np.column_stack([res[f"{p}{j}"] for j in range(1, n + 1)]) for k, p in fams.items()}
    a["t"] = res.time
    row = run_metrics(a, ts=scen.ts, voltage_limit=scen.voltage_limit,
                      amplifier_limit=robot.voltage_limit, resistance=robot.resistance)  # fmt: skip
    h, R, V = scen.ts, robot.resistance, a["V"]
    i_end = a["i"][1:] - (V[1:] - V[:-1]) / R
    joule = float(np.sum(0.5 * (a["i"][:-1] ** 2 + i_end**2) * R) * h)
    b = robot.gear_ratio**2 * robot.viscous_friction
    visc = float(np.sum(0.5 * (a["qd"][:-1] ** 2 + a["qd"][1:] ** 2) * b) * h)
    mech = float(
        dynamics.potential_energy(robot, a["q"][-1])
        - dynamics.potential_energy(robot, a["q"][0])
        + dynamics.kinetic_energy(robot, a["q"][-1], a["qd"][-1])
        - dynamics.kinetic_energy(robot, a["q"][0], a["qd"][0])
    )
    balance = joule + visc + mech
    assert mech > 10.0  # the arm is lifted: a real term, not a rounding
    assert row["energy_J"] == pytest.approx(balance, rel=5e-4), (row["energy_J"], balance)


# -- docs/studies.md: the shipped study ------------------------------------------------------
@pytest.fixture(scope="module")
def shipped(client, fmu_dir, tmp_path_factory):
    """The shipped study payload_mismatch (1024 runs) on the module's two workers: (spec, rows
    per variant)."""
    from robotfmu.study import load_study
    from robotfmu.study.runner import run_study

    spec = load_study("payload_mismatch")
    out = tmp_path_factory.mktemp("payload_mismatch")
    quiet = {"figures": False, "progress": lambda *a, **k: None, "margin": False}
    res = run_study(spec, out, client=client, fmu_dir=fmu_dir, **quiet)
    rows = read_rows(res.table)
    assert len(rows) == 1024 and all(r["status"] == "ok" for r in rows)
    return spec, {v.name: [r for r in rows if r["variant"] == v.name] for v in spec.variants}


STUDY_TABLE = "| discretization | payload tolerated (model mass exact) |"
STUDY_ROWS = {
    "backward difference (default)": "backward",
    "matched pole-zero": "matched",
    "Tustin, Kb = 0": "tustin, Kb = 0",
    "Tustin, full back-EMF": "tustin, full back-EMF",
}


def _numbers_in(text: str) -> list[str]:
    return re.findall(rf"(?<![\w.]){NUMBER}", text)


def _tolerated_payload(spec, rows, scale: float) -> float:
    """The largest payload up to which every run at model mass ``scale`` stays in the limit."""
    levels = sorted(spec.factors["payload_mass"].values)
    worst = {p: max(r["max_error_rad"] for r in rows if r["nominal_mass_scale"] == scale
                    and r["payload_mass"] == p) for p in levels}  # fmt: skip
    top = 0
    while top + 1 < len(levels) and worst[levels[top + 1]] <= spec.error_limit:
        top += 1
    assert worst[levels[0]] <= spec.error_limit
    return levels[top]


def test_readme_study_numbers(shipped, paper_runs):
    """docs/studies.md's table and prose on the shipped study, recomputed from its 1024 runs
    (digits; counts exact): per discretization the payload and the model mass scale tolerated within
    0.008 rad (robotfmu.study.summary.tolerance) with the worst error inside and at the first
    level beyond, P(max |e| > 8 mrad) over the grid, the z = -1 verdicts; the tolerated payload
    at 0.85x and 0.7x, the worst error at 1.3x with 1.5 kg, and Tustin's error range."""
    from robotfmu.study.summary import _at_base, tolerance

    spec, runs = shipped
    lines = table(STUDIES_MD, STUDY_TABLE)
    assert set(lines) == set(STUDY_ROWS)
    n_runs = int(to_float(printed(STUDIES_MD, "z = −1 mode ({} runs each)")[0]))
    bad = []

    def same(where, texts, values):
        ok = len(texts) == len(values)
        if not (ok and all(same_digits(v, t) for t, v in zip(texts, values, strict=True))):
            bad.append(f"{where}: prints {texts}, computed {values}")

    def worst_at(rows, factor, level):
        return max(r["max_error_rad"] for r in _at_base(spec, rows, factor) if r[factor] == level)

    for name, variant in STUDY_ROWS.items():
        rows = runs[variant]
        payload, scale, p_text, mode = lines[name]
        e = np.array([r["max_error_rad"] for r in rows])
        assert len(rows) == n_runs
        t = tolerance(spec, rows, "payload_mass")
        if math.isnan(t["lo"]):  # none tolerated: the smallest error anywhere
            assert payload.startswith("none (≥") and "everywhere" in payload, payload
            same(f"{name} payload", _numbers_in(payload), [1e3 * e.min()])
        else:
            assert t["lo"] == 0.0 and payload.startswith("≤"), payload
            above = worst_at(rows, "payload_mass", t["above"])
            values = [t["hi"], 1e3 * t["worst"], 1e3 * above, t["above"]]
            same(f"{name} payload", _numbers_in(payload), values)
        t = tolerance(spec, rows, "nominal_mass_scale")
        if math.isnan(t["lo"]):
            assert scale == "none", scale
        else:
            beyond = t["below"] if not math.isnan(t["below"]) else t["above"]
            values = [t["lo"], t["hi"], 1e3 * worst_at(rows, "nominal_mass_scale", beyond), beyond]
            same(f"{name} mass scale", _numbers_in(scale), values)
        same(f"{name} P", [p_text], [float(np.mean(e > spec.error_limit))])
        verdicts = Counter(r["verdict"] for r in rows)
        if variant in ("backward", "matched"):
            assert verdicts == {"below floor": n_runs} and mode.startswith("below the"), mode
            if _numbers_in(mode):  # "below the 1 mV floor in all"
                same(f"{name} floor", _numbers_in(mode), [1e3 * ALTERNATING_FLOOR_V])
        elif mode == "grows in all, saturating":
            assert verdicts == {"unstable": n_runs}
            assert all(r["saturation_time_s"] > 0 for r in rows)
        else:
            # "below floor": a mode that did not decay but ended under the floor (the one rule)
            counts = [verdicts[v] for v in ("unstable", "marginal", "stable", "below floor")]
            assert sum(counts) == n_runs
            same(f"{name} z = -1", _numbers_in(mode), counts)
    assert not bad, "\n".join(bad)

    # the prose (the default, backward difference): tolerated payloads at 0.85x and 0.7x, the
    # worst error with 1.5 kg at 1.3x; Tustin on the torque-source drive and on the real motor
    dflt = runs["backward"]
    less = [_tolerated_payload(spec, dflt, 0.85), 0.85, _tolerated_payload(spec, dflt, 0.7), 0.7]
    check_digits(STUDIES_MD, "tolerates less ({} kg at {}×, {} kg at {}×)", *less)
    assert _tolerated_payload(spec, dflt, 1.3) >= 1.5
    w = max(r["max_error_rad"] for r in dflt
            if r["nominal_mass_scale"] == 1.3 and r["payload_mass"] == 1.5)  # fmt: skip
    check_digits(STUDIES_MD, "(at {}×, {} kg stays within {} mrad)", 1.3, 1.5, 1e3 * w)
    kb0 = Counter(r["verdict"] for r in runs["tustin, Kb = 0"])
    check_digits(STUDIES_MD, "tip it outside in {} of {} runs", kb0["unstable"], n_runs)
    full = np.array([r["max_error_rad"] for r in runs["tustin, full back-EMF"]])
    check_digits(STUDIES_MD, "its error over the grid is {}–{} rad", full.min(), full.max())
    tustin = 1e3 * float(np.max(paper_runs["tustin"].metrics()["max_error"]))
    check_digits(STUDIES_MD, "({} mrad with exact constants, `robotfmu run`)", tustin)
