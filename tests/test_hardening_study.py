"""Hardening of robotfmu.study (issue 19, second round): a task the cluster cancels or loses
is never a result (resubmitted a bounded number of times, then the study stops saying how many
runs are missing, and a rerun does them); Ctrl-C with the scheduler gone ends at once; one
client per --out (a lock) and a table that never holds a run twice, whatever lines it was
left with; a FMU parameter set in one variant only; bounds on a range and on the draw
pre-check; a resume whose first pass has an error row keeps counting it."""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest

pytest.importorskip("distributed")

from dask_client import local_client

from robotfmu.study import StudyError, study_from_dict  # noqa: E402
from robotfmu.study import runs as runs_module  # noqa: E402
from robotfmu.study.table import StudyTable, read_rows  # noqa: E402

SIX = {"name": "six", "base": {"t_end": 0.2}, "factors": {"payload_mass": [0.0, 0.5, 1.0],
       "encoder_counts": [0, 4096]}}  # fmt: skip
QUIET = {"figures": False, "progress": lambda *a, **k: None}


@pytest.fixture(scope="module")
def client():
    with local_client(2) as c:
        yield c


def _cancelling_task(marker: Path | None):
    """A Dask task that cancels its own future (as the scheduler does when it drops the
    client) when its batch holds run 2: once if ``marker`` (a file made then), else always."""
    from robotfmu.study.worker import run_batch

    def task(spec, indices, name):
        if 2 in indices and (marker is None or not marker.exists()):
            import time

            from distributed import Future, get_client, get_worker

            if marker is not None:
                marker.touch()
            c = get_client()
            c.cancel([Future(get_worker().get_current_task(), c)], force=True)
            time.sleep(2)  # cancelled meanwhile: this result is never seen
        return run_batch(spec, indices, name)

    return task


def _numbers(rows):
    """The rows without the wall time; NaN as a string so that equal rows compare equal."""
    return [{k: ("nan" if v != v else v) for k, v in r.items() if k != "wall_time_s"} for r in rows]


def test_a_cancelled_task_is_resubmitted_not_written_as_an_error(client, fmu_dir, tmp_path):
    from robotfmu.study.runner import run_study

    spec = study_from_dict(SIX)
    res = run_study(spec, tmp_path / "a", client=client, fmu_dir=fmu_dir, batch_size=2,
                    task=_cancelling_task(tmp_path / "once"), **QUIET)  # fmt: skip
    assert (tmp_path / "once").exists()  # it was cancelled once
    rows = read_rows(res.table)
    assert [r["run"] for r in rows] == list(range(6))
    assert [r["status"] for r in rows] == ["ok"] * 6 and res.failed == 0
    plain = run_study(spec, tmp_path / "b", client=client, fmu_dir=fmu_dir, **QUIET)
    assert _numbers(rows) == _numbers(read_rows(plain.table))


def test_runs_the_cluster_keeps_losing_stay_missing_and_a_rerun_does_them(
    client, fmu_dir, tmp_path
):
    from robotfmu.study import runner
    from robotfmu.study.runner import run_study

    spec = study_from_dict(SIX)
    with pytest.raises(RuntimeError) as info:
        run_study(spec, tmp_path, client=client, fmu_dir=fmu_dir, batch_size=2,
                  task=_cancelling_task(None), **QUIET)  # fmt: skip
    msg = str(info.value)
    assert isinstance(info.value, runner.StudyIncomplete) and info.value.missing == 2
    assert f"resubmitted up to {runner.MAX_RESUBMITS} times" in msg
    assert "2 of 6 runs are missing from" in msg and "run the same command again" in msg
    rows = read_rows(tmp_path / "runs.csv")
    assert [r["run"] for r in rows] == [0, 1, 4, 5]  # no error row for the lost ones
    assert all(r["status"] == "ok" for r in rows)
    seen = []
    again = run_study(spec, tmp_path, client=client, fmu_dir=fmu_dir, **QUIET,
                      on_batch=lambda rows: seen.extend(r["run"] for r in rows))  # fmt: skip
    assert sorted(seen) == [2, 3] and again.done == 6 and again.failed == 0


