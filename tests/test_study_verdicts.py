"""The one z = -1 verdict rule (robotfmu.analysis.alternating_summary) on the URDF arms at
T_s = 20 ms, where the reference's jerk steps leave 10-30 mV in the fourth difference at the
start and the end of the move: study runs of ur5 and panda, backward and Tustin, each against
the design check's eigenvalue verdict for the same loop (``robotfmu design``); and the
summary's note where a run's verdict contradicts it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robotfmu.analysis import ALTERNATING_FLOOR_V, alternating_summary, disagrees
from robotfmu.study import study_from_dict

TS = 0.02
MASS = {"distribution": "normal", "mean": 1.0, "std": 0.1, "low": 0.7, "high": 1.3}


def _rows(spec, fmu_dir, runs):
    from robotfmu.study.worker import FmuPair, FmuPlugin, execute_run

    paths = [next(fmu_dir.glob(f"*_{k}_fmi3.fmu")) for k in ("plant", "controller")]
    plugin = FmuPlugin(FmuPair.from_files(*paths, spec.robot.n, "3.0"))
    plugin.setup()
    try:
        return [execute_run(plugin.runner(), spec, i) for i in runs]
    finally:
        plugin.teardown()


def _spec(robot: str, method: str, samples: int = 4, seed: int = 1):
    return study_from_dict({
        "name": f"{robot}_{method}", "seed": seed, "samples": samples,
        "base": {"robot": robot, "ts": TS, "t_end": 3.0, "method": method},
        "factors": {"nominal_mass_scale": MASS},
    })  # fmt: skip


@pytest.mark.parametrize("robot", ["ur5", "panda"])
@pytest.mark.parametrize("method", ["backward", "tustin"])
def test_study_verdicts_agree_with_the_design_check(robot, method, arm_fmu_dirs):
    from robotfmu.study.design_check import design_key, design_verdicts

    spec = _spec(robot, method)
    rows = _rows(spec, arm_fmu_dirs[robot], range(spec.n_runs))
    key = design_key(spec, 0)
    (design, max_z), *_ = design_verdicts(spec, {key}).values()
    for r in rows:
        assert r["status"] == "ok", r["error"]
        said = math.isfinite(r["growth_per_tick"])
        assert said == (r["verdict"] in ("stable", "marginal", "unstable")), r
        if r["verdict"] in ("marginal", "unstable") and r["max_error_rad"] < 1.0:
            # a mode that does not decay is still there at the end: above the floor
            assert r["alternating_amplitude_V"] >= ALTERNATING_FLOOR_V, r
        assert not disagrees(r["verdict"], design), (r["run"], r["verdict"], design, max_z)
    if method == "backward":  # the default design: stable on both arms at 20 ms
        assert design == "stable" and max_z < 1.0
        assert not {r["verdict"] for r in rows} & {"marginal", "unstable"}


def test_the_ur5_runs_the_issue_reported_are_below_the_floor(arm_fmu_dirs):
    """The UR5 study of issue 21 (backward, 20 ms, nominal mass ~ N(1, 0.1)): runs 0 and 9 were
    "unstable" (growth 1.009 and 1.011 per tick) from 3 windows of the reference's jerk trace
    (13-18 mV at t = 0, 0.2 and 2 s) while the component ended at 1e-8 V; the design check
    finds the loop stable, max |z| = 0.754."""
    from robotfmu.study.design_check import design_key, design_verdicts

    spec = _spec("ur5", "backward", samples=10)
    rows = _rows(spec, arm_fmu_dirs["ur5"], [0, 9])
    for r in rows:
        assert r["verdict"] == "below floor" and np.isnan(r["growth_per_tick"]), r
        assert r["alternating_amplitude_V"] < 1e-6
    ((verdict, max_z),) = design_verdicts(spec, {design_key(spec, 0)}).values()
    assert verdict == "stable" and max_z == pytest.approx(0.754, abs=5e-4)


def test_transients_above_the_floor_are_no_mode():
    """Three isolated bursts of the alternating component above the floor, nothing at the end:
    "below floor" (was a growth fitted through the bursts); the same bursts followed by a mode
    that persists to the end: measured."""
    ts, n = 0.01, 300
    k = np.arange(n)
    amp = np.full(n, 1e-9)
    for start, a in ((10, 0.02), (40, 0.003), (200, 0.03)):
        amp[start : start + 8] = a
    V = (amp * (-1.0) ** k)[:, None]
    s = alternating_summary(V, ts, 0.0, (n - 1) * ts)
    assert s.windows >= 3 and s.peak > ALTERNATING_FLOOR_V  # the estimate had its windows
    assert s.verdict == "below floor" and np.isnan(s.growth)
    steady = np.where(k >= 200, 0.03, amp)
    s = alternating_summary((steady * (-1.0) ** k)[:, None], ts, 0.0, (n - 1) * ts)
    assert s.verdict in ("marginal", "unstable") and s.end_amplitude > ALTERNATING_FLOOR_V


def test_the_summary_says_where_a_run_contradicts_the_design_check():
    """A row whose verdict contradicts the design check gets a note with both verdicts and the
    design check's max |z|; rows that agree (or say nothing) get none."""
    from robotfmu.study.design_check import disagreement_notes
    from robotfmu.study.runs import run_point

    spec = _spec("ur5", "backward", samples=3)
    base = {"variant": "base", "growth_per_tick": 0.99}
    rows = [{**base, "run": i, **run_point(spec, i).varied(spec)} for i in range(3)]
    for r, v in zip(rows, ("stable", "below floor", "marginal"), strict=True):
        r["verdict"] = v
    assert disagreement_notes(spec, rows) == []
    rows[1]["verdict"] = "unstable"
    (note,) = disagreement_notes(spec, rows)
    assert note.startswith("- base: 1 run(s) measured unstable where the design check finds "
                           "the loop stable (max |z| = 0.754")  # fmt: skip


@pytest.mark.parametrize(
    ("address", "needle"),
    [
        ("foo:bar", "--scheduler 'foo:bar': not a scheduler address; give tcp://HOST:PORT"),
        ("tcp://127.0.0.1:99999", "port 99999 is not in 1..65535"),
        ("tcp://127.0.0.1:1", "--scheduler 'tcp://127.0.0.1:1': no Dask scheduler answers there"),
    ],
)
def test_a_bad_scheduler_names_the_option_and_leaves_nothing(address, needle, tmp_path, capsys,
                                                              monkeypatch):  # fmt: skip
    """``robotfmu study ... --scheduler BAD``: one error naming --scheduler and the value, no
    run banner, no --out folder."""
    from robotfmu.cli import main
    from robotfmu.study import scheduler

    monkeypatch.setattr(scheduler, "CONNECT_TIMEOUT_S", 1.0)
    spec = tmp_path / "tiny.toml"
    spec.write_text('name = "tiny"\n[base]\nt_end = 0.2\n')
    out = tmp_path / "out"
    rc = main(["study", str(spec), "--scheduler", address, "--out", str(out), "--no-figures"])
    err = capsys.readouterr().err
    assert rc != 0 and needle in err, err
    assert "study tiny:" not in err and not out.exists()
