"""Every number docs/results.md and README.md print from a run, recomputed and held to them
(issue 14).

Each claim is the page's own text with ``{}`` for its numbers (:data:`CLAIMS`; tests/doc_claims.py
finds its one occurrence, line breaks aside) or one of its tables; the test recomputes the
numbers with the code that printed them and compares:

- **digits**: the computed value, rounded to the printed significant digits, is the printed
  number (``doc_claims.same_digits``: "1.0654" takes 1.06536, "0" only 0.0);
- **x2**: round-off numbers (differences of two integrations near 1e-13 rad, the analog loop's
  4e-9 rad), whose digits depend on the platform's floating point: within a factor 2;
- **exact**: counts, verdicts, lists of T_s.

Where the numbers come from (the runs are cached for the session and shared):

- the results table and its prose: ``paper_runs`` (tests/conftest.py): the FMU co-simulations
  ``robotfmu run`` makes (robotfmu.experiments.paper._scenarios, FMI 3.0, 3 s) and the analog
  loop; the monolithic references ``paper_monolithic``;
- the design numbers and the verdict table: ``robotfmu.design.design_report`` (203 poses);
- the T_s sweep and the PID comparison: ``robotfmu.experiments.sweeps.ts_sweep`` and
  ``pid_speed`` with ``engine="fmu"`` (the FMU co-simulation: 6 s instead of the batched RK4's
  40 s, the same numbers to 1e-8 rad; `robotfmu run` uses the RK4);
- the other arms: their FMUs built for the session (UR5, Panda).

The numbers of the shipped study are held to RESULTS_MD in tests/test_study.py (on its Dask
cluster), those of docs/using-the-fmus.md in tests/test_interop.py. Timings (wall times, speeds)
are bench numbers, measured by hand: RESULTS_MD says so where it prints them, and
:func:`test_every_number_of_the_result_sections_is_claimed` lists them as such.
"""

from __future__ import annotations

import csv
import math
import re

import numpy as np
import pytest
from doc_claims import (
    NUMBER,
    README,
    RESULTS_MD,
    check_digits,
    check_order,
    claim_regex,
    doc_text,
    printed,
    same_digits,
    same_order,
    table,
    to_float,
)

from robotfmu import load_robot
from robotfmu.analysis import ALTERNATING_FLOOR_V, z_minus_one_mode
from robotfmu.closed_loop import fmu_status
from robotfmu.control import ControllerConfig

pytestmark = pytest.mark.skipif(not fmu_status()[0], reason="FMU sources/master not available")

TS = 0.01

#: docs/results.md's claims, name -> its text with ``{}`` for each number (the test of each is named
#: after it); the tables are parsed whole (RESULTS, VERDICTS, ARMS)
CLAIMS = {
    # the paper's numbers (design toolkit)
    "gains": "R = 0.01 gives K = [{}, {}] (eq. 22;",
    "bandwidth": "closed-loop bandwidth {} rad/s;",
    "ts_range": "T_s ∈ [{}, {}] s;",
    "eq26": "Tustin C(z) = ({} z − {})/(z + 1) (eq. 26)",
    "eq31": "z² − {} z + {} with poles {} ± {}i (eq. 31–32)",
    # the Tustin loop on the full plant
    "tustin_max_z": "(max |z| = {} at T_s = 0.01: the largest over all six joints and the {} "
    "poses of the design check; joint 2 alone at the pose qn, D₂₂ = {} kg·m², has {})",
    "tustin_growth": "grows by a factor {} per tick and the voltages saturate at {} V",
    "kb0_tracks": "With Kb = 0 — the paper's idealization — Tustin tracks to {} rad",
    "kb0_max_z": "slightly unstable, max |z| = {}, from the motors' viscous friction Bm",
    "backward_max_z": "(max |z| = {} at T_s = 0.01, over all joints and poses; joint 2 at qn: "
    "{}): {} mrad on the full plant, {} V peak, no saturation",
    "verdict_poses": "the design toolkit's (every joint, {} poses;",
    # the T_s sweep
    "floor": "that estimate says nothing where the component stays below {} mV",
    "floor_trace": "up to {} mV for a window or two in the stable runs",
    "backward_meets": "backward difference meets 0.008 rad from {} to {} ms;",
    "tustin_meets": "Tustin meets it over the {} s run only for T_s ≤ {} ms",
    "tustin_sweep_growth": "its z = −1 component grows by {} per tick at {} ms, {} at {} ms, {} "
    "at {} ms (measured; at {} and {} ms it stays below the {} mV floor within {} s)",
    # PID against feedback linearization
    "pid": "({} / {} / {} / {} rad for {} / {} / {} / {} s moves, against {} / {} / {} / {} rad "
    "for feedback linearization; at {} s and faster both hit the {} V limit: the back-EMF caps "
    "joint 2 near {} rad/s)",
    # the other arms
    "arms_max_z": "(max |z| {} UR5, {} Panda at T_s = 0.01 s, over D_jj(q) within the joint "
    "limits), backward difference stable ({}, {});",
    "arms_cross": "the co-simulation equals `robotfmu.sampled` to {} rad (UR5) and {} rad "
    "(Panda) over the first second",
    # the exchange
    "cross_check": "same ZOH) to {} rad over the first second (the default and the Tustin run):",
}

