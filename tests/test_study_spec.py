"""robotfmu.study without Dask and without FMUs: spec validation (each bad spec's message names
the field and the value), reproducible run points, the payload's parallel-axis theorem against
Pinocchio, where each factor lands (plant or nominal model), the energy integral and the z = -1
verdict on signals with known answers."""

from __future__ import annotations

import copy
import dataclasses
import math
import tomllib

import numpy as np
import pytest

from robotfmu.cli import main
from robotfmu.study import StudyError, list_studies, load_study, study_from_dict
from robotfmu.study.runs import run_point
from robotfmu.study.scenario import scenario, sphere_inertia, with_payload

BASE = {
    "name": "t",
    "seed": 11,
    "samples": 3,
    "base": {"t_end": 1.0},
    "factors": {
        "payload_mass": [0.0, 1.0],
        "nominal_mass_scale": {"start": 0.8, "stop": 1.2, "num": 3},
        "nominal_km_scale": {"distribution": "normal", "mean": 1.0, "std": 0.05},
    },
    "variants": [{"name": "backward"}, {"name": "tustin", "method": "tustin"}],
}


def spec_with(**changes):
    """BASE with top-level or dotted ("factors.x", "base.y") entries replaced (None deletes)."""
    data = copy.deepcopy(BASE)
    for key, value in changes.items():
        where, _, sub = key.partition("__")
        target = data if not sub else data.setdefault(where, {})
        k = where if not sub else sub
        if value is None:
            target.pop(k, None)
        else:
            target[k] = value
    return data