def test_ctrl_c_with_the_scheduler_gone_ends_with_keyboardinterrupt(fmu_dir, tmp_path, monkeypatch):
    """The scheduler goes away, then Ctrl-C: KeyboardInterrupt, and nothing asked of the dead
    scheduler (cancelling the tasks, unregistering the plugin: each would wait for the
    connect timeout, and the client's close then ended in a TimeoutError); the table keeps
    what was written."""
    from distributed import Client, LocalCluster

    asked = []
    for method in ("cancel", "unregister_worker_plugin"):
        real = getattr(Client, method)

        def spy(self, *a, _real=real, _name=method, **k):
            asked.append((_name, self.status))
            return _real(self, *a, **k)

        monkeypatch.setattr(Client, method, spy)

    from robotfmu.study.runner import run_study

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cluster = LocalCluster(
            n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None
        )
    spec = study_from_dict(SIX)

    def scheduler_gone_then_ctrl_c(rows):
        cluster.close()
        raise KeyboardInterrupt

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(KeyboardInterrupt):
            run_study(spec, tmp_path, scheduler=cluster.scheduler_address, fmu_dir=fmu_dir,
                      batch_size=1, on_batch=scheduler_gone_then_ctrl_c, **QUIET)  # fmt: skip
    assert len(read_rows(tmp_path / "runs.csv")) == 1
    assert all(status == "running" for _, status in asked), asked


def test_a_second_client_on_the_same_out_is_refused(client, fmu_dir, tmp_path):
    from robotfmu.study.runner import run_study

    spec = study_from_dict(SIX)
    first = StudyTable(tmp_path, spec)
    try:
        with pytest.raises(StudyError, match=r"is in use by another robotfmu study"):
            StudyTable(tmp_path, spec)
        with pytest.raises(StudyError, match=r"is in use by another robotfmu study"):
            run_study(spec, tmp_path, client=client, fmu_dir=fmu_dir, **QUIET)
    finally:
        first.close()
    assert read_rows(tmp_path / "runs.csv") == []  # the refused client wrote nothing
    res = run_study(spec, tmp_path, client=client, fmu_dir=fmu_dir, limit=2, **QUIET)
    assert res.done == 2  # the lock went with the first table


def _row(table: StudyTable, run: int) -> dict:
    return {"run": run, "variant": "base", "sample": 0, "seed": 0, "payload_mass": 0.0,
            "encoder_counts": 0, "status": "ok", "max_error_rad": 0.1 * run}  # fmt: skip


def test_bad_lines_in_runs_csv_are_dropped_with_a_warning_never_kept(tmp_path):
    """Garbage (a run that is no integer), a cut row that still ends in a newline, a run out of
    range, a row already there: dropped with a warning naming each line, so each run is done
    again and the table never holds a run twice (the summary then reads numbers only)."""
    spec = study_from_dict(SIX)
    t = StudyTable(tmp_path, spec)
    t.append([_row(t, 0), _row(t, 1)])
    t.close()
    path = tmp_path / "runs.csv"
    good = path.read_text()
    header, row0 = good.splitlines()[:2]
    width = len(header.split(","))
    with path.open("a") as fh:
        fh.write(",".join(["abc"] * width) + "\n")  # garbage of the right width
        fh.write("3,base,0.0,0\n")  # a cut row that still ends in a newline
        fh.write(row0.replace("0,", "99,", 1) + "\n")  # run 99 of a 6-run study
        fh.write(row0 + "\n")  # run 0 again
        fh.write("4,base,0.")  # a write cut short: dropped silently
    with pytest.warns(UserWarning, match=r"dropped 4 line\(s\)") as rec:
        t = StudyTable(tmp_path, spec)
    text = str(rec[0].message)
    assert "line 4 (run 'abc' is not a run index 0..5)" in text
    assert f"line 5 (4 fields, not {width})" in text
    assert "line 6 (run '99' is not a run index 0..5)" in text
    assert "line 7 (run 0 is there already)" in text
    assert t.done == {0, 1} and t.failed == 0
    assert t.append([_row(t, 3), _row(t, 0)]) == 1
    t.close()
    rows = read_rows(path)
    assert [r["run"] for r in rows] == [0, 1, 3]
    assert all(isinstance(r["max_error_rad"], float) for r in rows)