RESULTS = "| scenario | max \\|e\\| [mrad] (joint) |"
RESULT_ROWS = {
    "analog (continuous feedback linearization)": "analog",
    "Tustin, full plant (the paper's controller)": "tustin",
    "Tustin with prewarping at 20 rad/s, full plant": "prewarp20",
    "backward difference (the default), full plant": "backward",
    "Tustin, Kb = 0 (torque-source drive)": "tustin_kb0",
    "matched pole-zero, full plant": "matched",
}
VERDICTS = "| method | verdict (implemented loop"
ARMS = "| robot | scenario |"
ARM_ROWS = {
    ("ur5 (6 joints)", "backward difference (default)"): ("ur5", "backward"),
    ("ur5", "Tustin, full plant"): ("ur5", "tustin"),
    ("panda (7 joints)", "backward difference (default)"): ("panda", "backward"),
    ("panda", "Tustin, full plant"): ("panda", "tustin"),
}


def _cell(text: str) -> tuple[str, str]:
    """'91.1 (3)' -> ('91.1', '3'); '4e-9 (round-off)' -> ('4e-9', 'round-off')."""
    m = re.fullmatch(rf"({NUMBER})(?: \((.+)\))?", text.strip())
    assert m, text
    return m.group(1), m.group(2) or ""


def _row_problems(where: str, cells: list[str], res, round_off: bool = False) -> list[str]:
    """The cells max |e| (joint), max RMS e, peak |V|, time in saturation of a RESULTS_MD results
    row against ``res.metrics()``: what does not match."""
    m = res.metrics()
    e = 1e3 * np.asarray(m["max_error"])
    j = int(np.argmax(e))
    computed = [e[j], 1e3 * float(np.max(m["rms_error"])), float(np.max(m["peak_voltage"]))]
    computed.append(float(np.max(m["saturation_time"])))
    (e_txt, joint), rest = _cell(cells[0]), cells[1:]
    texts = [e_txt, *rest]
    bad = []
    for k, (t, v) in enumerate(zip(texts, computed, strict=True)):
        ok = same_order(v, t) if (round_off and k < 2) else same_digits(v, t)
        if not ok:
            bad.append(f"{where}: cell {k + 1} prints {t}, computed {v:.6g}")
    want_joint = "round-off" if round_off else str(j + 1)
    if joint != want_joint:
        bad.append(f"{where}: joint of the max prints {joint!r}, computed {want_joint!r}")
    return bad


@pytest.fixture(scope="module")
def puma():
    return load_robot("puma560")


@pytest.fixture(scope="module")
def design(puma_design):
    return puma_design


# -- the results table and what it says -----------------------------------------------------------
def test_results_table(paper_runs):
    """The results table of docs/results.md and of README, row by row: max |e| [mrad] with its
    joint, max RMS e [mrad], peak |V| [V], time in saturation [s] of ``robotfmu run``'s runs
    (digits; the analog loop's round-off errors: x2)."""
    bad = []
    for doc in (RESULTS_MD, README):
        rows = table(doc, RESULTS)
        assert set(rows) == set(RESULT_ROWS), (doc.name, sorted(rows))
        for name, tag in RESULT_ROWS.items():
            where = f"{doc.name}: {name}"
            bad += _row_problems(where, rows[name], paper_runs[tag], round_off=tag == "analog")
    assert not bad, "\n".join(bad)


