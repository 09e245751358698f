"""Closed-loop bandwidth of the PD compensator around the double integrator (paper Fig. 6).

C(s) = Kd s + Kp (eq. 25) in unity feedback around G(s) = 1/s^2 (eq. 27):

    T(s) = (Kd s + Kp) / (s^2 + Kd s + Kp).

Two definitions of the bandwidth are offered:

- ``"-3dB"`` (default, what :func:`control.bandwidth` computes): the first frequency at which
  |T(jw)| has dropped 3.000 dB below its DC gain (|T| = 10^(-3/20)); 65.0 rad/s for the paper's
  gains (the paper reads 64.9 off its Bode plot);
- ``"half-power"``: |T(jw)| = 1/sqrt(2) (-3.0103 dB), solved with :func:`scipy.optimize.brentq`;
  65.09 rad/s for the paper's gains.
"""

from __future__ import annotations

import math

import control
import numpy as np
from scipy.optimize import brentq

from robotfmu.validators import positive

__all__ = ["BANDWIDTH_DEFINITIONS", "pd_compensator", "pd_closed_loop", "closed_loop_bandwidth"]

BANDWIDTH_DEFINITIONS = ("-3dB", "half-power")


def pd_compensator(kp: float, kd: float) -> tuple[np.ndarray, np.ndarray]:
    """C(s) = Kd s + Kp (eq. 25) as (numerator, denominator) coefficient arrays in s.

    It is improper, so python-control cannot hold it as a transfer function on its own."""
    kp = positive("Kp (proportional gain)", kp, "1/s^2")
    kd = positive("Kd (derivative gain)", kd, "1/s")
    return np.array([kd, kp]), np.array([1.0])


def pd_closed_loop(kp: float, kd: float) -> control.TransferFunction:
    """T(s) = C G / (1 + C G) with C(s) = Kd s + Kp (eq. 25), G(s) = 1/s^2 (eq. 27)."""
    num, _ = pd_compensator(kp, kd)
    return control.tf(num, [1.0, num[0], num[1]])


def closed_loop_bandwidth(kp: float, kd: float, definition: str = "-3dB") -> float:
    """Closed-loop bandwidth omega_b [rad/s] of T(s) (Fig. 6); see the module docstring for the
    two definitions."""
    t = pd_closed_loop(kp, kd)
    if definition == "-3dB":
        return float(control.bandwidth(t))
    if definition == "half-power":
        dc = float(np.abs(t(0.0)))

        def gap(w: float) -> float:
            return float(np.abs(t(1j * w))) - dc / math.sqrt(2.0)

        hi = 1.0
        while gap(hi) > 0.0:
            hi *= 2.0
            if hi > 1e12:
                raise ValueError("closed-loop magnitude never drops below 1/sqrt(2)")
        return float(brentq(gap, 0.0, hi, xtol=1e-12, rtol=1e-14))
    raise ValueError(
        f"bandwidth definition {definition!r} unknown: choose one of {BANDWIDTH_DEFINITIONS}"
    )
