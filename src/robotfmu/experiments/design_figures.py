"""The design figures of the paper from the design toolkit (:mod:`robotfmu.design`): Fig. 6
(closed-loop Bode plot, bandwidth) and Fig. 13 (z-plane: idealized and implemented loops)."""

from __future__ import annotations

import warnings
from pathlib import Path

from robotfmu.description import RobotDescription
from robotfmu.experiments.results import ExperimentOutput

__all__ = ["design_figures"]


def design_figures(
    out: str | Path,
    robot: RobotDescription,
    *,
    ts: float = 0.01,
    method: str = "tustin",
    n_poses: int = 50,
) -> ExperimentOutput:
    """``fig06_bode.png`` and ``fig13_zplane.png``; notes: bandwidth, T_s band, the toolkit's
    pole moduli per method and its recommended discretization."""
    import matplotlib

    matplotlib.use("Agg")
    from robotfmu.design import design_report
    from robotfmu.design.plots import plot_bode, plot_zplane

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the cancellation warning is reported in the notes
        rep = design_report(robot, ts=ts, method=method, n_poses=n_poses)
    figs = [
        plot_bode(rep.kp, rep.kd, out / "fig06_bode.png"),
        plot_zplane(rep, out / "fig13_zplane.png"),
    ]
    lo, hi = rep.ts_range
    notes = [
        f"design: K = [{rep.kp:.6g}, {rep.kd:.4g}], bandwidth {rep.bandwidth:.1f} rad/s, "
        f"T_s band [{lo:.5f}, {hi:.5f}] s, chosen T_s = {rep.ts:g} s",
        "design: implemented-loop max |z| per method (worst joint): "
        + ", ".join(
            f"{m} {max(jc.max_abs_z[m] for jc in rep.sampled.joints):.4f}"
            for m in rep.sampled.methods
        )
        + f"; recommended: {rep.recommended}",
    ]
    notes += [f"design warning: {w}" for w in rep.warnings]
    return ExperimentOutput("design", [], figs, notes)
