"""The margin search (robotfmu.study.margin, margin_run, margin_report):

- every bad [margin] key or value is a StudyError naming it;
- the order-statistic interval against a brute-force binomial enumeration, and its coverage by
  simulation; the answer is the order statistic k + 1 of the thresholds;
- bisection on a stub metric with known thresholds (no FMUs) brackets each within tolerance,
  and a non-monotone metric is reported;
- on Dask with a stub task: a resumed search gives the same answer and re-runs no row;
- a real small FMU search: direct runs at the ends of the answer's bracket agree with it;
- summary.md's section and the figure; an incomplete search gives no number.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import tomllib
import warnings
from pathlib import Path

import numpy as np
import pytest
from dask_client import local_client

from robotfmu.study import StudyError, study_from_dict
from robotfmu.study.margin import (
    answer,
    bisection_steps,
    draws_for_lower_end,
    quantile_interval,
    ts_ladder,
)
from robotfmu.study.margin_run import (
    MARGIN_CSV,
    _result,
    margin_state,
    margin_values,
    read_margin_rows,
)

KM = {"distribution": "normal", "mean": 1.0, "std": 0.05, "low": 0.9, "high": 1.1}
BASE_SPEC = {
    "name": "margin",
    "seed": 3,
    "base": {"t_end": 1.0, "duration": 0.8, "goal": 0.4},  # the paper's speeds, short
    "factors": {"nominal_km_scale": KM, "nominal_mass_scale": [1.0, 1.2]},
    "margin": {"factor": "payload_mass", "range": [0.0, 4.0], "draws": 3, "tolerance": 0.25},
}


def _spec(**margin):
    margin = {k: v for k, v in {**BASE_SPEC["margin"], **margin}.items() if v is not None}
    return study_from_dict({**BASE_SPEC, "margin": margin})


# -- the spec ------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"colour": 1}, r"unknown key\(s\) \['colour'\]"),
        ({"factor": None}, r"factor = None: required"),
        ({"factor": "payload"}, r"unknown factor 'payload'"),
        ({"factor": "method"}, r"factor = 'method': not a continuous number"),
        ({"factor": "delay"}, r"factor = 'delay': not a continuous number"),
        (
            {"factor": "ts", "range": [0.3, 0.35]},
            r"holds 1 admissible T_s \(T_s = t_end / k "
            r"must divide t_end = 1.0 s\); widen it, e.g. to \[0.25, 0.333333\]",
        ),
        (
            {"factor": "ts", "range": [1e-9, 0.05]},
            r"spans \d+ admissible T_s .* more than 100000: raise low",
        ),
        ({"factor": "ts", "range": [0.01, 0.5]}, r"ts = 0.5 s: .*at least 10 ticks"),
        ({"factor": "t_end"}, r"'t_end': a base-only field"),
        ({"factor": "nominal_km_scale"}, r"draws it at random"),
        ({"factor": "plant.rtol"}, r"an FMU parameter is searched only if \[base\]"),
        ({"range": [1.0]}, r"range = \[1.0\]: required, \[low, high\] \[kg\]"),
        ({"range": [2.0, 1.0]}, r"range = \[2.0, 1.0\]: needs low < high"),
        ({"range": [-1.0, 1.0]}, r"range\[0\] = -1.0: must be >= 0"),
        ({"range": [0.0, "a"]}, r"range\[1\] = 'a': must be a finite number"),
        ({"metric": "max_err"}, r"metric = 'max_err': must be one of \['max_error'"),
        ({"metric": "max_error_j7"}, r"metric = 'max_error_j7': the robot has joints 1..6"),
        ({"metric": "peak_voltage"}, r"limit: required for metric = 'peak_voltage' \[V\]"),
        ({"limit": -1.0}, r"limit = -1.0: must be >= 0 \[rad\]"),
        ({"probability": 1.0}, r"probability = 1.0: must be in \(0, 1\)"),
        ({"probability": True}, r"probability = True: must be a finite number"),
        ({"confidence": 0.0}, r"confidence = 0.0: must be in \(0, 1\)"),
        ({"draws": 0}, r"draws = 0: must be a whole number in 1..10000"),
        ({"draws": 2.5}, r"draws = 2.5: must be a whole number"),
        ({"tolerance": 0.0}, r"tolerance = 0.0: must be > 0 and below the range's width 4"),
        ({"tolerance": 5.0}, r"tolerance = 5.0: must be > 0 and below"),
        ({"check": "yes"}, r"check = 'yes': must be true or false"),
        ({"fixed": 1}, r"\[margin.fixed\] must be a table"),
        ({"fixed": {"kp": 1.0}}, r"\[margin.fixed\] kp: not a factor of \[factors\]"),
        ({"fixed": {"nominal_mass_scale": -1.0}}, r"nominal_mass_scale = -1.0: must be >= 0"),
        ({"fixed": {"nominal_km_scale": 1.0}}, r"draws = 3: no factor is drawn at random"),
    ],
)
def test_bad_margin_keys_and_values(change, message):
    margin = {**BASE_SPEC["margin"], **change}
    margin = {k: v for k, v in margin.items() if v is not None}
    with pytest.raises(StudyError, match=message):
        study_from_dict({**BASE_SPEC, "margin": margin})


def test_a_variant_that_sets_the_factor_and_a_table_that_is_not_one_are_refused():
    data = {**BASE_SPEC, "variants": [{"name": "heavy", "payload_mass": 1.0}]}
    with pytest.raises(StudyError, match="variant 'heavy' sets it"):
        study_from_dict(data)
    with pytest.raises(StudyError, match=r"\[margin\] must be a table"):
        study_from_dict({**BASE_SPEC, "margin": [1]})


def test_defaults_and_identity():
    spec = _spec(tolerance=None, draws=None)
    m = spec.margin
    assert (m.metric, m.column, m.limit, m.probability, m.draws) == (
        "max_error", "max_error_rad", spec.error_limit, 0.05, 40)  # fmt: skip
    assert m.tolerance == 4.0 / 64 and bisection_steps(m) == 6
    # the grid's identity does not depend on the margin section (editing it keeps runs.csv)
    grid_only = study_from_dict({k: v for k, v in BASE_SPEC.items() if k != "margin"})
    assert spec.canonical() == grid_only.canonical()
    again = study_from_dict(tomllib.loads(spec.to_toml()))
    assert again.margin == spec.margin


# -- the statistics ------------------------------------------------------------------------------
def _binom_cdf(j: int, n: int, p: float) -> float:
    return sum(math.comb(n, i) * p**i * (1 - p) ** (n - i) for i in range(j + 1))


CASES = [(20, 0.05, 0.9), (59, 0.05, 0.9), (100, 0.05, 0.9), (40, 0.5, 0.95), (30, 0.2, 0.8),
         (5, 0.9, 0.9)]  # fmt: skip


@pytest.mark.parametrize(("n", "p", "conf"), CASES)
def test_quantile_interval_against_an_enumeration(n, p, conf):
    lo, hi, cov = quantile_interval(n, p, conf)
    a = 1 - conf
    both = lo >= 1 and hi <= n
    cut = a / 2 if both else a
    if lo >= 1:  # the largest rank with B(l - 1) <= alpha/2 (alpha if one-sided)
        assert _binom_cdf(lo - 1, n, p) <= cut + 1e-12
        assert lo == n or _binom_cdf(lo, n, p) > cut
    else:
        assert (1 - p) ** n > a / 2
    if hi <= n:
        assert _binom_cdf(hi - 1, n, p) >= 1 - cut - 1e-12
        assert hi == 1 or _binom_cdf(hi - 2, n, p) < 1 - cut
    enum = sum(math.comb(n, j) * p**j * (1 - p) ** (n - j) for j in range(max(lo, 0), hi))
    assert cov == pytest.approx(enum, abs=1e-12)
    assert cov >= conf - 1e-12


def test_the_interval_covers_the_quantile_as_often_as_it_says():
    n, p, conf = 60, 0.1, 0.9
    lo, hi, cov = quantile_interval(n, p, conf)
    rng = np.random.default_rng(1)
    x = np.sort(rng.exponential(size=(20_000, n)), axis=1)
    q = -math.log(1 - p)  # the exponential's p-quantile
    hit = (x[:, lo - 1] <= q) & (q <= x[:, hi - 1])
    assert abs(hit.mean() - cov) < 4 * math.sqrt(cov * (1 - cov) / len(x))


def test_the_answer_is_the_order_statistic_k_plus_1():
    m = _spec(draws=20, probability=0.12).margin  # k = floor(2.4) = 2
    x = np.linspace(0.5, 3.5, 20)[::-1]  # thresholds, unsorted
    a = answer(x - 0.01, x + 0.01, m)
    assert a.k == 2 and a.estimate == pytest.approx(np.sort(x)[2])
    assert (a.censored, a.at_low, a.below, a.above) == (0, 0, False, False)
    lower = np.full(20, -np.inf)  # every draw exceeds at low
    assert answer(lower, np.zeros(20), m).below
    b = answer(np.full(20, 4.0), np.full(20, np.inf), m)  # none exceeds up to high
    assert b.above and b.censored == 20 and math.isnan(b.estimate)


# -- bisection on a stub metric ------------------------------------------------------------------
def _stub_rows(spec, metric):
    """Run the plan to the end with metric(x, draw's km scale) -> the rows by key."""
    rows = {}
    for _ in range(50):
        state = margin_state(spec, "/nonexistent", rows=rows)
        if state.complete:
            return rows, state
        for key, kind, x in state.todo:
            km = margin_values(spec, key[0], key[1], x)["nominal_km_scale"]
            r = _result({"status": "ok", "error": "", "max_error_rad": metric(x, km)}, spec.margin)
            rows[key] = {"x": x, "kind": kind, **r}
    raise AssertionError("the plan did not end")


def test_bisection_brackets_known_thresholds_within_tolerance():
    spec = _spec(draws=8, tolerance=0.01, range=[0.0, 4.0])
    m = spec.margin

    def threshold(km):
        return 20 * (km - 0.9)  # 0 .. 4 kg over the truncated km draws

    rows, state = _stub_rows(spec, lambda x, km: 0.004 + 0.004 * x / max(threshold(km), 1e-9))
    v = state.variants[0]
    true = np.array([threshold(margin_values(spec, 0, d, 0.0)["nominal_km_scale"])
                     for d in range(m.draws)])  # fmt: skip
    inside = (v.lower < true) & (true <= v.upper)
    assert inside.all(), (v.lower, true, v.upper)
    assert np.all(v.upper - v.lower <= m.tolerance)
    steps = bisection_steps(m)  # two ends, the steps, one or two checks per draw
    assert m.draws * (3 + steps) <= len(rows) <= m.draws * (4 + steps)
    a = v.answer
    assert a.lo < np.sort(true)[a.k] <= a.hi and not v.violations


def test_a_non_monotone_metric_is_reported():
    spec = _spec(draws=2, tolerance=0.5)

    def bump(x, km):  # exceeds only between 1.5 and 2.5 kg: never at the ends, at the check
        return 0.01 if 1.5 < x < 2.5 else 0.001

    _, state = _stub_rows(spec, bump)
    v = state.variants[0]
    assert v.complete and v.violations and all(np.isinf(v.upper))


# -- on Dask: a stub task, resume ------------------------------------------------------------------
@pytest.fixture(scope="module")
def client():
    pytest.importorskip("distributed")
    with local_client(1) as c:
        yield c


def _stub_task(spec, points, name):
    out = []
    for v, d, x in points:
        km = margin_values(spec, v, d, x)["nominal_km_scale"]
        e = 0.004 + 0.004 * x / (20 * (km - 0.9) + 0.1) + 0.001 * v
        out.append(_result({"status": "ok", "error": "", "max_error_rad": e}, spec.margin))
    return out


def test_a_resumed_search_gives_the_same_answer_and_reruns_nothing(client, tmp_path):
    from robotfmu.study.margin_run import run_margin

    data = {**BASE_SPEC, "variants": [{"name": "a"}, {"name": "b", "method": "tustin"}]}
    data["margin"] = {**BASE_SPEC["margin"], "draws": 6}
    spec = study_from_dict(data)
    full = run_margin(spec, tmp_path / "full", client, "none", 1, task=_stub_task)
    whole = margin_state(spec, tmp_path / "full")
    assert whole.complete and full.new == sum(v.runs for v in whole.variants)
    # interrupted: the first 40 % of the rows, and a line cut short
    part = tmp_path / "part"
    shutil.copytree(tmp_path / "full", part)
    lines = (part / MARGIN_CSV).read_text().splitlines(keepends=True)
    kept = lines[: 1 + int(0.4 * (len(lines) - 1))]
    (part / MARGIN_CSV).write_text("".join(kept) + lines[len(kept)][:15])
    before = read_margin_rows(spec, part)
    assert len(before) == len(kept) - 1
    partial = margin_state(spec, part)
    assert not partial.complete and any(v.answer is None for v in partial.variants)
    again = run_margin(spec, part, client, "none", 1, task=_stub_task)
    assert again.new == full.new - len(before)  # only what was missing ran
    after = read_margin_rows(spec, part)
    assert all(after[k] == r for k, r in before.items())  # kept, not re-run
    assert set(after) == set(read_margin_rows(spec, tmp_path / "full"))
    assert len((part / MARGIN_CSV).read_text().splitlines()) == 1 + len(after)  # no repeats
    resumed = margin_state(spec, part)
    for w, r in zip(whole.variants, resumed.variants, strict=True):
        assert w.answer == r.answer and w.runs == r.runs
    # other settings in the same folder are refused
    other = study_from_dict({**data, "margin": {**data["margin"], "tolerance": 0.5}})
    with pytest.raises(StudyError, match="margin search with other settings"):
        run_margin(other, part, client, "none", 1, task=_stub_task)


def test_summary_section_and_figure(client, tmp_path):
    from robotfmu.study.margin_report import margin_figure, margin_lines
    from robotfmu.study.margin_run import run_margin

    spec = _spec(draws=6)
    assert margin_lines(spec, tmp_path)[-1].startswith("| base | not run |")
    run_margin(spec, tmp_path, client, "none", 1, task=_stub_task)
    a = margin_state(spec, tmp_path).variants[0].answer
    text = "\n".join(margin_lines(spec, tmp_path))
    assert "P(max |e| > 0.008 rad) <= 0.05" in text and "0 .. 4 kg" in text
    row = next(x for x in text.splitlines() if x.startswith("| base |"))
    assert f"{a.estimate:.3g} kg ({a.lo:.3g} .. {a.hi:.3g})" in row
    assert f"- .. {a.ci_hi:.3g} kg ({100 * a.coverage:.0f} %)" in row
    assert "needs at least 59 draws" in text
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        png = margin_figure(spec, tmp_path)
    assert png.stat().st_size > 10_000
    lines = (tmp_path / MARGIN_CSV).read_text().splitlines(keepends=True)
    (tmp_path / MARGIN_CSV).write_text("".join(lines[:-3]))
    cut = "\n".join(margin_lines(spec, tmp_path))
    row = next(x for x in cut.splitlines() if x.startswith("| base |"))
    assert "incomplete" in row and f"{a.estimate:.3g}" not in row


# -- T_s: bisection on its admissible values ---------------------------------------------------
def test_the_ts_ladder_is_every_t_end_over_k_in_the_range():
    from robotfmu.validators import tick_count

    lad = ts_ladder(3.0, 0.005, 0.05)
    assert lad == tuple(3.0 / k for k in range(600, 59, -1))
    assert [tick_count(ts, 3.0) for ts in lad] == list(range(600, 59, -1))
    assert ts_ladder(1.0, 0.0999999999, 0.2) == (0.1 / 1.0 * 1.0, 1.0 / 9, 0.125, 1.0 / 7,
                                                 1.0 / 6, 0.2)  # fmt: skip
    spec = _spec(factor="ts", range=[0.0105, 0.1], tolerance=None)
    m = spec.margin
    assert (m.low, m.high, len(m.ladder), m.tolerance) == (1.0 / 95, 0.1, 86, 0.0)
    assert bisection_steps(m) == 7  # ceil(log2(85))
    again = study_from_dict(tomllib.loads(spec.to_toml()))  # the snapped range gives it back
    assert again.margin == m


def test_a_ts_search_brackets_known_thresholds_between_adjacent_values():
    spec = _spec(factor="ts", range=[0.01, 0.1], draws=8, tolerance=None)
    m = spec.margin

    def threshold(km):  # 0.02 .. 0.06 s over the truncated km draws
        return 0.02 + 0.2 * (km - 0.9)

    rows, state = _stub_rows(spec, lambda x, km: 0.008 * x / threshold(km))
    v = state.variants[0]
    true = np.array([threshold(margin_values(spec, 0, d, 0.0)["nominal_km_scale"])
                     for d in range(m.draws)])  # fmt: skip
    # exceeding means x >= threshold: x_i = the smallest ladder value >= the threshold
    lad = np.array(m.ladder)
    x_i = np.array([lad[lad >= t][0] for t in true])
    assert np.all((v.lower < x_i) & (x_i <= v.upper)), (v.lower, x_i, v.upper)
    pairs = zip(v.lower, v.upper, strict=True)
    idx = [(m.ladder.index(lo), m.ladder.index(hi)) for lo, hi in pairs]
    assert all(j == i + 1 for i, j in idx)  # resolved to adjacent admissible values
    assert {r["x"] for r in rows.values()} <= set(m.ladder)  # every run on an admissible T_s
    assert len(rows) <= m.draws * (4 + bisection_steps(m))
    a = v.answer
    assert a.discrete and a.estimate == a.lo and a.lo < np.sort(x_i)[a.k] <= a.hi
    assert not v.violations


# -- a real search on the FMUs ------------------------------------------------------------------
def test_a_real_search_agrees_with_direct_runs(client, fmu_dir, tmp_path):
    from robotfmu.study.runner import run_study
    from robotfmu.study.table import read_rows
    from robotfmu.study.worker import FmuPair, FmuRunner, simulate_values

    data = {**BASE_SPEC, "factors": {"nominal_km_scale": KM}}
    spec = study_from_dict(data)
    quiet = {"client": client, "fmu_dir": fmu_dir, "progress": lambda *a, **k: None}
    res = run_study(spec, tmp_path / "no", margin=False, figures=False, **quiet)
    assert res.margin is None and not (tmp_path / "no" / MARGIN_CSV).exists()
    res = run_study(spec, tmp_path / "s", **quiet)
    state = margin_state(spec, tmp_path / "s")
    v = state.variants[0]
    assert res.margin.new == v.runs and res.margin.failed == 0
    a = v.answer
    assert v.complete and not v.violations and not (a.below or a.above)
    assert a.hi - a.lo <= spec.margin.tolerance
    assert "## Margin: tolerated payload_mass" in (tmp_path / "s" / "summary.md").read_text()
    assert (tmp_path / "s" / "margin.png").exists() and len(read_rows(res.table)) == 1
    # direct runs, in this process: at lo at most k draws exceed, at hi more than k
    plant, ctrl = (next(fmu_dir.glob(f"*_{k}_fmi3.fmu")) for k in ("plant", "controller"))
    pair = FmuPair.from_files(plant, ctrl, 6, "3.0")
    runner = FmuRunner(*pair.extract(tmp_path / "fmus"), 6)
    try:

        def exceeding(x):
            e = [simulate_values(runner, spec, margin_values(spec, 0, d, x))["max_error_rad"]
                 for d in range(spec.margin.draws)]  # fmt: skip
            return sum(x > spec.error_limit for x in e)

        assert exceeding(a.lo) <= a.k < exceeding(a.hi)
    finally:
        runner.close()
    again = run_study(spec, tmp_path / "s", **quiet)  # resumed: nothing left
    assert again.new == 0 and again.margin is None


def test_a_real_ts_search_agrees_with_direct_runs(client, fmu_dir, tmp_path):
    """The T_s a loop tolerates, on its admissible values: at the answer's low end at most k
    draws exceed, at the next admissible T_s more than k."""
    from robotfmu.study.runner import run_study
    from robotfmu.study.worker import FmuPair, FmuRunner, simulate_values

    data = {**BASE_SPEC, "factors": {"nominal_km_scale": KM},
            "margin": {"factor": "ts", "range": [0.01, 0.1], "draws": 3}}  # fmt: skip
    spec = study_from_dict(data)
    quiet = {"client": client, "fmu_dir": fmu_dir, "progress": lambda *a, **k: None}
    run_study(spec, tmp_path / "s", figures=False, **quiet)
    v = margin_state(spec, tmp_path / "s").variants[0]
    a, lad = v.answer, spec.margin.ladder
    assert v.complete and not v.violations and not (a.below or a.above)
    assert a.estimate == a.lo and lad.index(a.hi) == lad.index(a.lo) + 1
    assert 0.01 < a.lo < 0.1  # a real boundary inside the range
    plant, ctrl = (next(fmu_dir.glob(f"*_{k}_fmi3.fmu")) for k in ("plant", "controller"))
    runner = FmuRunner(*FmuPair.from_files(plant, ctrl, 6, "3.0").extract(tmp_path / "f"), 6)
    try:

        def exceeding(ts):
            e = [simulate_values(runner, spec, margin_values(spec, 0, d, ts))["max_error_rad"]
                 for d in range(spec.margin.draws)]  # fmt: skip
            return sum(x > spec.error_limit for x in e)

        assert exceeding(a.lo) <= a.k < exceeding(a.hi)
    finally:
        runner.close()
    k = round(1.0 / a.lo)  # docs/studies.md quotes this search
    claim = (f"0.01–0.1 s: {len(lad)} admissible values, {v.runs} runs) tolerates T_s = "
             f"{a.lo:.3g} s (= 1/{k} s; bracket 1/{k} ..\n1/{k - 1} s)")  # fmt: skip
    docs = (Path(__file__).parents[1] / "docs" / "studies.md").read_text(encoding="utf-8")
    assert claim in docs


# -- docs/studies.md: the shipped study's margin search --------------------------------------------
MARGIN_TABLE = "| discretization (margin search) |"
MARGIN_ROWS = {
    "backward difference (default)": "backward",
    "matched pole-zero": "matched",
    "Tustin, Kb = 0": "tustin, Kb = 0",
    "Tustin, full back-EMF": "tustin, full back-EMF",
}


def test_the_shipped_margin_numbers_in_the_docs(client, fmu_dir, tmp_path):
    """docs/studies.md's margin table, recomputed: the shipped spec's search on the FMUs."""
    from doc_claims import NUMBER, STUDIES_MD, check_digits, same_digits, table

    from robotfmu.study import load_study
    from robotfmu.study.margin_run import run_margin
    from robotfmu.study.worker import FmuPair, FmuPlugin

    spec = load_study("payload_mismatch")
    m = spec.margin
    plant, ctrl = (next(fmu_dir.glob(f"*_{k}_fmi3.fmu")) for k in ("plant", "controller"))
    plugin = FmuPlugin(FmuPair.from_files(plant, ctrl, 6, "3.0"))
    client.register_plugin(plugin, name=plugin.name)
    try:
        done = run_margin(spec, tmp_path, client, plugin.name, 1)
    finally:
        client.unregister_worker_plugin(plugin.name)
    state = margin_state(spec, tmp_path)
    assert state.complete and done.failed == 0
    check_digits(STUDIES_MD, "`payload_mass` in {}–{} kg, {} draws of Km and R",
                 m.low, m.high, m.draws)  # fmt: skip
    check_digits(STUDIES_MD, "bisected to {} kg, the model's link masses exact; {} runs in {}",
                 m.tolerance, done.new, done.rounds)  # fmt: skip
    lines = table(STUDIES_MD, MARGIN_TABLE)
    assert set(lines) == set(MARGIN_ROWS)
    for name, variant in MARGIN_ROWS.items():
        v = next(x for x in state.variants if x.name == variant)
        a = v.answer
        assert not v.violations, v.violations
        cells = lines[name]
        if a.below:
            assert cells[0] == f"none: all {a.n} draws exceed at {m.low:g} kg" and a.at_low == a.n
            continue
        texts = [re.findall(NUMBER, c) for c in cells]
        values = [[a.estimate], [a.lo, a.hi], [a.ci_hi, 100 * a.coverage]]
        assert math.isnan(a.ci_lo) and cells[2].startswith("≤")
        for t, want in zip(texts, values, strict=True):
            ok = len(t) == len(want)
            assert ok and all(same_digits(w, x) for w, x in zip(want, t, strict=True)), (
                name, t, want)  # fmt: skip
    k = state.variants[0].answer.k
    check_digits(STUDIES_MD, "at most {} of the {} draws exceeds", k, m.draws)
    need = draws_for_lower_end(m.probability, m.confidence)
    check_digits(STUDIES_MD, "{} draws give it no lower end (that needs {})", m.draws, need)
    check_digits(STUDIES_MD, "{} draws for p = {} at {} %", need, 0.05, 90)
    assert quantile_interval(need, 0.05, 0.9)[0] == 1 > quantile_interval(need - 1, 0.05, 0.9)[0]


def _error_task(spec, points, name):
    """The stub, with every run above 2 kg failing."""
    rows = _stub_task(spec, points, name)
    for (_, _, x), r in zip(points, rows, strict=True):
        if x > 2.0:
            r.update(metric=math.nan, status="error", error="stub: refused")
            r["exceeded"] = _result({"status": "error", "error": ""}, spec.margin)["exceeded"]
    return rows


def test_failed_runs_count_as_exceeding_and_are_reported(client, tmp_path):
    from robotfmu.study.margin_report import margin_lines
    from robotfmu.study.margin_run import run_margin

    spec = _spec(draws=4)
    done = run_margin(spec, tmp_path, client, "none", 1, task=_error_task)
    v = margin_state(spec, tmp_path).variants[0]
    assert done.failed == v.failed > 0 and v.complete
    assert np.all(v.upper <= 2.0 + spec.margin.tolerance)  # an error at x is "exceeded at x"
    row = next(x for x in margin_lines(spec, tmp_path) if x.startswith("| base |"))
    assert row.split("|")[8].strip() == str(v.failed)


def _deadly_task(spec, points, name):
    """The stub, with the worker process dying at draw 1's high end."""
    if any(d == 1 and x == spec.margin.high for _, d, x in points):
        os._exit(1)
    return _stub_task(spec, points, name)


def test_a_run_that_kills_its_worker_is_one_error_row(tmp_path):
    """Its batch (the whole first round here) is split into single runs, and only the run that
    kills its worker alone is an error row (counted exceeding); the search goes on to the end
    and gives the answer of the stub search with that run exceeding."""
    import dask
    from distributed import Client, LocalCluster

    from robotfmu.study.margin_run import run_margin

    spec = _spec(draws=4)
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cluster = LocalCluster(
            n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None
        )
        with Client(cluster) as c:
            done = run_margin(spec, tmp_path, c, "none", 1, batch_size=8, task=_deadly_task)
        cluster.close()
    rows = read_margin_rows(spec, tmp_path)
    bad = [k for k, r in rows.items() if r["status"] != "ok"]
    assert bad == [(0, 1, 1)] and done.failed == 1
    assert rows[(0, 1, 1)]["error"].startswith("the worker running it died")
    assert rows[(0, 1, 1)]["exceeded"]
    v = margin_state(spec, tmp_path).variants[0]
    assert v.complete and v.runs == len(rows)


def test_the_cli_runs_the_search_after_the_grid_and_skips_it_on_request(
    client, fmu_dir, tmp_path, capsys
):
    from robotfmu.cli import main

    spec = tmp_path / "m.toml"
    spec.write_text(
        'name = "m"\nseed = 3\n[base]\nt_end = 1.0\nduration = 0.8\ngoal = 0.4\n'
        '[factors]\nnominal_km_scale = { distribution = "normal", mean = 1.0, std = 0.05, '
        "low = 0.9, high = 1.1 }\n"
        '[margin]\nfactor = "payload_mass"\nrange = [0.0, 4.0]\ndraws = 2\ntolerance = 0.5\n'
    )
    common = ["study", str(spec), "--scheduler", client.scheduler.address, "--fmu-dir",
              str(fmu_dir), "--out"]  # fmt: skip
    for flag, out in (("--no-margin", tmp_path / "a"), ("--limit", tmp_path / "b")):
        extra = [flag] if flag == "--no-margin" else [flag, "1"]
        assert main([*common, str(out), *extra]) == 0
        assert "margin:" not in capsys.readouterr().out and not (out / MARGIN_CSV).exists()
        text = (out / "summary.md").read_text()
        assert "| base | not run |" in text
    out = tmp_path / "c"
    assert main([*common, str(out)]) == 0
    parsed = _toml_spec(spec)
    state = margin_state(parsed, out)
    runs, rounds = state.variants[0].runs, bisection_steps(parsed.margin) + 2
    assert f"margin: {runs} runs in {rounds} rounds, 0 failed" in capsys.readouterr().out
    text = (out / "summary.md").read_text()
    assert f"{state.variants[0].answer.estimate:.3g} kg" in text and "Margin search:" in text
    # other settings into the same folder: refused before any run, both tables kept
    spec.write_text(spec.read_text().replace("tolerance = 0.5", "tolerance = 0.25"))
    grid, margin = ((out / f).read_text() for f in ("runs.csv", MARGIN_CSV))
    assert main([*common, str(out)]) == 2
    assert "holds a margin search with other settings" in capsys.readouterr().err
    assert [(out / f).read_text() for f in ("runs.csv", MARGIN_CSV)] == [grid, margin]


def _toml_spec(path):
    return study_from_dict(tomllib.loads(Path(path).read_text()))


def test_the_docs_margin_example_parses_with_the_docs_spec():
    """docs/studies.md's [margin] block, appended to its spec example, is a valid spec."""
    from doc_claims import STUDIES_MD

    blocks = re.findall(r"```toml\n(.*?)```", STUDIES_MD.read_text(encoding="utf-8"), re.S)
    margin_block = next(b for b in blocks if b.startswith("[margin]"))
    spec = study_from_dict(tomllib.loads(blocks[0] + margin_block))
    m = spec.margin
    assert (m.factor, m.low, m.high, m.draws, m.tolerance, dict(m.fixed)) == (
        "payload_mass", 0.0, 3.0, 20, 0.05, {"nominal_mass_scale": 1.0})  # fmt: skip