# -- bad specs: each gives its message before any run -------------------------------------------
BAD = [
    ({"colour": "red"}, ["unknown field", "colour"]),
    ({"name": None}, ["name = None", "required"]),
    ({"name": "a b"}, ["name = 'a b'"]),
    ({"seed": -1}, ["seed = -1"]),
    ({"samples": 0}, ["samples = 0"]),
    ({"error_limit": 0}, ["error_limit = 0"]),
    ({"base__t_end": -1.0}, ["[base] t_end = -1.0", "> 0"]),
    ({"base__fmi_version": "4.0"}, ["[base] fmi_version = '4.0'"]),
    ({"base__robot": "puma999"}, ["unknown robot 'puma999'"]),
    ({"base__payload_com": [0.0, 1.0]}, ["[base] payload_com = [0.0, 1.0]", "3 finite"]),
    ({"base__method": "euler"}, ["[base] method = 'euler'", "tustin"]),
    ({"base__delay": 2}, ["[base] delay = 2", "0 or 1"]),
    ({"base__ts": 0.03}, ["ts = 0.03", "not an integer multiple"]),
    ({"factors__payload_mas": [1.0]}, ["unknown factor 'payload_mas'", "payload_mass"]),
    ({"factors__payload_mass": [0.0, -1.0]}, ["[factors] payload_mass[1] = -1.0", ">= 0"]),
    ({"factors__payload_mass": [1.0, 1.0]}, ["[factors] payload_mass", "repeated"]),
    ({"factors__payload_mass": []}, ["[factors] payload_mass = []", "at least one"]),
    ({"factors__payload_mass": "heavy"}, ["[factors] payload_mass = 'heavy'"]),
    ({"factors__payload_mass": [0.0, "x"]}, ["[factors] payload_mass[1] = 'x'", "number"]),
    ({"factors__payload_mass": [math.nan]}, ["[factors] payload_mass[0] = nan", "finite"]),
    (
        {"factors__payload_mass": {"start": 0, "stop": 1, "num": 3, "step": 0.5}},
        ["[factors] payload_mass", "exactly one of 'num' and 'step'"],
    ),
    (
        {"factors__payload_mass": {"start": 0, "stop": 1, "num": 0}},
        ["[factors] payload_mass.num = 0"],
    ),
    (
        {"factors__nominal_km_scale": {"distribution": "gauss", "mean": 1}},
        ["[factors] nominal_km_scale.distribution = 'gauss'", "normal"],
    ),
    (
        {"factors__nominal_km_scale": {"distribution": "normal", "mean": 1.0}},
        ["[factors] nominal_km_scale", "missing ['std']"],
    ),
    (
        {"factors__nominal_km_scale": {"distribution": "normal", "mean": 1.0, "std": -0.1}},
        ["[factors] nominal_km_scale.std = -0.1", "> 0"],
    ),
    (
        {"factors__nominal_km_scale": {"distribution": "uniform", "low": 0.0, "high": 1.2}},
        ["[factors] nominal_km_scale.low = 0.0", "> 0"],
    ),
    (
        {"factors__nominal_km_scale": {"distribution": "normal", "mean": 1, "std": 1, "seed": -2}},
        ["[factors] nominal_km_scale.seed = -2"],
    ),
    (
        {"factors__encoder_counts": {"distribution": "normal", "mean": 500.0, "std": 10.0}},
        ["encoder_counts", "whole number", "'integers'"],
    ),
    (
        {"factors__method": {"distribution": "uniform", "low": 0.0, "high": 1.0}},
        ["'method' takes names", "choice"],
    ),
    (
        {"factors__ts": {"distribution": "uniform", "low": 0.001, "high": 0.01}},
        ["[factors] ts", "'choice'"],
    ),
    ({"factors__ts": [0.01, 0.003]}, ["[factors] ts = 0.003 s", "integer multiple"]),
    ({"factors__t_end": [1.0, 2.0]}, ["[factors] t_end", "base-only"]),
    ({"factors__nominal_mass_scale_j7": [1.0]}, ["nominal_mass_scale_j7", "joint 7"]),
    ({"factors__prewarp_omega": [20.0, 400.0], "base__method": "prewarp"}, ["omega T_s < pi"]),
    ({"samples": 3, "factors__nominal_km_scale": None}, ["samples = 3", "no factor"]),
    ({"variants": [{"name": "a"}, {"name": "a"}]}, ["variants[1].name = 'a'", "two variants"]),
    ({"variants": [{"method": "tustin"}]}, ["variants[0].name = None"]),
    ({"variants": [{"name": "a", "payload_mass": 1.0}]}, ["'payload_mass'", "varies"]),
    ({"variants": [{"name": "a", "robot": "planar2"}]}, ["variants[0] ('a') robot", "common"]),
    ({"variants": [{"name": "a", "kb_scale": -1.0}]}, ["kb_scale = -1.0", ">= 0"]),
    ({"figures": {"stability_map": ["payload_mass", "ts"]}}, ["stability_map", "'ts'"]),
    ({"figures": {"stability_map": ["payload_mass"]}}, ["stability_map", "two factor names"]),
]


@pytest.mark.parametrize(("changes", "needles"), BAD, ids=[str(b[0])[:60] for b in BAD])
def test_bad_spec_names_field_and_value(changes, needles):
    with pytest.raises(StudyError) as exc:
        study_from_dict(spec_with(**changes), origin="bad.toml")
    msg = str(exc.value)
    assert msg.startswith("bad.toml: "), msg
    for n in needles:
        assert n in msg, f"{n!r} not in {msg!r}"


def test_a_draw_outside_the_factor_range_is_refused_naming_the_run():
    spec = study_from_dict(
        spec_with(factors__nominal_km_scale={"distribution": "normal", "mean": 1.0, "std": 2.0})
    )
    with pytest.raises(StudyError, match=r"nominal_km_scale \(draw for run \d+\) = -[0-9.]+.*> 0"):
        for i in range(spec.n_runs):
            run_point(spec, i)


