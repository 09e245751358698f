"""The main job (``robotfmu run``): its stages and their engine, the concurrent path against the
serial one, the cross-check's power to fail, --quick's contents, the delay in the names, Ctrl-C
and the short output."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from robotfmu import load_robot
from robotfmu.cli import main
from robotfmu.control import ControllerConfig
from robotfmu.experiments import paper, runner, sweeps
from robotfmu.experiments.results import ExperimentOutput, ResultRow
from robotfmu.experiments.stages import Stage, run_stages
from robotfmu.sampled import simulate_sampled


@pytest.fixture(scope="module")
def puma():
    return load_robot("puma560")


def _plan(puma, tmp_path, **kw):
    args = dict(t_end=3.0, ts=0.01, engine="fmu", fmu_dir="dist", sweeps=True, quick=False)
    args.update(design=True, check_horizon=1.0)
    args.update(kw)
    return runner.plan_stages(tmp_path, puma, **args)


def test_the_sweeps_run_on_the_fmus(puma, tmp_path):
    """The three sweeps (and the GIF's run) run on the engine of the paper's scenario."""
    stages = _plan(puma, tmp_path)
    funcs = {st.func for st in stages}
    assert {sweeps.backemf_sweep, sweeps.ts_sweep, sweeps.pid_speed} <= funcs
    for st in stages:
        if "engine" in st.kwargs:
            assert st.kwargs["engine"] == "fmu", st.title
    assert any(st.func is paper.cross_check_stage for st in stages)
    # on sampled.py (no FMUs) every stage says so and there is nothing to cross-check
    stages = _plan(puma, tmp_path, engine="sampled")
    assert {st.kwargs.get("engine", "sampled") for st in stages} == {"sampled"}
    assert not any(st.func is paper.cross_check_stage for st in stages)


def test_backemf_sweep_on_the_fmus_matches_sampled(puma, tmp_path, paper_fmu_dir):
    """The FMU engine of the back-EMF sweep: each Kb scale reaches the plant FMU (Kb = 0 tracks
    an order of magnitude better than the full plant with Tustin), and the numbers agree with
    the batched RK4 of sampled.py to its step error."""
    kw = dict(scales=(0.0, 1.0), methods=("tustin",), t_end=0.5)
    f = sweeps.backemf_sweep(tmp_path / "f", puma, engine="fmu", fmu_dir=paper_fmu_dir, **kw)
    s = sweeps.backemf_sweep(tmp_path / "s", puma, **kw)
    assert "FMU co-simulation" in f.notes[0] and "sampled.py" in s.notes[0]

    def errors(folder):
        with (folder / "backemf_sweep.csv").open() as fh:
            return {r["kb_scale"]: float(r["max_error_rad"]) for r in csv.DictReader(fh)}

    ef, es = errors(tmp_path / "f"), errors(tmp_path / "s")
    assert ef["1.0"] > 10 * ef["0.0"]
    for k in ef:
        assert ef[k] == pytest.approx(es[k], rel=1e-3), k


def _small_sweep(out, robot, scale):
    return sweeps.backemf_sweep(
        out, robot, scales=(scale,), methods=("backward",), t_end=0.2, ts=0.01
    )


def test_concurrent_stages_equal_the_serial_ones(puma, tmp_path):
    """Two worker processes give the outputs of the serial path, in the order given."""

    def plan(folder):
        return [
            Stage(
                f"sweep {s}",
                _small_sweep,
                {"out": folder / f"k{s}", "robot": puma, "scale": s},
                weight=w,
            )  # fmt: skip
            for s, w in ((0.0, 1.0), (1.0, 3.0), (0.5, 2.0))
        ]

    serial = run_stages(plan(tmp_path / "a"), jobs=1)
    done: list[str] = []
    both = run_stages(plan(tmp_path / "b"), jobs=2, on_done=lambda st, dt: done.append(st.title))
    assert [o.notes for o in both] == [o.notes for o in serial]
    assert sorted(done) == ["sweep 0.0", "sweep 0.5", "sweep 1.0"]
    for s in (0.0, 1.0, 0.5):
        a = (tmp_path / "a" / f"k{s}" / "backemf_sweep.csv").read_text()
        assert (tmp_path / "b" / f"k{s}" / "backemf_sweep.csv").read_text() == a
    with pytest.raises(ValueError, match="jobs = 0: must be an integer >= 1"):
        run_stages(plan(tmp_path / "c"), jobs=0)


def _fails(**kw):
    raise RuntimeError("stage broke")


def test_a_failing_stage_stops_the_others_with_its_error(puma, tmp_path):
    stages = [Stage("ok", _small_sweep, {"out": tmp_path, "robot": puma, "scale": 0.0}),
              Stage("broken", _fails)]  # fmt: skip
    with pytest.raises(RuntimeError, match="stage broke"):
        run_stages(stages, jobs=2)


def test_cross_check_fails_when_a_run_is_off(puma):
    """The check compares against DOP853 at rtol 1e-10: a run shifted by 1e-5 rad on one joint
    (ten times the bound) is reported NOT within 1e-6 rad; the unshifted one is within it."""
    ts, horizon = 0.01, 0.1
    runs = {
        s.tag: simulate_sampled(s.plant, s.config, ts, horizon) for s in paper._scenarios(puma, ts)
    }
    good = paper.cross_check_notes(puma, runs, ts, 3.0, horizon)
    assert len(good) == 5 and all("NOT" not in n and "< 1e-6 rad" in n for n in good), good
    runs["tustin"].q[-1, 2] += 1e-5
    bad = paper.cross_check_notes(puma, runs, ts, 3.0, horizon)
    assert "Tustin, full plant: max |dq| = 1.00e-05 rad (NOT < 1e-6 rad)" in bad[0]
    assert all("NOT" not in n for n in bad[1:])


def test_check_horizon_zero_says_skipped(puma):
    (note,) = paper.cross_check_notes(puma, None, 0.01, 3.0, 0.0)
    assert "skipped" in note and "NOT cross-checked" in note and "[0, 0]" not in note


def test_quick_is_the_digital_runs_and_the_default_figures(puma, tmp_path):
    """--quick: one stage, the five digital rows and the default run's Figs. 7-10 only."""
    (stage,) = _plan(puma, tmp_path, quick=True)
    assert stage.func is paper.paper_scenario and stage.kwargs["quick"] is True
    kw = {k: v for k, v in stage.kwargs.items() if k in ("cross_check", "animate", "quick")}
    exp = paper.paper_scenario(tmp_path, puma, t_end=0.3, engine="sampled", **kw)
    assert [r.scenario for r in exp.rows] == [s.name for s in paper._scenarios(puma)]
    names = sorted(f.name for f in exp.figures)
    assert names == sorted(f"fig{k}_backward.png" for k in
                           ("07_output", "08_tracking_error", "09_motor_voltages",
                            "10_load_torques"))  # fmt: skip
    assert not list(tmp_path.glob("fig03*")) and not list(tmp_path.glob("*.gif"))


def test_a_delay_is_in_the_names(puma, tmp_path):
    """A delay-1 run names its row, title and files so; a delay-0 run beside it keeps its own."""
    d1, _ = paper.digital(tmp_path, puma, ControllerConfig(delay=1), t_end=0.2, engine="sampled")
    d0, _ = paper.digital(tmp_path, puma, ControllerConfig(), t_end=0.2, engine="sampled")
    assert d1.rows[0].scenario == "backward, 1-sample delay"
    assert d0.rows[0].scenario == "backward"
    assert {f.name for f in d1.figures}.isdisjoint(f.name for f in d0.figures)
    assert (tmp_path / "fig08_tracking_error_backward_delay1.png").is_file()
    assert (tmp_path / "trajectory_backward_delay1.csv").is_file()
    for argv, stem in ((["--delay", "1"], "results_digital_delay1"), ([], "results_digital")):
        out = tmp_path / "cli"
        rc = main(["experiment", "digital", "--engine", "sampled", "--t-end", "0.2",
                   "--out", str(out), "--quiet", *argv])  # fmt: skip
        assert rc == 0
        assert (out / f"{stem}.md").is_file()
    assert "1-sample delay" in (out / "results_digital_delay1.md").read_text()
    assert "1-sample delay" not in (out / "results_digital.md").read_text()


def _interrupt(**kw):
    (kw["out"] / "fig99_half_written.png").write_bytes(b"x")
    raise KeyboardInterrupt


def test_ctrl_c_leaves_out_as_it_was(puma, tmp_path, monkeypatch, capsys):
    """Ctrl-C during the stages: no partial out/, no staging folder left, one line, exit 130."""
    monkeypatch.setattr(
        runner, "plan_stages", lambda out, robot, **kw: [Stage("boom", _interrupt, {"out": out})]
    )
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        runner.run_all(out, puma, engine="sampled", jobs=1, log=lambda line: None)
    assert not out.exists() and list(tmp_path.iterdir()) == []
    rc = main(["run", "--engine", "sampled", "--out", str(out), "--quiet", "--jobs", "1"])
    err = capsys.readouterr().err
    assert rc == 130 and "interrupted: nothing written to" in err and "Traceback" not in err
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_run_prints_a_short_summary(puma, tmp_path, monkeypatch, capsys):
    """The default output is a few lines; --verbose adds the stage times and every note."""
    notes = [f"note {i}" for i in range(40)]

    def fake_plan(out, robot, **kw):
        return [Stage("fake", _fake_stage, {"out": out, "notes": notes})]

    monkeypatch.setattr(runner, "plan_stages", fake_plan)
    monkeypatch.chdir(tmp_path)
    assert main(["run", "--engine", "sampled", "--out", "o", "--quiet", "--jobs", "1"]) == 0
    short = capsys.readouterr().out.splitlines()
    assert len(short) <= 4, short
    assert short[0].startswith("results: o/results.md, o/results.csv")  # relative paths
    assert "note 7" not in "\n".join(short)
    assert main(["run", "--engine", "sampled", "--out", "o", "--quiet", "--verbose"]) == 0
    long = capsys.readouterr().out
    assert "note 39" in long and "fake: " in long


def _fake_stage(out, notes):
    np.savetxt(out / "fig01.png", [0.0])
    one = np.array([1e-3])
    row = ResultRow("fake", "none", one, one, one, np.zeros(1))
    return ExperimentOutput("fake", [row], [out / "fig01.png"], list(notes))


def test_joints_on_top_of_each_other_are_one_line(tmp_path):
    """Fig. 7's six joints (within 1 % of the plot's range) are one legend entry, Fig. 8's
    joints 4-6 too; curves apart by more stay apart."""
    from robotfmu.experiments.results import overlapping_joints

    t = np.linspace(0.0, 1.0, 50)
    base = np.sin(t)
    y = np.column_stack([base, 2 * base, base + 1e-4, base + 0.2, base - 1e-4])
    assert overlapping_joints(y) == [[0, 2, 4], [1], [3]]
    assert overlapping_joints(np.zeros((5, 3))) == [[0], [1], [2]]  # no range: no grouping


def test_zplane_zoom_box_holds_the_pile_up():
    """Fig. 13's inset: the upper-half poles right of 0.3 (here 0.75 + 0.2j and 0.86 + 0.18j),
    not the real ones nor the conjugates; none with fewer than two such poles."""
    from robotfmu.design.plots import zoom_box

    poles = np.array([0.75 + 0.2j, 0.75 - 0.2j, 0.86 + 0.18j, 0.86 - 0.18j, 0.1, -1.0])
    x0, x1, y0, y1 = zoom_box(poles)
    assert x0 < 0.75 < 0.86 < x1 and y0 < 0.18 < 0.2 < y1 and y0 > 0.0 and x0 > 0.3
    assert zoom_box(np.array([0.75 + 0.2j, 0.1])) is None


def test_run_jobs_below_one_is_an_error(capsys, tmp_path):
    rc = main(["run", "--jobs", "0", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and "robotfmu run: error: --jobs 0: must be an integer >= 1" in err, err
    assert not (tmp_path / "o").exists()
