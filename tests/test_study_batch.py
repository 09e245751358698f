"""A task's runs batched: the metrics of a batch computed at once
(robotfmu.study.metrics.run_metrics_batch, robotfmu.analysis's *_batch / *s functions) and the
rows of a batch (robotfmu.study.worker.execute_runs) against the same runs one at a time, bit
for bit; the per-row wall times shares of the batch's; the nominal model of a Monte-Carlo run
(RobotDescription.scaled, robot_parameter_values of the scaled fields) against the full
computation."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from robotfmu.study import study_from_dict
from robotfmu.study.metrics import run_metrics, run_metrics_batch

TS = 0.01
N = 6
LIMIT = np.full(N, 20.0)
R = np.linspace(0.4, 1.6, N)


def _run(rng: np.random.Generator, ticks: int, kind: str) -> dict[str, np.ndarray]:
    """Recorded arrays of a made-up run: a smooth move with noise, plus what ``kind`` adds."""
    t = np.arange(ticks) * TS
    e = 1e-3 * np.sin(t[:, None] * np.arange(1, N + 1)) + 1e-5 * rng.normal(size=(ticks, N))
    V = 5.0 * np.cos(t[:, None] * np.arange(1, N + 1)) + 1e-4 * rng.normal(size=(ticks, N))
    i = V / R + 1e-3 * rng.normal(size=(ticks, N))
    alt = (-1.0) ** np.arange(ticks)[:, None]
    if kind == "growing":  # a z = -1 mode at |z| = 1.02 above the floor: unstable
        V = V + 0.01 * alt * 1.02 ** np.arange(ticks)[:, None] * np.ones(N)
    elif kind == "decaying":  # at |z| = 0.99 from 1 V: stable
        V = V + 1.0 * alt * 0.99 ** np.arange(ticks)[:, None] * np.ones(N)
    elif kind == "saturated":
        V[ticks // 3 :, 1] = LIMIT[1]
        V[ticks // 3 :: 2, 2] = -LIMIT[2]  # an alternation at the limit
        V[ticks // 3 + 1 :: 2, 2] = LIMIT[2]
    elif kind == "nan_error":
        e[ticks // 2 :, 3] = np.nan
    elif kind == "nan_voltage":
        V[ticks // 2, 4] = np.nan
    elif kind == "inf_voltage":
        V[ticks // 2, 0] = np.inf
    return {"t": t, "e": e, "V": V, "i": i}


KINDS = ("plain", "growing", "decaying", "saturated", "nan_error", "nan_voltage", "inf_voltage")


def _same(a: dict, b: dict) -> None:
    assert list(a) == list(b)
    for k in a:
        x, y = a[k], b[k]
        assert type(x) is type(y), (k, x, y)
        if isinstance(x, float):
            assert x == y or (math.isnan(x) and math.isnan(y)), (k, x, y)
            assert math.copysign(1.0, x) == math.copysign(1.0, y), (k, x, y)
        else:
            assert x == y, (k, x, y)


@pytest.mark.parametrize("ticks", [301, 7, 2, 1])
def test_a_batch_of_metrics_is_each_run_alone(ticks):
    """Every kind of run (a growing and a decaying z = -1 mode, saturation, NaN and inf
    samples) in one batch: each row equals run_metrics of the run alone, bit for bit, and the
    verdicts are what the signals hold."""
    rng = np.random.default_rng(11)
    runs = [_run(rng, ticks, kind) for kind in KINDS for _ in range(2)]
    kw = {"ts": TS, "voltage_limit": LIMIT, "amplifier_limit": LIMIT, "resistance": R}
    rows = run_metrics_batch(runs, **kw)
    assert len(rows) == len(runs)
    for arrays, row in zip(runs, rows, strict=True):
        _same(row, run_metrics(arrays, **kw))
    verdicts = dict(
        zip([k for k in KINDS for _ in range(2)], [r["verdict"] for r in rows], strict=True)
    )
    if ticks == 301:
        assert verdicts["growing"] == "unstable" and verdicts["decaying"] == "stable"
        assert verdicts["plain"] == "below floor" and verdicts["saturated"] == "saturated"
        assert verdicts["nan_error"] == "unstable"  # a diverged run
        growth = [r["growth_per_tick"] for r in rows[2:4]]
        assert growth == pytest.approx([1.02, 1.02], abs=2e-3)
        assert rows[0]["energy_J"] > 0 and math.isinf(rows[8]["max_error_rad"])
        assert rows[10]["peak_voltage_V"] == math.inf  # NaN counts as inf
        assert rows[12]["peak_voltage_V"] == np.finfo(float).max  # inf as the largest float
    assert run_metrics_batch([], **kw) == []


def test_batch_metrics_against_the_formulas_joint_by_joint():
    """The batch's per-joint numbers (the runs' reductions along contiguous ticks, joints and
    runs transposed inside) against the definitions written out joint by joint and tick by
    tick in plain Python: a mixed-up axis or joint gives another run's or joint's number."""
    rng = np.random.default_rng(5)
    runs = [_run(rng, 301, kind) for kind in ("plain", "growing", "saturated", "decaying")]
    for k, r in enumerate(runs):  # every joint and run its own scale
        r["e"] = r["e"] * (1.0 + np.arange(N) + 10 * k)
    kw = {"ts": TS, "voltage_limit": LIMIT, "amplifier_limit": LIMIT, "resistance": R}
    rows = run_metrics_batch(runs, **kw)
    for r, row in zip(runs, rows, strict=True):
        e, V, i = (r[key].tolist() for key in ("e", "V", "i"))
        for j in range(N):
            ej = [x[j] for x in e]
            vj = [x[j] for x in V]
            assert row[f"max_error_j{j + 1}_rad"] == max(abs(x) for x in ej)
            rms = math.sqrt(math.fsum(x * x for x in ej) / len(ej))
            assert row[f"rms_error_j{j + 1}_rad"] == pytest.approx(rms, rel=1e-14)
            assert row[f"peak_voltage_j{j + 1}_V"] == max(abs(x) for x in vj)
            sat = sum(abs(x) >= LIMIT[j] - 1e-9 for x in vj) * TS
            assert row[f"saturation_time_j{j + 1}_s"] == pytest.approx(sat, rel=1e-15)
        energy = 0.0
        for k in range(len(V) - 1):
            for j in range(N):
                v0 = min(max(V[k][j], -LIMIT[j]), LIMIT[j])
                v1 = min(max(V[k + 1][j], -LIMIT[j]), LIMIT[j])
                i_end = i[k + 1][j] - (v1 - v0) / R[j]
                energy += v0 * 0.5 * (i[k][j] + i_end) * TS
        assert row["energy_J"] == pytest.approx(energy, rel=1e-12)
    # the alternating component per tick: (-1)^k (V_k - 4 V_k-1 + 6 V_k-2 - 4 V_k-3 + V_k-4) / 16
    from robotfmu.analysis import alternating_component

    V = runs[1]["V"]
    a = alternating_component(V)
    assert a.shape == V.shape and a.flags.c_contiguous
    for k in (0, 3, 4, 5, 150, 300):
        for j in (0, 5):
            want = (
                0.0
                if k < 4
                else (-1.0) ** k
                * (V[k, j] - 4 * V[k - 1, j] + 6 * V[k - 2, j] - 4 * V[k - 3, j] + V[k - 4, j])
                / 16
            )
            assert a[k, j] == pytest.approx(want, rel=1e-12, abs=1e-15)


def _plugin(built_fmus):
    from robotfmu.study.worker import FmuPair, FmuPlugin

    paths = [built_fmus.kind("puma560", k, (3,))[3] for k in ("plant", "controller")]
    plugin = FmuPlugin(FmuPair.from_files(*paths, 6, "3.0"))
    plugin.setup()
    return plugin


def test_a_batch_of_rows_is_each_run_alone(built_fmus):
    """A Monte-Carlo study over two T_s and two methods (so the batch's metrics fall into two
    groups of settings) with one run the scenario refuses: execute_runs gives the rows of
    execute_run one at a time (every column but the wall time); each row's wall time is > 0
    and together they are no more than the batch's."""
    from robotfmu.study.worker import execute_run, execute_runs

    spec = study_from_dict({
        "name": "batch", "seed": 3, "samples": 3,
        "base": {"t_end": 0.5},
        "variants": [{"name": "backward"}, {"name": "tustin", "method": "tustin"}],
        "factors": {
            "ts": [0.01, 0.005],
            "nominal_mass_scale": {"distribution": "normal", "mean": 1.0, "std": 0.05},
            "controller.V_max2": [20.0, -1.0],
        },
    })  # fmt: skip
    plugin = _plugin(built_fmus)
    try:
        runner = plugin.runner()
        indices = list(range(spec.n_runs))
        t0 = time.perf_counter()
        rows = execute_runs(runner, spec, indices)
        wall = time.perf_counter() - t0
        alone = [execute_run(runner, spec, i) for i in indices]
    finally:
        plugin.teardown()
    assert [r["run"] for r in rows] == indices
    statuses = {r["status"] for r in rows}
    assert statuses == {"ok", "error"}, statuses  # V_max2 = -1 is refused by the FMU
    assert all("V_max2" in r["error"] for r in rows if r["status"] == "error")
    shares = [r.pop("wall_time_s") for r in rows]
    assert all(s > 0 for s in shares) and sum(shares) <= wall
    for a, b in zip(rows, alone, strict=True):
        assert b.pop("wall_time_s") > 0
        _same(a, b)


@pytest.mark.parametrize("robot", ["puma560", "panda"])
def test_parameter_values_of_some_fields_are_those_of_the_full_table(robot):
    from robotfmu.builder.robot_params import robot_parameter_values
    from robotfmu.description import load_robot

    r = load_robot(robot).scaled(mass=1.1, inertia=0.9, resistance=1.2)
    full = robot_parameter_values(r)
    for fields in (["mass"], ["inertia", "resistance"], ["resistance", "mass", "inertia"]):
        some = robot_parameter_values(r, fields)
        assert some and set(some) < set(full)
        assert list(some) == [k for k in full if k in some]  # table order
        assert all(type(v) is float and v == full[k] for k, v in some.items())
    n = r.n
    assert len(robot_parameter_values(r, ["mass"])) == n
    assert len(robot_parameter_values(r, ["inertia"])) == 6 * n