def test_study_files_and_cli_errors(tmp_path, capsys):
    with pytest.raises(StudyError, match="unknown study 'nope'.*payload_mismatch"):
        load_study("nope")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = [")
    with pytest.raises(StudyError, match="bad.toml: not valid TOML"):
        load_study(bad)
    with pytest.raises(StudyError, match="not found"):
        load_study(tmp_path / "missing.toml")
    bad.write_text('name = "x"\n[factors]\npayload_mass = [-1.0]\n')
    assert main(["study", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "robotfmu study: error:" in err and "payload_mass[0] = -1.0" in err
    assert not (tmp_path / "o").exists()  # nothing ran, nothing written
    assert main(["study", "payload_mismatch", "--limit", "0"]) == 2
    assert "--limit 0" in capsys.readouterr().err


# -- the shipped studies ---------------------------------------------------------------------------
def test_shipped_studies_load_and_list(capsys):
    assert "payload_mismatch" in list_studies()
    spec = load_study("payload_mismatch")
    assert [v.name for v in spec.variants] == [
        "backward",
        "matched",
        "tustin, Kb = 0",
        "tustin, full back-EMF",
    ]
    assert spec.base["ts"] == 0.01 and spec.error_limit == 0.008
    assert main(["study", "--list"]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if "payload_mismatch" in x)
    assert f"{spec.n_runs} runs" in line and spec.title in line


def test_toml_round_trip():
    spec = study_from_dict(BASE)
    again = study_from_dict(tomllib.loads(spec.to_toml()))
    assert again.canonical() == spec.canonical()
    assert study_from_dict(spec_with(seed=12)).canonical() != spec.canonical()


# -- runs -----------------------------------------------------------------------------------
def test_run_order_grid_and_ranges():
    spec = study_from_dict(BASE)
    assert spec.n_runs == 2 * (2 * 3) * 3  # variants x grid x samples
    assert spec.factors["nominal_mass_scale"].values == (0.8, 1.0, 1.2)
    p = [run_point(spec, i) for i in range(spec.n_runs)]
    # sample fastest, then the last grid factor, then the first, variant slowest
    assert [x.sample for x in p[:4]] == [0, 1, 2, 0]
    assert [x.values["nominal_mass_scale"] for x in p[:9:3]] == [0.8, 1.0, 1.2]
    assert [x.values["payload_mass"] for x in p[:18:9]] == [0.0, 1.0]
    assert p[17].variant == "backward" and p[18].variant == "tustin"
    assert p[18].values["method"] == "tustin" and p[0].values["method"] == "backward"
    log = study_from_dict(
        spec_with(factors__payload_mass={"start": 0.1, "stop": 10, "num": 3, "log": True})
    )
    assert log.factors["payload_mass"].values == pytest.approx((0.1, 1.0, 10.0))
    step = study_from_dict(spec_with(factors__payload_mass={"start": 0, "stop": 1, "step": 0.25}))
    assert step.factors["payload_mass"].values == (0.0, 0.25, 0.5, 0.75, 1.0)


def test_draws_depend_only_on_spec_seed_and_index():
    spec = study_from_dict(BASE)
    forward = [run_point(spec, i).values["nominal_km_scale"] for i in range(spec.n_runs)]
    backward = [run_point(spec, i).values["nominal_km_scale"] for i in reversed(range(spec.n_runs))]
    assert forward == backward[::-1]
    # paired: draw k is the same at every grid point and variant, and differs between k
    by_sample = {}
    for i, x in enumerate(forward):
        by_sample.setdefault(run_point(spec, i).sample, set()).add(x)
    assert all(len(v) == 1 for v in by_sample.values()) and len(by_sample) == 3
    unpaired = study_from_dict(spec_with(paired=False))
    draws = [run_point(unpaired, i).values["nominal_km_scale"] for i in range(unpaired.n_runs)]
    assert len(set(draws)) == unpaired.n_runs
    # another seed: other draws; a factor's own seed wins over the study's
    other = study_from_dict(spec_with(seed=12))
    assert run_point(other, 0).values["nominal_km_scale"] != forward[0]
    own = {"distribution": "normal", "mean": 1.0, "std": 0.05, "seed": 5}
    a = study_from_dict(spec_with(factors__nominal_km_scale=own))
    b = study_from_dict(spec_with(seed=99, factors__nominal_km_scale=own))
    assert run_point(a, 4).values["nominal_km_scale"] == run_point(b, 4).values["nominal_km_scale"]
    # adding a factor changes no other factor's draws
    more = copy.deepcopy(BASE)
    more["factors"]["nominal_r_scale"] = {"distribution": "uniform", "low": 0.9, "high": 1.1}
    c = study_from_dict(more)
    assert run_point(c, 1).values["nominal_km_scale"] == forward[1]


def test_distributions_have_their_moments_and_bounds():
    n = 4000
    spec = study_from_dict(
        {
            "name": "mc",
            "samples": n,
            "base": {"t_end": 1.0},
            "factors": {
                "nominal_km_scale": {"distribution": "normal", "mean": 1.0, "std": 0.05},
                "nominal_r_scale": {"distribution": "uniform", "low": 0.9, "high": 1.2},
                "nominal_kb_scale": {
                    "distribution": "normal",
                    "mean": 1.0,
                    "std": 0.1,
                    "low": 0.95,
                    "high": 1.1,
                },  # fmt: skip
                "encoder_counts": {"distribution": "integers", "low": 100, "high": 103},
                "method": {
                    "distribution": "choice",
                    "values": ["tustin", "backward"],
                    "p": [0.25, 0.75],
                },  # fmt: skip
            },
        }
    )
    v = [run_point(spec, i).values for i in range(n)]
    km = np.array([x["nominal_km_scale"] for x in v])
    r = np.array([x["nominal_r_scale"] for x in v])
    kb = np.array([x["nominal_kb_scale"] for x in v])
    assert abs(km.mean() - 1.0) < 4 * 0.05 / math.sqrt(n)
    assert abs(km.std() - 0.05) < 0.004
    assert r.min() >= 0.9 and r.max() <= 1.2 and abs(r.mean() - 1.05) < 4 * 0.3 / math.sqrt(12 * n)
    assert kb.min() >= 0.95 and kb.max() <= 1.1
    assert set(x["encoder_counts"] for x in v) == {100, 101, 102, 103}
    share = np.mean([x["method"] == "tustin" for x in v])
    assert abs(share - 0.25) < 4 * math.sqrt(0.25 * 0.75 / n)


# -- scenario -----------------------------------------------------------------------------------
def test_payload_parallel_axis_equals_pinocchio():
    pin = pytest.importorskip("pinocchio")
    from robotfmu.description import load_robot

    robot = load_robot("puma560")
    j = robot.n - 1
    mp, rp = 2.5, np.array([0.01, -0.02, 0.1])
    ip = np.array([0.004, 0.005, 0.003, 0.0005, -0.0002, 0.0001])
    got = with_payload(robot, mp, rp, ip)
    link = pin.Inertia(float(robot.mass[j]), robot.com[j], robot.inertia_matrix(j))
    load = pin.Inertia(mp, rp, np.array([[ip[0], ip[3], ip[5]], [ip[3], ip[1], ip[4]],
                                         [ip[5], ip[4], ip[2]]]))  # fmt: skip
    both = link + load
    assert got.mass[j] == pytest.approx(both.mass, rel=1e-14)
    np.testing.assert_allclose(got.com[j], both.lever, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(got.inertia_matrix(j), both.inertia, rtol=1e-12, atol=1e-15)
    # the other links are untouched
    np.testing.assert_array_equal(got.mass[:j], robot.mass[:j])
    np.testing.assert_array_equal(got.inertia[:j], robot.inertia[:j])
    assert sphere_inertia(2.0, 0.1)[0] == pytest.approx(0.4 * 2.0 * 0.01)


def _changed(a: dict, b: dict) -> set[str]:
    return {k for k in a if a[k] != b[k]}


def test_each_factor_lands_in_plant_or_model():
    from robotfmu.builder.robot_params import robot_parameters

    spec = study_from_dict({"name": "x", "base": {"t_end": 1.0}})
    robot = spec.robot
    fam = {v.name: (v.family, v.joint) for v in robot_parameters(robot)}
    ref = scenario(robot, dict(spec.base)).start_values

    def changes(**values):
        s = scenario(robot, {**spec.base, **values}).start_values
        return _changed(s["plant"], ref["plant"]), _changed(s["controller"], ref["controller"])

    last = robot.n - 1
    plant, ctrl = changes(payload_mass=2.0, payload_com=(0, 0, 0.1), payload_radius=0.05)
    assert ctrl == set() and plant and all(fam[k][1] == last for k in plant)
    assert {fam[k][0] for k in plant} <= {"m", "rx", "ry", "rz", "Ixx", "Iyy", "Izz", "Ixy", "Iyz",
                                          "Ixz"}  # fmt: skip
    plant, ctrl = changes(nominal_mass_scale=1.2)
    assert plant == set() and {fam[k][0] for k in ctrl} == {"m", "Ixx", "Iyy", "Izz"}
    plant, ctrl = changes(nominal_km_scale_j2=0.9)
    assert plant == set() and [fam[k] for k in ctrl] == [("Km", 1)]
    plant, ctrl = changes(kb_scale=0.5)
    assert {fam[k][0] for k in plant} == {"Kb"} and {fam[k][0] for k in ctrl} == {"Kb"}
    plant, ctrl = changes(coulomb_friction_scale=0.5)
    assert ctrl == set() and "coulomb_friction" in plant
    plant, ctrl = changes(voltage_limit=24.0)
    assert {fam[k][0] for k in plant} == {"V_max"} == {fam[k][0] for k in ctrl}
    s = scenario(robot, {**spec.base, "ts": 0.005, "encoder_counts": 1000, "delay": 1})
    assert s.ts == 0.005 and s.start_values["controller"]["Ts"] == 0.005
    assert s.start_values["plant"]["enc_counts"] == 1000
    assert s.start_values["controller"]["delay"] == 1
    s = scenario(robot, {**spec.base, "controller.Kp": 500.0})
    assert s.start_values["controller"]["Kp"] == 500.0


def _fresh(robot, values):
    """The scenario made with nothing remembered from earlier runs."""
    from robotfmu.study import scenario as scenario_module

    scenario_module._parts.clear()
    return scenario(robot, values)


def _same_scenario(a, b) -> None:
    assert a.start_values == b.start_values
    for fmu in a.start_values:  # the same values of the same types in the same order
        assert [(k, type(v)) for k, v in a.start_values[fmu].items()] == [
            (k, type(v)) for k, v in b.start_values[fmu].items()
        ]
    for x, y in ((a.plant, b.plant), (a.nominal, b.nominal)):
        for attr, arr in x.joint_values().items():
            np.testing.assert_array_equal(arr, y.joint_values()[attr])
    assert (a.ts, a.t_end, a.config.method, a.config.kp) == (b.ts, b.t_end, b.config.method,
                                                             b.config.kp)  # fmt: skip


def test_remembered_scenario_parts_are_never_stale():
    """A scenario is the same whether its parts were made for it or remembered from earlier
    runs: a value changed and then changed back to the base (payload, model scales, Kb, the
    amplifier limit, the move, the gains) gives the base scenario again, and a changed value
    never gets an earlier run's part (0.0 and -0.0, 1 and 1.0 are different values)."""
    spec = study_from_dict({"name": "x", "base": {"t_end": 1.0}})
    robot, base = spec.robot, dict(spec.base)
    ref = _fresh(robot, base)
    changes = [
        {"payload_mass": 2.0, "payload_com": (0, 0, 0.1), "payload_radius": 0.05},
        {"nominal_mass_scale": 1.2},
        {"nominal_km_scale_j2": 0.9, "nominal_r_scale": 1.1},
        {"kb_scale": 0.5},
        {"voltage_limit": 24.0},
        {"coulomb_friction_scale": 0.5},
        {"goal": 0.4, "duration": 0.8},
        {"kp": 500.0, "method": "tustin", "delay": 1, "ts": 0.005},
        {"controller.Kp": 500.0, "plant.rtol": 1e-8},
    ]
    for change in changes:
        changed = scenario(robot, {**base, **change})
        _same_scenario(changed, _fresh(robot, {**base, **change}))
        assert changed.start_values != ref.start_values, change
        scenario(robot, {**base, **change})  # remembered now
        _same_scenario(scenario(robot, base), ref)  # back to the base: the base's values
    scenario(robot, {**base, "goal": 0.0, "duration": 2})
    minus = scenario(robot, {**base, "goal": -0.0, "duration": 2})
    assert math.copysign(1.0, minus.start_values["controller"]["ref_goal1"]) == -1.0
    assert type(minus.start_values["controller"]["ref_duration1"]) is float
    _same_scenario(minus, _fresh(robot, {**base, "goal": -0.0, "duration": 2}))


def test_a_scenario_of_another_robot_object_with_other_fields_is_its_own():
    """Parts are remembered per robot by every field, not just the FMU parameters: a copy
    with another tool frame has its own plant and nominal model."""
    spec = study_from_dict({"name": "x", "base": {"t_end": 1.0}})
    robot, base = spec.robot, dict(spec.base)
    moved = dataclasses.replace(robot, tool=robot.tool @ np.array(
        [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.1], [0, 0, 0, 1.0]]))  # fmt: skip
    a = scenario(robot, base)
    s = scenario(moved, base)
    assert s.plant.tool[2, 3] == robot.tool[2, 3] + 0.1
    np.testing.assert_array_equal(s.plant.tool, moved.tool)
    np.testing.assert_array_equal(s.nominal.tool, moved.tool)
    assert scenario(robot, base).plant is a.plant  # the first robot's parts: still there


# -- metrics -----------------------------------------------------------------------------------
def test_energy_integral_on_a_known_signal():
    """V held per tick, qd linear in time: i(t) = (V_k - c qd(t)) / R is linear inside each tick,
    so the trapezoid is exact; compare with the integral done in closed form."""
    from robotfmu.study.metrics import energy_drawn

    ts, R, c = 0.01, 2.0, 0.3
    k = np.arange(50)
    V = 3.0 + np.sin(0.7 * k)  # held over [t_k, t_k+1)
    qd = 0.2 * k * ts + 0.1  # qd(t) = 0.2 t + 0.1, linear
    i_after = (V - c * qd) / R  # what the plant reports at t_k (with V_k applied)
    exact = 0.0
    for m in range(len(k) - 1):
        # int_{t_m}^{t_m+1} V_m (V_m - c (0.2 t + 0.1)) / R dt
        t0, t1 = m * ts, (m + 1) * ts
        exact += V[m] / R * (V[m] * ts - c * (0.1 * (t1**2 - t0**2) + 0.1 * ts))
    got = energy_drawn(V[:, None], i_after[:, None], np.array([R]), ts)
    assert got == pytest.approx(exact, rel=1e-12)
    # a plain rectangle rule on the recorded currents would miss it by far more
    assert abs(float(np.sum(V[:-1] * i_after[:-1]) * ts) - exact) > 1e-6


@pytest.mark.parametrize(
    ("rho", "verdict"), [(1.05, "unstable"), (1.0, "marginal"), (0.9, "stable")]
)
def test_alternating_summary_on_a_known_mode(rho, verdict):
    from robotfmu.analysis import alternating_summary

    ts = 0.01
    k = np.arange(100)
    V = np.column_stack([0.1 * rho**k * (-1.0) ** k + 5 * np.sin(2 * k * ts), np.zeros(100)])
    s = alternating_summary(V, ts, 0.1, 0.6)  # from k = 10: past the 4 ticks a_k needs
    assert s.growth == pytest.approx(rho, rel=1e-5)
    assert s.verdict == verdict
    # the fourth difference of A rho^k (-1)^k, demodulated: A rho^(k-4) (1 + rho)^4 / 16
    top = max(rho**86, rho**95)  # over the last 10 ticks, k = 90..99
    assert s.end_amplitude == pytest.approx(0.1 * top * (1 + rho) ** 4 / 16, rel=1e-2)
    assert alternating_summary(V[:12], ts, 0.0, 0.1).verdict == "below floor"  # too short
    quiet = alternating_summary(1e-3 * V, ts, 0.1, 0.6)  # under the 1 mV floor
    assert quiet.verdict == "below floor" and np.isnan(quiet.growth)
    capped = alternating_summary(V, ts, 0.1, 0.6, v_max=np.array([1.0, 1.0]))
    assert capped.verdict == "saturated" and np.isnan(capped.growth)
