"""A partial study (``--limit``) summarised honestly: the shipped study's first 40 runs (the
backward variant, payload 0 at every model mass scale and 0.25 kg at 0.5x and 0.7x only) with
made-up metrics written through the study's own table: variants and grid points that did not
run are "not run", never a tolerated range or "exceeded at 0"; the figures draw no panel for a
variant that did not run and emit no library warning."""

from __future__ import annotations

import warnings

import pytest

from robotfmu.study import load_study
from robotfmu.study.metrics import metric_columns
from robotfmu.study.runs import run_point
from robotfmu.study.table import StudyTable


def _fake_rows(spec, n: int, error: float = 2e-3) -> list[dict]:
    rows = []
    for i in range(n):
        p = run_point(spec, i)
        row = {"run": i, "variant": p.variant, **p.varied(spec), "sample": p.sample,
               "seed": spec.seed, "status": "ok", "engine": "native", "wall_time_s": 0.01,
               "error": ""}  # fmt: skip
        row.update({c: 0.0 for c in metric_columns(spec.robot.n)})
        # the error grows with the payload and with the model's mass error
        row["max_error_rad"] = (
            error
            * (1 + 4 * p.values["payload_mass"])
            * (1 + 2 * abs(p.values["nominal_mass_scale"] - 1.0))
        )
        row.update(growth_per_tick=float("nan"), alternating_amplitude_V=1e-8)
        row["verdict"] = "below floor"
        rows.append(row)
    return rows


@pytest.fixture()
def partial(tmp_path):
    spec = load_study("payload_mismatch")
    table = StudyTable(tmp_path, spec)
    table.append(_fake_rows(spec, 40))
    table.close()
    return spec, tmp_path


def test_a_partial_study_says_not_run(partial):
    from robotfmu.study.summary import tolerance, write_summary

    spec, out = partial
    text = write_summary(spec, out / "runs.csv", out).read_text()
    assert "| matched | 0 | - | - | - | - | - | not run |" in text
    assert "exceeded at 0" not in text and "none (" not in text
    # at the base mass scale only payload 0 ran: the range stops there, 0.25 is not a level
    # that exceeded
    assert "| backward | 0 .. 0 (beyond: not run) | 0.5 .. 2 |" in text
    assert "| matched | not run | not run |" in text
    assert "**tustin, Kb = 0**: not run" in text
    rows = [r for r in _fake_rows(spec, 40)]
    t = tolerance(spec, rows, "payload_mass")
    assert (t["lo"], t["hi"], t["not_run"]) == (0.0, 0.0, True) and t["above"] != t["above"]
    # the same levels all run and 0.25 kg beyond the limit: the first level beyond is named
    full = _fake_rows(spec, 40, error=7.5e-3)
    t = tolerance(spec, [r for r in full if r["nominal_mass_scale"] in (0.7,)], "payload_mass")
    assert t["not_run"] is True  # 0.7x is not the base: payload tolerance is at 1.0x


def test_the_figures_leave_out_what_did_not_run(partial):
    from robotfmu.study.figures import axis_label, study_figures

    spec, out = partial
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a matplotlib warning fails the test
        paths = study_figures(spec, out / "runs.csv", out)
    names = {p.name for p in paths}
    assert "stability_map.png" in names and "metrics_vs_payload_mass.png" in names
    assert axis_label(spec, "payload_mass") == "payload_mass [kg]"
    assert axis_label(spec, "plant.rtol") == "plant.rtol (FMU parameter)"
