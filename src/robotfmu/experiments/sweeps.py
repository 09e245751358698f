"""Parameter sweeps on the fast sampled-data engine (:func:`robotfmu.sampled.simulate_batch`),
or, for the T_s sweep and the PID comparison, on the FMUs (``engine="fmu"``: each run a
co-simulation through :mod:`robotfmu.master`, which ticks each run at its own T_s; README's
numbers, printed from the batch, are held to those runs in tests/test_readme_claims.py):

- :func:`backemf_sweep` -- what decides whether the paper's result holds: max tracking error and
  peak voltage of each discretization against the motor's electrical damping, Kb scaled from 0
  (a torque-source drive, the paper's idealization) to the PUMA 560 value;
- :func:`ts_sweep` -- max tracking error against T_s from 1 to 20 ms per discretization, with
  the paper's 10 < omega_s/omega_b < 20 band marked (eq. 11, 23-24) and the design toolkit's
  verdict per method and T_s;
- :func:`pid_speed` -- the independent-joint PID baseline against feedback linearization on the
  same trajectory at rising speeds (durations 4, 2, 1, 0.5 s): the paper's claim that PID
  degrades as speed increases.

By default the functions use sampled.py; `robotfmu run` runs them on the FMUs (what the project
ships), and the paper's scenario cross-checks sampled.py against the co-simulation.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from robotfmu.analysis import ALTERNATING_FLOOR_V, disagrees, z_minus_one_mode
from robotfmu.control import METHODS, ControllerConfig, QuinticTrajectory
from robotfmu.description import RobotDescription
from robotfmu.experiments.results import (
    METHOD_STYLE,
    ExperimentOutput,
    footnote,
    method_labels,
)
from robotfmu.plotting import new_figure, save_figure
from robotfmu.sampled import simulate_batch
from robotfmu.validators import check_times

__all__ = ["backemf_sweep", "ts_sweep", "pid_speed", "ENGINE_NOTE", "SWEEP_BACKENDS"]

ENGINE_NOTE = "engine: sampled.py batched RK4 (numpy/scipy), not the FMUs"
ENGINE_NOTE_FMU = "engine: FMU co-simulation (robotfmu.master, FMI 3.0), one run at a time"
SWEEP_BACKENDS = ("sampled", "fmu")


def _runs(
    robot: RobotDescription | Sequence[RobotDescription],
    cfgs: Sequence[ControllerConfig],
    tss: float | Sequence[float],
    t_end: float,
    *,
    engine: str,
    fmu_dir: str | Path,
    max_step: float,
    progress=None,
):
    """The sweep's runs on ``engine``: "sampled" (one batched RK4 run, step <= ``max_step`` [s])
    or "fmu" (each run through robotfmu.master, FMUs from ``fmu_dir``, built if missing).
    ``robot``: one plant for every run, or one per run (the FMUs are those of the first: the
    plants differ only in parameters the FMUs take as start values, e.g. Kb)."""
    if engine not in SWEEP_BACKENDS:
        raise ValueError(f"engine = {engine!r}: choose one of {SWEEP_BACKENDS}")
    if engine == "sampled":
        runs = simulate_batch(robot, cfgs, tss, t_end, max_step=max_step, progress=progress)
        return runs, ENGINE_NOTE
    from robotfmu.experiments.engine import simulate_fmu

    tss = [float(tss)] * len(cfgs) if np.isscalar(tss) else list(tss)
    plants = [robot] * len(cfgs) if isinstance(robot, RobotDescription) else list(robot)
    out = []
    for i, (plant, cfg, ts) in enumerate(zip(plants, cfgs, tss, strict=True)):
        if progress is not None:
            progress(i / len(cfgs))
        out.append(simulate_fmu(plant, cfg, ts, t_end, fmu_dir=fmu_dir))
    return out, ENGINE_NOTE_FMU


def _config(method: str, **kw) -> ControllerConfig:
    return ControllerConfig(method=method, prewarp_omega=20.0, **kw)


def _write_csv(path: Path, header: Sequence[str], rows: Sequence[Sequence]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)
    return path


def backemf_sweep(
    out: str | Path,
    robot: RobotDescription,
    *,
    scales: Sequence[float] = (0.0, 0.1, 0.2, 0.35, 0.5, 0.75, 1.0),
    methods: Sequence[str] = METHODS,
    ts: float = 0.01,
    t_end: float = 3.0,
    progress=None,
    engine: str = "sampled",
    fmu_dir: str | Path = "dist",
) -> ExperimentOutput:
    """Max |e| (over joints) and peak |V| per method with Kb -> scale * Kb (plant and nominal
    model alike: the controller knows the motor). Figure ``backemf_sweep.png``, data
    ``backemf_sweep.csv``. ``progress(fraction)``: see :func:`robotfmu.sampled.simulate_batch`.
    ``engine``: "sampled" (one batched run) or "fmu" (:func:`_runs`)."""
    check_times(ts, t_end)
    out = Path(out)
    plants, cfgs, keys = [], [], []
    for s in scales:
        p = robot.replace(back_emf_constant=robot.back_emf_constant * float(s))
        for m in methods:
            plants.append(p)
            cfgs.append(_config(m))
            keys.append((float(s), m))
    results, engine_note = _runs(
        plants,
        cfgs,
        ts,
        t_end,
        engine=engine,
        fmu_dir=fmu_dir,
        max_step=min(ts, 0.005),
        progress=progress,
    )
    data = {}
    rows = []
    for (s, m), res in zip(keys, results, strict=True):
        met = res.metrics()
        err = float(np.max(met["max_error"]))
        vpk = float(np.max(met["peak_voltage"]))
        sat = float(np.max(met["saturation_time"]))
        data[(s, m)] = (err, vpk, sat)
        rows.append([s, m, err, vpk, sat])
    csv_path = _write_csv(
        out / "backemf_sweep.csv",
        ["kb_scale", "method", "max_error_rad", "peak_voltage_V", "saturation_time_s"],
        rows,
    )
    fig, (ax1, ax2) = _two_axes(
        f"Back-EMF sweep ($T_s$ = {ts:g} s): where the paper's result holds"
    )
    errs = {m: [data[(s, m)][0] for s in scales] for m in methods}
    vpks = {m: [data[(s, m)][1] for s in scales] for m in methods}
    for ax, curves in ((ax1, errs), (ax2, vpks)):
        labels = method_labels(curves)
        for m in methods:
            ax.plot(scales, curves[m], label=labels[m], **METHOD_STYLE.get(m, {}))
    ax1.set_yscale("log")
    ax1.axhline(0.008, color="r", ls=":", lw=1, label="0.008 rad (paper)")
    ax1.set_ylabel("max $|e|$ over joints [rad]")
    ax2.axhline(float(np.min(robot.voltage_limit)), color="r", ls=":", lw=1, label="$V_{max}$")
    ax2.set_ylabel("peak $|V|$ [V]")
    ax2.set_xlabel("$K_b$ / $K_b$(PUMA 560)  (0 = torque-source drive)")
    for ax in (ax1, ax2):
        ax.legend(fontsize=7)
    footnote(fig, engine_note + "; electrical constants assumed")
    fig_path = save_figure(fig, out / "backemf_sweep.png")
    notes = [f"back-EMF sweep: {engine_note}"]
    for m in methods:
        ok = [s for s in scales if data[(s, m)][0] < 0.008 and data[(s, m)][2] == 0]
        notes.append(
            f"back-EMF sweep, {m}: max |e| = "
            + ", ".join(f"{data[(s, m)][0]:.2g}" for s in scales)
            + f" rad at Kb scale {list(scales)}; within 0.008 rad without saturation for "
            f"scales {ok}"
        )
    return ExperimentOutput("backemf_sweep", [], [fig_path], notes, [csv_path])


def _two_axes(title: str):
    fig, ax1 = new_figure(title, "")
    fig.set_size_inches(7.0, 6.5)
    ax1.remove()
    ax1 = fig.add_subplot(2, 1, 1)
    ax2 = fig.add_subplot(2, 1, 2, sharex=ax1)
    ax1.set_title(title)
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.3)
    return fig, (ax1, ax2)


def ts_sweep(
    out: str | Path,
    robot: RobotDescription,
    *,
    ts_ms: Sequence[int] = (1, 2, 3, 4, 5, 6, 8, 10, 12, 15, 20),
    methods: Sequence[str] = METHODS,
    t_end: float = 3.0,
    kp: float = 1000.0,
    kd: float = math.sqrt(2000.0),
    progress=None,
    engine: str = "sampled",
    fmu_dir: str | Path = "dist",
) -> ExperimentOutput:
    """Max |e| per method for T_s = ``ts_ms`` milliseconds (t_end must be a multiple of each),
    with the sampling-rule band of the design toolkit shaded; the verdict per method and T_s
    from the design toolkit (:meth:`robotfmu.design.discrete_loops.SampledDataCheck.verdict`) beside
    the measured growth of the alternating (z = -1) voltage component
    (:func:`robotfmu.analysis.z_minus_one_mode`, NaN below its floor or when saturated).
    ``progress(fraction)``: see :func:`robotfmu.sampled.simulate_batch`. ``engine``: "sampled"
    (one batched run) or "fmu" (:func:`_runs`).
    ``ts_sweep.png``/``.csv``."""
    from robotfmu.design import closed_loop_bandwidth, sampled_data_check, sampling_period_range

    check_times(t_end=t_end)
    out = Path(out)
    wb = closed_loop_bandwidth(kp, kd)
    lo, hi = sampling_period_range(wb)
    cfgs, tss, keys = [], [], []
    for t_ms in ts_ms:
        for m in methods:
            ts = t_ms * 1e-3
            if m == "prewarp" and 20.0 * ts >= np.pi:
                continue
            cfgs.append(_config(m, kp=kp, kd=kd))
            tss.append(ts)
            keys.append((int(t_ms), m))
    # the verdict per method and T_s: the design toolkit's (the same as `robotfmu design`)
    grid = np.array(sorted({t * 1e-3 for t in ts_ms}))
    design = sampled_data_check(robot, kp, kd, float(grid[0]), tuple(methods), ts_grid=grid)
    results, engine_note = _runs(
        robot, cfgs, tss, t_end, engine=engine, fmu_dir=fmu_dir, max_step=0.005, progress=progress
    )
    data, rows, growth, peaks, measured = {}, [], {}, {}, {}
    for (t_ms, m), res in zip(keys, results, strict=True):
        met = res.metrics()
        err = float(np.max(met["max_error"]))
        sat = float(np.max(met["saturation_time"]))
        data[(t_ms, m)] = (err, sat)
        alt = z_minus_one_mode(res.V, res.ts, v_max=res.voltage_limit)
        rho, end_amp = alt.growth, alt.end_amplitude  # NaN: too short, below floor, saturated
        verdict = design.verdict(m, t_ms * 1e-3)
        growth[(t_ms, m)] = (rho, end_amp, verdict, design.max_abs_z(m, t_ms * 1e-3))
        peaks[(t_ms, m)] = (alt.peak, alt.windows)
        measured[(t_ms, m)] = alt.verdict
        rows.append(
            [
                t_ms * 1e-3,
                m,
                err,
                float(np.max(met["peak_voltage"])),
                sat,
                verdict,
                growth[(t_ms, m)][3],
                rho,
                end_amp,
                alt.peak,
                alt.windows,
            ]
        )
    csv_path = _write_csv(
        out / "ts_sweep.csv",
        [
            "ts_s",
            "method",
            "max_error_rad",
            "peak_voltage_V",
            "saturation_time_s",
            "verdict",
            "max_abs_z",
            "alternating_growth_per_tick",
            "alternating_amplitude_end_V",
            "alternating_peak_V",
            "alternating_windows_used",
        ],
        rows,
    )
    fig, ax = new_figure(
        rf"Max tracking error vs $T_s$ ($\omega_b$ = {wb:.1f} rad/s)",
        "max $|e|$ over joints [rad]",
        "$T_s$ [ms]",
    )
    ax.axvspan(1e3 * lo, 1e3 * hi, color="g", alpha=0.12, label=r"$10 < \omega_s/\omega_b < 20$")
    ax.axhline(0.008, color="r", ls=":", lw=1, label="0.008 rad (paper)")
    curves = {m: [data[(int(t), m)][0] for t in ts_ms if (int(t), m) in data] for m in methods}
    labels = method_labels(curves)
    for m in methods:
        xs = [t for t in ts_ms if (int(t), m) in data]
        verdicts = {growth[(int(t), m)][2] for t in xs}
        said = verdicts.pop() if len(verdicts) == 1 else "see notes"
        ax.semilogy(xs, curves[m], label=f"{labels[m]}; {said}", **METHOD_STYLE.get(m, {}))
    ax.legend(fontsize=7, loc="upper left")
    footnote(
        fig,
        f"{engine_note}; stable/unstable: the design toolkit's implemented loop (every joint "
        "and pose), as in `robotfmu design`",
    )
    fig_path = save_figure(fig, out / "ts_sweep.png")
    notes = [f"T_s sweep: {engine_note}; band T_s in [{lo:.5f}, {hi:.5f}] s"]
    disagree = []
    for m in methods:
        xs = [int(t) for t in ts_ms if (int(t), m) in data]
        ok = [t for t in xs if data[(t, m)][0] < 0.008 and data[(t, m)][1] == 0]
        by_verdict: dict[str, list[int]] = {}
        for t in xs:
            by_verdict.setdefault(growth[(t, m)][2], []).append(t)
        said = [t for t in xs if math.isfinite(growth[(t, m)][0])]
        disagree += [f"{m} {t} ms" for t in said if disagrees(measured[(t, m)], growth[(t, m)][2])]
        notes.append(
            f"T_s sweep, {m}: "
            + "; ".join(f"{v} at T_s [ms] = {ts_list}" for v, ts_list in by_verdict.items())
            + " (max |z| "
            + ", ".join(f"{t} ms {growth[(t, m)][3]:.4f}" for t in xs)
            + f"); within 0.008 rad without saturation over {t_end:g} s at T_s [ms] = {ok}; "
            "alternating (z = -1) voltage component, growth per tick: "
            + (", ".join(f"{t} ms {growth[(t, m)][0]:.4f}" for t in said) or "none measured")
            + (
                f" (nothing to say at {[t for t in xs if t not in said]} ms: below the floor or "
                "saturated)"
                if len(said) < len(xs)
                else ""
            )
        )
    stable = [k for k in peaks if growth[k][2] == "stable" and math.isfinite(peaks[k][0])]
    trace = (
        f"; in the runs the verdict calls stable it peaks at "
        f"{1e3 * max(peaks[k][0] for k in stable):.2g} mV, in at most "
        f"{max(peaks[k][1] for k in stable)} 10-tick window(s) at or above the floor"
        if stable
        else ""
    )
    notes.append(
        f"T_s sweep: the growth estimate is a measurement on the run: it says nothing where the "
        f"alternating component stays below {1e3 * ALTERNATING_FLOOR_V:g} mV (there it is the "
        "trace the reference's jerk steps leave in the fourth difference, not a mode"
        f"{trace}) or the voltages saturate (which caps the mode); where it says something it "
        + (
            "agrees with the verdict (> 1 exactly where unstable)"
            if not disagree
            else f"DISAGREES with the verdict at {disagree}"
        )
    )
    return ExperimentOutput("ts_sweep", [], [fig_path], notes, [csv_path])


def pid_speed(
    out: str | Path,
    robot: RobotDescription,
    *,
    durations: Sequence[float] = (4.0, 2.0, 1.0, 0.5),
    ts: float = 0.01,
    hold: float = 1.0,
    method: str = "backward",
    pid: ControllerConfig | None = None,
    progress=None,
    engine: str = "sampled",
    fmu_dir: str | Path = "dist",
) -> ExperimentOutput:
    """PID baseline vs feedback linearization (``method``) on the move of every joint by +1 rad
    from the start pose (0 -> 1 rad on the PUMA 560) in each duration [s];
    every run lasts max(durations) + ``hold``. ``pid_speed.png``/``.csv`` (with each joint's
    peak |qd|). ``engine``: "sampled" (one batched run) or "fmu" (:func:`_runs`)."""
    check_times(ts)
    out = Path(out)
    t_end = round((max(durations) + hold) / ts) * ts
    pid = pid or ControllerConfig(law="pid")
    cfgs, keys = [], []
    for dur in durations:
        traj = QuinticTrajectory.for_robot(robot, duration_s=float(dur))
        cfgs.append(_config(method, trajectory=traj))
        keys.append((float(dur), "feedback linearization"))
        cfgs.append(pid.replace(trajectory=traj))
        keys.append((float(dur), "PID baseline"))
    results, engine_note = _runs(
        robot,
        cfgs,
        ts,
        t_end,
        engine=engine,
        fmu_dir=fmu_dir,
        max_step=min(ts, 0.005),
        progress=progress,
    )
    data, rows = {}, []
    for (dur, law), res in zip(keys, results, strict=True):
        met = res.metrics()
        err = float(np.max(met["max_error"]))
        sat = float(np.max(met["saturation_time"]))
        data[(dur, law)] = (err, sat)
        qd_peak = np.max(np.abs(res.qd), axis=0)
        rows.append([dur, law, err, float(np.max(met["peak_voltage"])), sat, *qd_peak])
    csv_path = _write_csv(
        out / "pid_speed.csv",
        ["duration_s", "law", "max_error_rad", "peak_voltage_V", "saturation_time_s"]
        + [f"peak_velocity_j{j + 1}_rad_s" for j in range(robot.n)],
        rows,
    )
    fig, ax = new_figure(
        f"PID baseline vs feedback linearization ($T_s$ = {ts:g} s)",
        "max $|e|$ over joints [rad]",
        "trajectory duration [s] (every joint +1 rad)",
    )
    from matplotlib.ticker import FixedLocator, NullFormatter, NullLocator

    for law, style in (("feedback linearization", "o-"), ("PID baseline", "s--")):
        ax.loglog(durations, [data[(float(d), law)][0] for d in durations], style, label=law)
    ax.invert_xaxis()
    ax.xaxis.set_major_locator(FixedLocator(sorted(durations)))
    ax.xaxis.set_minor_locator(NullLocator())
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xticklabels([f"{d:g}" for d in sorted(durations)])
    ax.legend(fontsize=7)
    footnote(
        fig,
        f"{engine_note}; PID gains Kp={pid.pid_kp:g}, Ki={pid.pid_ki:g}, "
        f"Kd={pid.pid_kd:g} (link side)",
    )
    fig_path = save_figure(fig, out / "pid_speed.png")
    notes = [f"PID speed sweep: {engine_note}"]
    for law in ("feedback linearization", "PID baseline"):
        notes.append(
            f"PID speed sweep, {law}: max |e| = "
            + ", ".join(f"{data[(float(d), law)][0]:.3g} rad ({d:g} s)" for d in durations)
        )
    return ExperimentOutput("pid_speed", [], [fig_path], notes, [csv_path])
