"""Figures of the design (matplotlib, Agg backend): the closed-loop Bode plot (paper Fig. 6) and
the z-plane of the sampled loops (paper Fig. 13, plus the implemented loops the paper omits)."""

from __future__ import annotations

from pathlib import Path

import control
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from robotfmu.design.bandwidth import closed_loop_bandwidth, pd_closed_loop  # noqa: E402
from robotfmu.design.report import DesignReport  # noqa: E402

__all__ = ["plot_bode", "plot_zplane"]

_MARKERS = {"tustin": "x", "prewarp": "+", "backward": "o", "matched": "s"}


def plot_bode(kp: float, kd: float, path: str | Path) -> Path:
    """Bode plot of T(s) = (Kd s + Kp)/(s^2 + Kd s + Kp) (Fig. 6) with the -3 dB bandwidth
    marked; saved as PNG at ``path``."""
    t = pd_closed_loop(kp, kd)
    wb = closed_loop_bandwidth(kp, kd, "-3dB")
    omega = np.logspace(0, 3.5, 600)
    resp = control.frequency_response(t, omega)
    mag_db = 20 * np.log10(np.abs(np.asarray(resp.magnitude).ravel()))
    phase_deg = np.degrees(np.unwrap(np.asarray(resp.phase).ravel()))
    fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(7, 6))
    ax1.semilogx(omega, mag_db)
    ax1.axhline(-3.0, color="gray", ls=":", lw=1)
    ax1.axvline(wb, color="r", ls="--", lw=1, label=f"omega_b = {wb:.1f} rad/s (-3 dB)")
    ax1.set_ylabel("magnitude [dB]")
    ax1.set_title(f"Closed loop T(s) = ({kd:.4g} s + {kp:.4g}) / (s^2 + {kd:.4g} s + {kp:.4g})")
    ax1.legend(loc="lower left")
    ax1.grid(True, which="both", alpha=0.3)
    ax2.semilogx(omega, phase_deg)
    ax2.axvline(wb, color="r", ls="--", lw=1)
    ax2.set_ylabel("phase [deg]")
    ax2.set_xlabel("frequency [rad/s]")
    ax2.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _poles(ax, report: DesignReport, labels: bool = True) -> np.ndarray:
    """The idealized and implemented poles of ``report`` on ``ax``; returns the implemented."""
    loop = report.idealized[report.method]
    ax.plot(loop.poles.real, loop.poles.imag, "k*", ms=12,
            label=f"idealized ({report.method}), eq. (32)" if labels else None)  # fmt: skip
    for z in loop.cancelled:
        ax.plot(z.real, z.imag, "ko", mfc="none", ms=16,
                label=f"cancelled mode z = {z.real:g} (hidden)" if labels else None)  # fmt: skip
    every = []
    for m in report.sampled.methods:
        pts = np.concatenate([jc.worst_poles[m] for jc in report.sampled.joints])
        worst = max(jc.max_abs_z[m] for jc in report.sampled.joints)
        every.append(pts)
        ax.plot(pts.real, pts.imag, _MARKERS.get(m, "."), ms=7, mfc="none",
                label=f"implemented, {m}: max |z| = {worst:.3f}" if labels else None)  # fmt: skip
    return np.concatenate(every) if every else np.array([], dtype=complex)


def zoom_box(poles: np.ndarray, pad: float = 0.15) -> tuple[float, float, float, float] | None:
    """(x0, x1, y0, y1) around the complex poles of the upper half plane with 0.3 < Re z and
    Im z < 0.6 (where the four methods' poles pile up; the lower half mirrors them), padded by
    ``pad`` of the box's size; None if fewer than two poles lie there."""
    near = poles[(poles.real > 0.3) & (poles.imag > 1e-9) & (poles.imag < 0.6)]
    if near.size < 2:
        return None
    x0, x1 = float(near.real.min()), float(near.real.max())
    y0, y1 = float(near.imag.min()), float(near.imag.max())
    d = pad * max(x1 - x0, y1 - y0, 0.02)
    return x0 - d, x1 + d, y0 - d, y1 + d


def plot_zplane(report: DesignReport, path: str | Path) -> Path:
    """z-plane (Fig. 13): unit circle, poles of the idealized loop of the selected method (the
    cancelled mode marked), and the implemented loop's poles per method at each joint's worst
    D_jj (from :class:`robotfmu.design.report.DesignReport`), with an inset zooming on where
    the poles pile up (:func:`zoom_box`); saved as PNG at ``path``."""
    fig, ax = plt.subplots(figsize=(7, 7))
    th = np.linspace(0, 2 * np.pi, 400)
    ax.plot(np.cos(th), np.sin(th), "k-", lw=0.8, label="unit circle")
    poles = _poles(ax, report)
    ax.axhline(0, color="gray", lw=0.5)
    ax.axvline(0, color="gray", lw=0.5)
    ax.set_aspect("equal")
    ax.set_xlim(-1.25, 1.25)
    ax.set_ylim(-1.25, 1.25)
    ax.set_xlabel("Re z")
    ax.set_ylabel("Im z")
    ax.set_title(f"Closed-loop poles, T_s = {report.ts:g} s ({report.robot.name}, all joints)")
    ax.legend(loc="lower left", fontsize=8)
    ax.grid(True, alpha=0.3)
    box = zoom_box(poles)
    if box is not None:
        inset = ax.inset_axes([0.12, 0.64, 0.4, 0.3])
        inset.plot(np.cos(th), np.sin(th), "k-", lw=0.8)
        _poles(inset, report, labels=False)
        inset.set_xlim(box[0], box[1])
        inset.set_ylim(box[2], box[3])
        inset.tick_params(labelsize=7)
        inset.grid(True, alpha=0.3)
        inset.set_title("zoom (upper half; the lower mirrors it)", fontsize=8)
        ax.indicate_inset_zoom(inset, edgecolor="0.4")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