def test_tustin_loop_numbers(paper_runs, design, puma):
    """The Tustin loop on the full plant: the design check's max |z| over every joint and the
    203 poses, joint 2's at the pose qn; the run's growth per tick of the z = -1 component (the
    one estimate, robotfmu.analysis.z_minus_one_mode) and its saturation at V_max."""
    from robotfmu.design import implemented_loop_poles, joint_inertia_samples, pd_coefficients
    from robotfmu.dynamics import mass_matrix

    d22 = float(mass_matrix(puma, puma.pose("qn"))[1, 1])
    b2 = float(puma.electrical_damping[1])
    coeffs = pd_coefficients(1000.0, math.sqrt(2000.0), TS, "tustin")
    joint2 = np.max(np.abs(implemented_loop_poles(d22, b2, TS, coeffs)))
    poses = joint_inertia_samples(puma).shape[0]
    z = design.sampled.max_abs_z("tustin", TS)
    check_digits(RESULTS_MD, CLAIMS["tustin_max_z"], z, poses, d22, joint2)
    run = paper_runs["tustin"]
    mode = z_minus_one_mode(run.V, run.ts, v_max=run.voltage_limit)
    assert mode.verdict == "unstable"
    check_digits(RESULTS_MD, CLAIMS["tustin_growth"], mode.growth, np.max(np.abs(run.V)))
    check_digits(RESULTS_MD, CLAIMS["verdict_poses"], poses)


def test_kb0_and_backward_numbers(paper_runs, design, puma):
    """Tustin with Kb = 0 (its max |e|, its loop's max |z| from the design toolkit) and the
    default backward difference (max |z| over joints and poses, joint 2's at qn, max |e|, peak
    |V|, no saturation)."""
    from robotfmu.design import implemented_loop_poles, pd_coefficients
    from robotfmu.dynamics import mass_matrix
    from robotfmu.experiments.paper import loop_verdict

    kb0 = paper_runs["tustin_kb0"].metrics()
    check_digits(RESULTS_MD, CLAIMS["kb0_tracks"], float(np.max(kb0["max_error"])))
    kb0_plant = puma.replace(back_emf_constant=0.0)
    _, z_kb0 = loop_verdict(kb0_plant, ControllerConfig(method="tustin"), TS)
    check_digits(RESULTS_MD, CLAIMS["kb0_max_z"], z_kb0)
    d22 = float(mass_matrix(puma, puma.pose("qn"))[1, 1])
    coeffs = pd_coefficients(1000.0, math.sqrt(2000.0), TS, "backward")
    b2 = float(puma.electrical_damping[1])
    joint2 = np.max(np.abs(implemented_loop_poles(d22, b2, TS, coeffs)))
    m = paper_runs["backward"].metrics()
    assert np.all(m["saturation_time"] == 0.0)
    check_digits(
        RESULTS_MD,
        CLAIMS["backward_max_z"],
        design.sampled.max_abs_z("backward", TS),
        joint2,
        1e3 * float(np.max(m["max_error"])),
        float(np.max(m["peak_voltage"])),
    )


def test_cross_check_of_the_paper_runs(paper_runs, paper_monolithic):
    """The co-simulated default and Tustin runs against the monolithic simulation over the
    first second (x2: round-off; test_paper_claims asserts < 1e-6 rad over 2.5 s)."""
    n = round(1.0 / TS) + 1
    dq = max(
        float(np.max(np.abs(paper_runs[tag].q[:n] - paper_monolithic[name].q[:n])))
        for tag, name in (("backward", "default"), ("tustin", "tustin"))
    )
    check_order(RESULTS_MD, CLAIMS["cross_check"], dq)


# -- the design toolkit ---------------------------------------------------------------------------
def test_design_numbers(design):
    """The paper's numbers as `robotfmu design` computes them: K (eq. 22), the bandwidth, the
    T_s range (eq. 24), Tustin's C(z) (eq. 26) and the idealized loop (eq. 31-32)."""
    check_digits(RESULTS_MD, CLAIMS["gains"], design.kp, design.kd)
    check_digits(RESULTS_MD, CLAIMS["bandwidth"], design.bandwidth)
    check_digits(RESULTS_MD, CLAIMS["ts_range"], *design.ts_range)
    c = design.controllers["tustin"]
    assert c.a1 == 1.0
    check_digits(RESULTS_MD, CLAIMS["eq26"], c.b0, -c.b1)
    loop = design.idealized["tustin"]
    poly = np.asarray(loop.reduced_polynomial) / loop.reduced_polynomial[0]
    pole = max(loop.poles, key=lambda z: z.imag)
    check_digits(RESULTS_MD, CLAIMS["eq31"], -poly[1], poly[2], pole.real, pole.imag)


