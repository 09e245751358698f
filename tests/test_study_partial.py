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


def test_fmu_parameters_as_toml_tables(tmp_path):
    """``plant.rtol = [...]`` (dotted key), ``[factors.plant]`` and ``"plant.rtol"`` are one
    factor; a plain ``plant = ...`` is refused with the accepted forms."""
    from robotfmu.study import StudyError, load_study

    forms = {
        "dotted": "[factors]\nplant.rtol = [1e-8, 1e-10]\n",
        "table": "[factors.plant]\nrtol = [1e-8, 1e-10]\n",
        "quoted": '[factors]\n"plant.rtol" = [1e-8, 1e-10]\n',
        "base table": '[base.controller]\nKp = 900.0\n[factors]\n"plant.rtol" = [1e-8, 1e-10]\n',
    }
    specs = {}
    for name, body in forms.items():
        path = tmp_path / f"{name.replace(' ', '_')}.toml"
        path.write_text(f'name = "s"\n{body}')
        specs[name] = load_study(path)
    for name, spec in specs.items():
        assert spec.varied == ["plant.rtol"] and spec.n_runs == 2, name
        assert list(spec.factors["plant.rtol"].values) == [1e-8, 1e-10]
    assert specs["base table"].base["controller.Kp"] == 900.0
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "s"\n[factors]\nplant = [1.0, 2.0]\n')
    with pytest.raises(StudyError, match=r"\[factors\] plant = \[1.0, 2.0\]: an FMU parameter is "
                       r"named plant.<variable>: write \"plant.rtol\" = "):  # fmt: skip
        load_study(bad)
    twice = tmp_path / "twice.toml"
    twice.write_text('name = "s"\n[factors]\n"plant.rtol" = [1e-8]\nplant.rtol = [1e-9]\n')
    with pytest.raises(StudyError, match="plant.rtol"):
        load_study(twice)


def test_the_docs_spec_example_parses_with_its_fmu_parameter_factors():
    """docs/studies.md's spec example is a valid spec; its dotted key and its
    [factors.controller] table are FMU parameter factors."""
    import re
    import tomllib
    from pathlib import Path

    from robotfmu.study import study_from_dict

    text = (Path(__file__).resolve().parents[1] / "docs" / "studies.md").read_text()
    block = re.search(r"```toml\n(.*?)```", text, re.S).group(1)
    spec = study_from_dict(tomllib.loads(block))
    assert {"plant.rtol", "controller.Kp"} <= set(spec.varied)
    assert list(spec.factors["controller.Kp"].values) == [800.0, 1000.0]
