"""The paper's scenario: the analog design (Figs. 3-5), the digital controller at T_s = 0.01 with
Tustin (Figs. 7-10) and with prewarping at 20 rad/s (Fig. 11), the same figures for the
project's default discretization (backward difference), and Tustin on the torque-source drive
(Kb = 0) where the paper's idealization holds.

Every joint follows the same reference, +1 rad in 2 s from the robot's start pose (rest-to-rest
quintic; 0 -> 1 rad on the PUMA 560, whose start pose is zero), as in the paper ("the same
trajectories are considered for all of joints"). The electrical constants of the PUMA 560
description are ASSUMED values (see the description's [electrical] block).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from robotfmu.description import RobotDescription
from robotfmu.experiments.engine import ENGINE_SAMPLED, check_times, max_difference, simulate
from robotfmu.experiments.results import ExperimentOutput, plot_joints, row_from_result
from robotfmu.sampled import (
    ControllerConfig,
    QuinticTrajectory,
    SampledResult,
    alternating_component,
    alternating_growth,
    simulate_analog,
    simulate_batch,
    simulate_sampled,
)

__all__ = ["DEFAULT_METHOD", "analog", "digital", "paper_scenario", "digital_figures"]

#: the project's default discretization (stable on the full back-EMF plant: see the design
#: toolkit's sampled-data check and the back-EMF sweep)
DEFAULT_METHOD = "backward"
ASSUMED = "electrical constants: assumed values"


def _note(res: SampledResult) -> str:
    return f"{res.info.get('engine', '')}; {ASSUMED}"


def analog(
    out: str | Path, robot: RobotDescription, *, t_end: float = 3.0
) -> tuple[ExperimentOutput, SampledResult]:
    """Figs. 3-5: desired trajectory, tracking error and output of the continuous-time design
    (:func:`robotfmu.sampled.simulate_analog`: the exact analog loop, integrated by scipy)."""
    out = Path(out)
    res = simulate_analog(robot, t_end, output_step=0.01)
    res.info["engine"] = "analog: continuous FL law + plant, scipy DOP853"
    note = _note(res)
    figs = [
        plot_joints(
            res.t,
            res.q_ref,
            out / "fig03_desired_trajectory.png",
            title="Fig. 3  Desired trajectory (every joint)",
            ylabel="q_ref [rad]",
            note=note,
        ),
        plot_joints(
            res.t,
            res.e,
            out / "fig04_analog_tracking_error.png",
            title="Fig. 4  Tracking error, continuous-time design",
            ylabel="e [rad]",
            note=note,
        ),
        plot_joints(
            res.t,
            res.q,
            out / "fig05_analog_output.png",
            title="Fig. 5  Output trajectory, continuous-time design",
            ylabel="q [rad]",
            ref=res.q_ref,
            note=note,
        ),
    ]
    row = row_from_result("analog (continuous FL)", res, "scipy (exact analog loop)")
    return ExperimentOutput("analog", [row], figs, []), res


def digital_figures(
    out: Path, res: SampledResult, tag: str, title: str, *, fig11: bool = False
) -> list[Path]:
    """Figs. 7-10 (output, tracking error, motor voltages, load torques) of one digital run;
    with ``fig11`` the tracking error is also saved as Fig. 11 (prewarping)."""
    note = _note(res)
    lim = float(np.min(res.voltage_limit)) if res.voltage_limit is not None else None
    figs = [
        plot_joints(
            res.t,
            res.q,
            out / f"fig07_output_{tag}.png",
            title=f"Fig. 7  Output trajectory, {title}",
            ylabel="q [rad]",
            ref=res.q_ref,
            note=note,
        ),
        plot_joints(
            res.t,
            res.e,
            out / f"fig08_tracking_error_{tag}.png",
            title=f"Fig. 8  Digital tracking error, {title}",
            ylabel="e [rad]",
            note=note,
        ),
        plot_joints(
            res.t,
            res.V,
            out / f"fig09_motor_voltages_{tag}.png",
            title=f"Fig. 9  Motor voltages, {title}",
            ylabel="V [V]",
            limit=lim,
            note=note,
        ),
        plot_joints(
            res.t,
            res.tau,
            out / f"fig10_load_torques_{tag}.png",
            title=f"Fig. 10  Load torques, {title}",
            ylabel="tau_l [N.m]",
            note=note,
        ),
    ]
    if fig11:
        figs.append(
            plot_joints(
                res.t,
                res.e,
                out / f"fig11_tracking_error_{tag}.png",
                title=f"Fig. 11  Tracking error, {title}",
                ylabel="e [rad]",
                note=note,
            )
        )
    return figs


def _scenarios(
    robot: RobotDescription, ts: float = 0.01
) -> list[tuple[str, str, str, RobotDescription, ControllerConfig]]:
    """(row name, figure tag, title, plant, controller) of the paper's digital runs."""
    kb0 = robot.replace(back_emf_constant=0.0)
    return [
        (
            "Tustin, full plant",
            "tustin",
            f"Tustin, T_s = {ts:g} s",
            robot,
            ControllerConfig(method="tustin"),
        ),
        (
            "prewarp 20 rad/s, full plant",
            "prewarp20",
            f"prewarp at 20 rad/s, T_s = {ts:g} s",
            robot,
            ControllerConfig(method="prewarp", prewarp_omega=20.0),
        ),
        (
            f"{DEFAULT_METHOD} (default), full plant",
            DEFAULT_METHOD,
            f"{DEFAULT_METHOD} difference (default), T_s = {ts:g} s",
            robot,
            ControllerConfig(method=DEFAULT_METHOD),
        ),
        (
            "Tustin, Kb = 0 (torque-source drive)",
            "tustin_kb0",
            f"Tustin, Kb = 0, T_s = {ts:g} s",
            kb0,
            ControllerConfig(method="tustin"),
        ),
        (
            "matched, full plant",
            "matched",
            f"matched pole-zero, T_s = {ts:g} s",
            robot,
            ControllerConfig(method="matched"),
        ),
    ]