def test_verdict_table(design):
    """One verdict per method over the 23 swept T_s, and max |z| at 1, 10 and 20 ms."""
    from robotfmu.design.report import _stable_span

    rows = table(RESULTS_MD, VERDICTS)
    chk = design.sampled
    assert [r.split()[0] for r in rows] == ["tustin", "prewarp", "backward", "matched"]
    bad = []
    for name, (span, zs) in rows.items():
        m = name.split()[0]
        if span != _stable_span(chk, m):
            bad.append(f"{m}: prints {span!r}, computed {_stable_span(chk, m)!r}")
        for text, ts in zip(zs.split(" / "), (0.001, 0.01, 0.02), strict=True):
            if not same_digits(chk.max_abs_z(m, ts), text):
                bad.append(f"{m} at {ts} s: prints {text}, computed {chk.max_abs_z(m, ts):.6g}")
    assert chk.ts_grid.size == 23 and chk.ts_grid.min() == 1e-4 and chk.ts_grid.max() == 0.02
    assert not bad, "\n".join(bad)


# -- the T_s sweep and the PID comparison ---------------------------------------------------------
@pytest.fixture(scope="module")
def ts_sweep(puma, paper_fmu_dir, tmp_path_factory):
    """The T_s sweep of `robotfmu run` (1 to 20 ms, every method, 3 s) on the FMUs:
    {(T_s [ms], method): CSV row} and its notes."""
    from robotfmu.experiments import sweeps

    out = tmp_path_factory.mktemp("ts_sweep")
    exp = sweeps.ts_sweep(out, puma, engine="fmu", fmu_dir=paper_fmu_dir)
    with (out / "ts_sweep.csv").open() as fh:
        rows = {(round(1e3 * float(r["ts_s"])), r["method"]): r for r in csv.DictReader(fh)}
    return rows, exp.notes


def test_ts_sweep_numbers(ts_sweep):
    """Backward difference within 0.008 rad (unsaturated) at every swept T_s, Tustin only up to
    6 ms; Tustin's growth per tick at 3, 10 and 20 ms and below the floor at 1 and 2 ms; the
    floor and the largest envelope the stable runs leave below it (the reference's jerk steps)
    and in how many windows; the estimate agrees with the verdict."""
    rows, notes = ts_sweep
    grid = sorted({t for t, _ in rows})

    def ok(t, m):
        r = rows[(t, m)]
        return float(r["max_error_rad"]) < 0.008 and float(r["saturation_time_s"]) == 0.0

    assert grid == [1, 2, 3, 4, 5, 6, 8, 10, 12, 15, 20]
    assert all(ok(t, "backward") for t in grid)
    check_digits(RESULTS_MD, CLAIMS["backward_meets"], grid[0], grid[-1])
    t_run, t_max = (to_float(x) for x in printed(RESULTS_MD, CLAIMS["tustin_meets"]))
    tustin_ok = [t for t in grid if ok(t, "tustin")]
    assert t_run == 3.0 and tustin_ok == [t for t in grid if t <= t_max], tustin_ok
    texts = printed(RESULTS_MD, CLAIMS["tustin_sweep_growth"])
    at = [int(to_float(x)) for x in texts[1:6:2]] + [int(to_float(x)) for x in texts[6:8]]
    growth = {t: float(rows[(t, "tustin")]["alternating_growth_per_tick"]) for t in grid}
    values = []
    for t in at[:3]:
        values += [growth[t], t]
    values += [at[3], at[4], 1e3 * ALTERNATING_FLOOR_V, 3.0]
    check_digits(RESULTS_MD, CLAIMS["tustin_sweep_growth"], *values)
    assert [t for t in grid if math.isnan(growth[t])] == at[3:5]
    assert {rows[(t, "tustin")]["verdict"] for t in grid} == {"unstable"}
    check_digits(RESULTS_MD, CLAIMS["floor"], 1e3 * ALTERNATING_FLOOR_V)
    stable = [r for r in rows.values() if r["verdict"] == "stable"]
    assert {r["method"] for r in stable} == {"backward", "matched"} and len(stable) == 22
    assert all(math.isnan(float(r["alternating_growth_per_tick"])) for r in stable)
    peak = max(float(r["alternating_peak_V"]) for r in stable)
    check_digits(RESULTS_MD, CLAIMS["floor_trace"], 1e3 * peak)
    assert 1 <= max(int(r["alternating_windows_used"]) for r in stable) <= 2  # "a window or two"
    assert any("agrees with the verdict" in n for n in notes), notes