def test_an_fmu_parameter_in_one_variant_only_is_refused():
    data = {"name": "v", "base": {"t_end": 0.2},
            "variants": [{"name": "a", "plant.max_steps": 1000}, {"name": "b"}]}  # fmt: skip
    want = (
        r"variant 'a' sets the FMU parameter 'plant.max_steps', which \[base\] does not: "
        r".*\['b'\].*\[base\] plant.max_steps = "
    )
    with pytest.raises(StudyError, match=want):
        study_from_dict(data)
    ok = study_from_dict({**data, "base": {"t_end": 0.2, "plant.max_steps": 2000}})
    values = [runs_module.run_point(ok, i).values["plant.max_steps"] for i in range(2)]
    assert values == [1000, 2000]


def test_a_huge_range_is_refused_before_it_is_made(monkeypatch):
    import numpy as np

    def refuse(*a, **k):
        raise AssertionError("the range was built")

    monkeypatch.setattr(np, "linspace", refuse)
    with pytest.raises(StudyError, match=r"num = 100000000: a grid axis has at most 100001"):
        study_from_dict({"name": "big", "factors": {
            "payload_mass": {"start": 0.0, "stop": 1.0, "num": 10**8}}})  # fmt: skip


def test_the_draw_pre_check_of_a_paired_study_checks_each_draw_once(monkeypatch):
    """Paired draws are the same at every grid point and variant: the pre-check runs the first
    ``samples`` runs only (a 10^7-run paired study is checked at once); unpaired, every run."""
    spec = study_from_dict({"name": "mc", "samples": 3, "factors": {
        "payload_mass": {"start": 0.0, "stop": 1.0, "num": 1000},
        "nominal_km_scale": {"distribution": "normal", "mean": 1.0, "std": 0.05}}})  # fmt: skip
    seen = []
    real = runs_module.run_point
    monkeypatch.setattr(runs_module, "run_point", lambda s, i: seen.append(i) or real(s, i))
    runs_module.check_draws(spec, spec.n_runs)
    assert seen == [0, 1, 2]
    unpaired = study_from_dict({**spec.to_data(), "paired": False})
    seen.clear()
    runs_module.check_draws(unpaired, 50)
    assert seen == list(range(50))
    bad = study_from_dict({**spec.to_data(), "factors": {
        "nominal_km_scale": {"distribution": "normal", "mean": -1.0, "std": 0.01}}})  # fmt: skip
    with pytest.raises(StudyError, match="truncate the distribution with low/high"):
        runs_module.check_draws(bad, bad.n_runs)


def test_a_resume_after_an_error_row_keeps_counting_it(client, fmu_dir, tmp_path, capsys):
    """First pass: runs 0-1, run 1 refused by the FMU (an error row). The resume: the CLI says
    3 runs, 1 failed, and the progress line shows 1 failed from its first line on."""
    from robotfmu.cli import main
    from robotfmu.study.runner import run_study

    spec_path = tmp_path / "err.toml"
    spec_path.write_text('name = "err"\n[base]\nt_end = 0.2\n[factors]\n'
                         '"plant.rtol" = [1e-10, 1e-15, 1e-9]\n')  # fmt: skip
    out = tmp_path / "out"
    argv = ["study", str(spec_path), "--scheduler", client.scheduler.address, "--out", str(out),
            "--fmu-dir", str(fmu_dir), "--no-figures"]  # fmt: skip
    assert main([*argv, "--limit", "2"]) == 0
    assert "(2 runs, 1 failed; 2 runs in " in capsys.readouterr().out
    assert main(argv) == 0
    assert "(3 runs, 1 failed; 1 run in " in capsys.readouterr().out
    (out / "runs.csv").write_text("".join((out / "runs.csv").read_text().splitlines(True)[:3]))
    lines = []
    spec = study_from_dict(__import__("tomllib").loads(spec_path.read_text()))
    res = run_study(spec, out, client=client, fmu_dir=fmu_dir, figures=False,
                    progress=lambda p, final=False: lines.append(p.line()))  # fmt: skip
    assert res.failed == 1 and res.new == 1
    assert lines and all(", failed 1," in line for line in lines), lines