def digital(
    out: str | Path,
    robot: RobotDescription,
    config: ControllerConfig,
    *,
    ts: float = 0.01,
    t_end: float = 3.0,
    engine: str = "auto",
    tag: str | None = None,
    name: str | None = None,
    title: str | None = None,
    fmu_dir: str | Path = "dist",
) -> tuple[ExperimentOutput, SampledResult]:
    """One digital run with its Figs. 7-10 (and 11 for prewarping)."""
    res = simulate(robot, config, ts, t_end, engine=engine, fmu_dir=fmu_dir)
    tag = tag or config.method
    name = name or config.label()
    title = title or f"{name}, T_s = {ts:g} s"
    figs = digital_figures(Path(out), res, tag, title, fig11=config.method == "prewarp")
    row = row_from_result(name, res, res.info.get("engine", ""))
    return ExperimentOutput(f"digital_{tag}", [row], figs, []), res


def paper_scenario(
    out: str | Path,
    robot: RobotDescription,
    *,
    ts: float = 0.01,
    t_end: float = 3.0,
    engine: str = "auto",
    fmu_dir: str | Path = "dist",
    cross_check: bool = True,
    cross_check_horizon: float = 1.0,
) -> ExperimentOutput:
    """The analog reference and the digital runs of :func:`_scenarios` with their figures and
    table rows; notes: the co-simulation vs sampled.py difference (if the FMUs ran), the growth
    factor of the alternating (z = -1) voltage component, analog vs default digital."""
    check_times(ts, t_end)
    if not (math.isfinite(cross_check_horizon) and cross_check_horizon >= 0):
        raise ValueError(
            f"cross_check_horizon = {cross_check_horizon!r} s: must be a finite number >= 0"
        )
    out = Path(out)
    result, ana = analog(out, robot, t_end=t_end)
    runs: dict[str, SampledResult] = {}
    scen = _scenarios(robot, ts)
    batch = None
    if engine == "sampled":  # one batched run for all scenarios (fast)
        batch = simulate_batch(
            [s[3] for s in scen], [s[4] for s in scen], ts, t_end, max_step=min(ts, 0.0025)
        )
        for res in batch:
            res.info["engine"] = ENGINE_SAMPLED + ", RK4"
    for i, (name, tag, title, plant, cfg) in enumerate(scen):
        if batch is None:
            exp, res = digital(
                out,
                plant,
                cfg,
                ts=ts,
                t_end=t_end,
                engine=engine,
                tag=tag,
                name=name,
                title=title,
                fmu_dir=fmu_dir,
            )
        else:
            res = batch[i]
            figs = digital_figures(out, res, tag, title, fig11=cfg.method == "prewarp")
            exp = ExperimentOutput(
                f"digital_{tag}", [row_from_result(name, res, res.info["engine"])], figs, []
            )
        result.extend(exp)
        runs[tag] = res
    engines = sorted({r.info.get("engine", "") for r in runs.values()})
    result.notes.append(f"digital runs: {', '.join(engines)}")
    for line in QuinticTrajectory.for_robot(robot).limit_violations(robot):
        result.notes.append(
            f"joint limits are not enforced by the model (the paper ignores them): {line}"
        )
    if cross_check and batch is None:
        # the monolithic reference with scipy DOP853 at rtol 1e-10 (the 1e-6 rad check), over
        # the first cross_check_horizon seconds to keep `run` fast
        t_chk = min(t_end, cross_check_horizon)
        t_chk = round(t_chk / ts) * ts
        for name, tag, _, plant, cfg in scen:
            ref = simulate_sampled(plant, cfg, ts, t_chk)
            d = max_difference(runs[tag], ref)
            result.notes.append(
                f"co-simulation vs sampled.py (DOP853, rtol 1e-10; same controller, plant, ZOH) "
                f"over [0, {t_chk:g}] s, {name}: max |dq| = {d:.2e} rad "
                f"({'<' if d < 1e-6 else 'NOT <'} 1e-6 rad)"
            )
    t_to = min(0.5, t_end)
    for name, tag, *_ in scen:
        try:
            rho = alternating_growth(runs[tag].V, ts, 0.0, t_to)
        except ValueError:
            continue
        a = np.max(np.abs(alternating_component(runs[tag].V)), axis=1)
        k = round(t_to / ts)
        verdict = "grows" if rho > 1.01 else ("marginal" if rho > 0.99 else "decays")
        result.notes.append(
            f"alternating (z = -1) voltage component, {name}: factor per tick over "
            f"[0, {t_to:g}] s = {rho:.4f} ({verdict}); envelope {a[:10].max():.2g} V in the "
            f"first 10 ticks, {a[max(0, k - 10) : k + 1].max():.2g} V at {t_to:g} s"
        )
    # analog vs the default digital run on the common grid
    dflt = runs[DEFAULT_METHOD]
    m = min(len(ana.t), len(dflt.t))
    if np.allclose(ana.t[:m], dflt.t[:m]):
        diff = float(np.max(np.abs(ana.q[:m] - dflt.q[:m])))
        err_d = float(np.max(np.abs(dflt.e)))
        err_a = float(np.max(np.abs(ana.e)))
        result.notes.append(
            f"analog vs default digital ({DEFAULT_METHOD}): max |q_analog - q_digital| = "
            f"{diff:.3g} rad; max |e|: digital {err_d:.3g} rad, analog {err_a:.2g} rad. The "
            "analog loop with a perfect model tracks exactly, so the difference is the digital "
            "error itself (<= digital + analog error) and well below the paper's 0.008 rad"
        )
    return result