@pytest.fixture(scope="module")
def pid_speed(puma, paper_fmu_dir, tmp_path_factory):
    """The PID-against-FL comparison of `robotfmu run` on the FMUs: {(duration, law): row}."""
    from robotfmu.experiments import sweeps

    out = tmp_path_factory.mktemp("pid_speed")
    sweeps.pid_speed(out, puma, engine="fmu", fmu_dir=paper_fmu_dir)
    with (out / "pid_speed.csv").open() as fh:
        return {(float(r["duration_s"]), r["law"]): r for r in csv.DictReader(fh)}


def test_pid_against_feedback_linearization(pid_speed, puma):
    """The PID baseline's and feedback linearization's max |e| for the 4, 2, 1 and 0.5 s moves
    (the baseline's gains are robotfmu.control.ControllerConfig's: halving pid_ki fails this);
    both saturate exactly for the 1 s move and faster, where joint 2 peaks near its back-EMF
    limited speed."""
    texts = printed(RESULTS_MD, CLAIMS["pid"])
    durations = [to_float(x) for x in texts[4:8]]
    assert durations == [4.0, 2.0, 1.0, 0.5]

    def err(d, law):
        return float(pid_speed[(d, law)]["max_error_rad"])

    fast = to_float(texts[12])
    sat = {k: float(r["saturation_time_s"]) > 0 for k, r in pid_speed.items()}
    assert sat == {(d, law): d <= fast for d, law in pid_speed}, sat
    qd2 = [float(r["peak_velocity_j2_rad_s"]) for (d, _), r in pid_speed.items() if d <= fast]
    assert len({f"{v:.2g}" for v in qd2}) == 1, qd2
    check_digits(
        RESULTS_MD,
        CLAIMS["pid"],
        *[err(d, "PID baseline") for d in durations],
        *durations,
        *[err(d, "feedback linearization") for d in durations],
        fast,
        float(puma.voltage_limit[1]),
        qd2[0],
    )


# -- the other arms -------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def arms(arm_runs):
    """UR5 and Panda (tests/conftest.py's ``arm_runs``): {robot: {"backward": run, "tustin":
    run, "cross": max |dq| of the default run against robotfmu.sampled over the first second,
    "max_z": {method: max |z| of the design toolkit's check}}}."""
    from robotfmu.experiments.paper import loop_verdict

    out = {}
    for name, runs in arm_runs.items():
        robot = load_robot(name)
        ref = runs["monolithic"]
        cross = float(np.max(np.abs(runs["backward"].q[: len(ref.t)] - ref.q)))
        max_z = {
            m: loop_verdict(robot, ControllerConfig(method=m), TS)[1]
            for m in ("tustin", "backward")
        }
        out[name] = {"backward": runs["backward"], "tustin": runs["tustin"], "cross": cross,
                     "max_z": max_z}  # fmt: skip
    return out


def test_other_arms(arms):
    """The UR5 and Panda table, their loops' max |z| (design toolkit) and the cross-check of
    their default runs against robotfmu.sampled over the first second (x2: round-off)."""
    lines = table(RESULTS_MD, ARMS)
    keys = {(k, v[0]): v[1:] for k, v in lines.items()}
    assert set(keys) == set(ARM_ROWS), sorted(keys)
    bad = []
    for key, (robot, method) in ARM_ROWS.items():
        bad += _row_problems(" / ".join(key), keys[key], arms[robot][method])
    assert not bad, "\n".join(bad)
    z = {r: arms[r]["max_z"] for r in ("ur5", "panda")}
    check_digits(
        RESULTS_MD,
        CLAIMS["arms_max_z"],
        z["ur5"]["tustin"],
        z["panda"]["tustin"],
        z["ur5"]["backward"],
        z["panda"]["backward"],
    )
    check_order(RESULTS_MD, CLAIMS["arms_cross"], arms["ur5"]["cross"], arms["panda"]["cross"])


# -- the pages and the claims cannot drift ------------------------------------------------------
#: (page, first heading, heading after the section or None for the page's end)
SECTIONS = (
    (RESULTS_MD, "## What comes out", None),
    (README, "## What it finds", "## Platforms"),
)

