"""Experiments (robotfmu.experiments): the results table, the engines, the sweeps and the
``run`` command on small horizons."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from robotfmu import load_robot
from robotfmu.cli import main
from robotfmu.closed_loop import controller_start_values, fmu_status
from robotfmu.control import ControllerConfig
from robotfmu.experiments import sweeps
from robotfmu.experiments.engine import simulate
from robotfmu.experiments.results import ResultRow, row_from_result, write_results_table
from robotfmu.sampled import simulate_batch, simulate_sampled


@pytest.fixture(scope="module")
def puma():
    return load_robot("puma560")


def test_results_table_markdown_and_csv(tmp_path):
    rows = [
        ResultRow(
            "Tustin",
            "sampled.py",
            np.array([1e-3, 2e-3]),
            np.array([5e-4, 1e-3]),
            np.array([40.0, 12.0]),
            np.array([1.5, 0.0]),
        ),
        ResultRow(
            "backward",
            "FMU",
            np.array([4e-4, 3e-4]),
            np.array([1e-4, 2e-4]),
            np.array([26.0, 5.0]),
            np.array([0.0, 0.0]),
            note="default",
        ),
    ]
    md, csv_path = write_results_table(
        rows, tmp_path, "t", "Title", notes=["a note"], figures=[tmp_path / "f.png"]
    )
    text = md.read_text()
    assert "| Tustin | sampled.py | 2 (2) | 1 | 40 | 1.5 |  |" in text  # mrad, joint of max
    assert "| backward | max abs(e) [mrad] | 0.4 | 0.3 |" in text
    assert "- a note" in text and "[f.png](f.png)" in text
    with csv_path.open() as fh:
        data = list(csv.DictReader(fh))
    assert len(data) == 4
    assert data[1]["scenario"] == "Tustin" and data[1]["joint"] == "2"
    assert float(data[1]["max_error_rad"]) == 2e-3
    assert float(data[0]["saturation_time_s"]) == 1.5
    with pytest.raises(ValueError, match="no rows"):
        write_results_table([], tmp_path)


def test_row_from_result_marks_divergence(puma):
    (res,) = simulate_batch(puma, [ControllerConfig()], 0.01, 0.05)
    res.e[-1, 0] = np.nan
    row = row_from_result("x", res, "sampled")
    assert row.max_error[0] == math.inf and "diverged" in row.note
    assert np.all(row.saturation_time == 0.0)


def test_controller_start_values_match_the_controller_fmu_table(puma):
    pytest.importorskip("robotfmu._fmu_src.controller.variables")
    from robotfmu._fmu_src.controller.variables import controller_table

    names = {v.name for v in controller_table(puma)}
    values = controller_start_values(
        ControllerConfig(method="prewarp", delay=1), puma.replace(mass=2.0), 0.005
    )
    assert set(values) <= names, sorted(set(values) - names)
    assert values["method"] == 1 and values["delay"] == 1 and values["Ts"] == 0.005
    assert values["m1"] == 2.0 and values["ref_goal6"] == 1.0
    with pytest.raises(ValueError, match="saturate"):
        controller_start_values(ControllerConfig(saturate=False), puma, 0.01)


def test_sweeps_on_small_grids(tmp_path, puma):
    b = sweeps.backemf_sweep(
        tmp_path, puma, scales=(0.0, 1.0), methods=("tustin", "backward"), t_end=0.3
    )
    t = sweeps.ts_sweep(tmp_path, puma, ts_ms=(5, 10), methods=("backward",), t_end=0.3)
    p = sweeps.pid_speed(tmp_path, puma, durations=(2.0, 1.0), hold=0.0)
    for exp, stem in ((b, "backemf_sweep"), (t, "ts_sweep"), (p, "pid_speed")):
        assert (tmp_path / f"{stem}.png").stat().st_size > 1000
        assert exp.files and exp.files[0].name == f"{stem}.csv"
    with (tmp_path / "backemf_sweep.csv").open() as fh:
        data = list(csv.DictReader(fh))
    assert [(r["kb_scale"], r["method"]) for r in data] == [
        ("0.0", "tustin"),
        ("0.0", "backward"),
        ("1.0", "tustin"),
        ("1.0", "backward"),
    ]
    with (tmp_path / "pid_speed.csv").open() as fh:
        pid = {(r["duration_s"], r["law"]): float(r["max_error_rad"]) for r in csv.DictReader(fh)}
    # the paper's point: PID alone degrades at speed (measured 0.16 vs 0.0012 rad at 2 s)
    assert pid[("2.0", "PID baseline")] > 10 * pid[("2.0", "feedback linearization")]


def test_sweep_engine_is_checked(tmp_path, puma):
    with pytest.raises(ValueError, match="engine = 'matlab': choose one of"):
        sweeps.ts_sweep(tmp_path, puma, ts_ms=(10,), methods=("backward",), t_end=0.1,
                        engine="matlab")  # fmt: skip
    with pytest.raises(ValueError, match="engine = 'x'"):
        sweeps.pid_speed(tmp_path, puma, durations=(0.1,), hold=0.0, engine="x")


def test_run_command_on_sampled_engine(tmp_path, capsys):
    out = tmp_path / "out"
    rc = main(
        ["run", "--out", str(out), "--engine", "sampled", "--no-sweeps", "--stop-time", "0.3"]
    )
    assert rc == 0
    printed = capsys.readouterr().out
    assert "results: " in printed and str(out) in printed
    text = (out / "results.md").read_text()
    for name in (
        "analog (continuous FL)",
        "Tustin, full plant",
        "backward (default)",
        "Tustin, Kb = 0",
        "prewarp 20 rad/s",
    ):
        assert name in text
    for fig in (
        "fig03_desired_trajectory",
        "fig06_bode",
        "fig08_tracking_error_tustin",
        "fig11_tracking_error_prewarp20",
        "fig13_zplane",
        "fig10_load_torques_backward",
    ):
        assert (out / f"{fig}.png").is_file(), fig
    assert "sampled.py" in text  # the table says which engine ran


def test_unknown_engine_message(puma):
    with pytest.raises(ValueError, match="engine = 'matlab'"):
        simulate(puma, ControllerConfig(), 0.01, 0.1, engine="matlab")


@pytest.mark.skipif(not fmu_status()[0], reason="FMU sources/master not available")
def test_fmu_engine_equals_sampled_reference(fmu_dir, puma):
    """The co-simulation (plant FMU + controller FMU + master) equals the monolithic sampled-data
    simulation: the ZOH exchange adds no error (measured about 1e-13 rad over 3 s). C(z) comes
    from PD_FORMULAS on both sides: for it a consistency check."""
    cfg = ControllerConfig(method="tustin")
    cosim = simulate(puma, cfg, 0.01, 0.3, engine="fmu", fmu_dir=fmu_dir)
    ref = simulate_sampled(puma, cfg, 0.01, 0.3)
    assert cosim.t.shape == ref.t.shape == (31,)
    assert np.max(np.abs(cosim.q - ref.q)) < 1e-9
    assert np.max(np.abs(cosim.V - ref.V)) < 1e-6
    assert "FMU co-simulation" in cosim.info["engine"]


@pytest.mark.skipif(not fmu_status()[0], reason="FMU sources/master not available")
@pytest.mark.parametrize(
    "changes",
    [
        {"law": "pid"},
        {"delay": 1, "velocity": "measured"},
        {"method": "matched", "mismatch": True},
    ],
    ids=["pid", "delay-measured-velocity", "nominal-mismatch"],
)
def test_fmu_controller_modes_equal_sampled(fmu_dir, puma, changes):
    """Same semantics in C and in sampled.py for the PID baseline, the one-sample delay, the
    measured-velocity input and a nominal model that differs from the plant (for C(z) a
    consistency check: both from PD_FORMULAS)."""
    changes = dict(changes)
    if changes.pop("mismatch", False):
        changes["nominal"] = puma.replace(mass=puma.mass * 1.1, back_emf_constant=0.2)
    cfg = ControllerConfig(**changes)
    cosim = simulate(puma, cfg, 0.01, 0.2, engine="fmu", fmu_dir=fmu_dir)
    ref = simulate_sampled(puma, cfg, 0.01, 0.2)
    assert np.max(np.abs(cosim.q - ref.q)) < 1e-9
    assert np.max(np.abs(cosim.V - ref.V)) < 1e-6


def test_one_verdict_per_method_and_ts(tmp_path, puma, puma_design):
    """Issue 13, item 3: `robotfmu design` called backward difference stable at 20 ms while the
    T_s sweep printed a growth of 1.0065 per tick there (of a 1.4e-7 V component). Now the
    verdict per method and T_s is the design toolkit's, in the report, the sweep's CSV and
    notes and README alike; the sweep's growth estimate says nothing below its floor, and where
    it says something it agrees (> 1 exactly where unstable)."""
    from pathlib import Path

    from robotfmu.design.report import _stable_span, format_report

    rep = puma_design
    text = format_report(rep)
    readme = (Path(__file__).resolve().parents[1] / "docs" / "results.md").read_text()
    for m in ("tustin", "backward"):
        span = _stable_span(rep.sampled, m)
        assert span in text and span in readme, (m, span)
    exp = sweeps.ts_sweep(tmp_path, puma, ts_ms=(4, 20), methods=("tustin", "backward"))
    with (tmp_path / "ts_sweep.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:
        ts, m = float(r["ts_s"]), r["method"]
        assert r["verdict"] == rep.sampled.verdict(m, ts), (m, ts)
        rho = float(r["alternating_growth_per_tick"])
        if m == "tustin":  # measured 1.0101 at 4 ms, 1.1855 at 20 ms
            assert rho > 1.005 and r["verdict"] == "unstable", r
        else:  # backward: its alternating component never stands clear of the floor
            assert math.isnan(rho) and r["verdict"] == "stable", r
    notes = " ".join(exp.notes)
    assert "agrees with the verdict" in notes and "DISAGREES" not in notes
    assert "stable at T_s [ms] = [4, 20]" in notes and "unstable at T_s [ms] = [4, 20]" in notes


def test_run_builds_the_two_fmi3_fmus_readme_names(tmp_path, puma, monkeypatch):
    """README said `robotfmu run` builds "the four FMUs"; it builds two, FMI 3.0 (item 1)."""
    from pathlib import Path

    from robotfmu.builder import compile as comp
    from robotfmu.closed_loop import ensure_fmus

    built = []

    def fake(robot, fmi_versions, which, out_dir):
        built.append((tuple(which), tuple(fmi_versions)))
        return [Path(out_dir) / comp.fmu_filename(robot.name, which[0], fmi_versions[0])]

    monkeypatch.setattr(comp, "build_fmus", fake)
    ensure_fmus(puma, tmp_path, "3.0")
    assert built == [(("plant",), ("3.0",)), (("controller",), ("3.0",))]
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    assert "builds the two FMI 3.0 FMUs it co-simulates (plant and controller)" in readme
    assert "the four FMUs" not in readme


def test_figure_helpers_say_what_the_curves_show():
    """Item 11: coinciding curves are labelled as such; an error still growing at the end of
    the horizon gets a remark naming the design verdict; a settled one none."""
    from robotfmu.experiments.paper import _still_growing
    from robotfmu.experiments.results import METHOD_STYLE, method_labels
    from robotfmu.sampled import SampledResult

    labels = method_labels({"tustin": [1.0, 2.0], "prewarp": [1.01, 1.98], "backward": [1.0, 3.0]})
    assert labels == {
        "tustin": "tustin",
        "prewarp": "prewarp (on top of tustin: within 5 %)",
        "backward": "backward",
    }
    # the pairs that coincide differ in marker, line style and width
    for a, b in (("tustin", "prewarp"), ("backward", "matched")):
        assert {k: METHOD_STYLE[a][k] != METHOD_STYLE[b][k] for k in ("marker", "ls", "lw")} == {
            "marker": True,
            "ls": True,
            "lw": True,
        }
    t = np.arange(301) * 0.01
    grow = np.zeros((301, 2))
    grow[:, 1] = np.where(t > 2.0, 0.05 * (t - 2.0), 0.0)
    V = np.zeros((301, 2))
    res = SampledResult(
        t=t,
        ts=0.01,
        label="x",
        q=grow,
        qd=grow,
        V=V,
        e=grow,
        q_ref=grow,
        qd_ref=grow,
        qdd_ref=grow,
        i=grow,
        tau=grow,
        voltage_limit=np.ones(2),
    )
    remark = _still_growing(res, "unstable")
    assert remark.startswith("|e| still grows at t = 3 s (0.05 rad, joint 2); the loop is unstable")
    settled = SampledResult(
        t=t,
        ts=0.01,
        label="x",
        q=grow,
        qd=grow,
        V=V,
        e=np.minimum(grow, 0.02),
        q_ref=grow,
        qd_ref=grow,
        qdd_ref=grow,
        i=grow,
        tau=grow,
        voltage_limit=np.ones(2),
    )
    assert _still_growing(settled, "stable") == ""