#: numbers in those sections that are not results of a run: (the page's text with ``{}`` for the
#: numbers, why it is not asserted here)
EXEMPT = (
    ("(PUMA {} consensus set, every joint {} → {} rad in {} s,", "the scenario (input)"),
    ("quintic, T_s = {} s, {} s; digital runs", "the scenario (input)"),
    ("`robotfmu.master`, FMI {}; the analog run", "the FMI version"),
    ("Q = diag(10⁴, {}), R = {} gives", "the paper's weights (input)"),
    ("(eq. {}; the printed eq. ({}) cannot", "equation numbers"),
    ("(eq. {});", "an equation number"),
    ("(eq. {}–{})", "equation numbers"),
    ("The (z + {}) of the", "the Nyquist point z = -1"),
    ("zero at z = −{} and leaves", "the Nyquist point z = -1"),
    ("alternating (z = −{}) voltage", "the Nyquist point z = -1"),
    ("With Kb = {} — the paper's", "the scenario (input)"),
    ("well within the paper's {} rad", "the paper's spec"),
    ("within {} s that does not show", "the horizon (input)"),
    ("(implemented loop, T_s = {} to {} ms)", "the design check's T_s grid"),
    ("The {}–{}× bandwidth rule", "the paper's rule"),
    ("`robotfmu run --robot ur5 --out out_ur5`, {} s;", "a wall time (bench number)"),
    (
        "`robotfmu run --robot panda --out out_panda`, {} s, both at load {} on this {}-core",
        "a wall time (bench number)",
    ),
    ("FMUs with {} and {} joints, FMI {}, default", "the arms' sizes, the FMI version"),
    ("joint by +{} rad in {} s from", "the scenario (input)"),
    ("since joint {}'s limits exclude {})", "a joint limit (input)"),
    ("DOP853 at rtol {}, same ZOH", "the reference's tolerance (input)"),
    ("Fig. {}, tracking error", "a figure number"),
    ("the PUMA {} moves {} → {} rad in {} s (quintic), T_s = {} s, {} s.", "the scenario (input)"),
    ("The (z + {}) of C(z) cancels", "the Nyquist point z = -1"),
    ("zero at z = −{}. Compensating", "the Nyquist point z = -1"),
    ("Fig. {}, motor voltages", "a figure number"),
    ("(`out/fig0{}_tracking_error_backward.png`, `out/fig0{}_motor", "file names"),
    ("the {}–{}× bandwidth band", "the paper's rule"),
)


def _claimed_spans(text: str) -> list[tuple[int, int]]:
    spans = []
    for template in list(CLAIMS.values()) + [t for t, _ in EXEMPT]:
        spans += [m.span() for m in re.finditer(claim_regex(template), text)]
    return spans


def test_every_number_of_the_result_sections_is_claimed():
    """Every number in the result sections (docs/results.md from "What comes out", README's
    "What it finds") is a claim this module asserts, a cell of one of its tables, or in
    :data:`EXEMPT` (inputs, equation numbers, wall times): a number added to those sections
    without a test fails here, as does a claim whose text the results page no longer has."""
    missing = []
    for doc, start, stop in SECTIONS:
        full = doc.read_text(encoding="utf-8")
        section = full[full.index(start) : full.index(stop) if stop else len(full)]
        lines = [
            line
            for line in section.splitlines()
            if not line.lstrip().startswith("|")  # the tables: asserted cell by cell
            and not line.lstrip().startswith("![")  # image links
        ]
        text = re.sub(r"\s+", " ", " ".join(lines))
        spans = _claimed_spans(text)
        for m in re.finditer(rf"(?<![\w.]){NUMBER}", text):
            if not any(a <= m.start() and m.end() <= b for a, b in spans):
                context = text[max(0, m.start() - 40) : m.end() + 20]
                missing.append(f"{doc.name}: {m.group()!r} in ...{context}...")
    assert not missing, "numbers without a claim:\n" + "\n".join(missing)
    pages = " ".join(doc_text(doc) for doc, _, _ in SECTIONS)
    stale = [t for t, _ in EXEMPT if not re.search(claim_regex(t), pages)]
    assert not stale, f"EXEMPT entries the pages no longer have: {stale}"
    for name, template in CLAIMS.items():
        found = re.search(claim_regex(template), doc_text(RESULTS_MD))
        assert found, f"claim {name}: not in docs/results.md"
