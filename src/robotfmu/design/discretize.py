"""Discretization of the PD compensator C(s) = Kd s + Kp (eq. 25) into

    C(z) = (b0 z + b1) / (z + a1),   i.e.   u_k = b0 e_k + b1 e_{k-1} - a1 u_{k-1}

(first order and causal; the difference equation is what the controller FMU evaluates every
tick). python-control refuses to discretize an improper transfer function, so the substitutions
are done here by hand. Methods (T = T_s [s]):

- ``"tustin"``: s = (2/T)(z - 1)/(z + 1): b0 = Kp + 2Kd/T, b1 = Kp - 2Kd/T, a1 = 1;
  at T = 0.01: (9944.27 z - 7944.27)/(z + 1) (eq. 26);
- ``"prewarp"``: Tustin with prewarping at omega [rad/s] (Fig. 11, omega = 20 rad/s):
  s = c (z - 1)/(z + 1) with c = omega / tan(omega T / 2) (requires omega T < pi);
  b0 = Kp + c Kd, b1 = Kp - c Kd, a1 = 1;
- ``"backward"``: backward difference s = (z - 1)/(T z):
  C(z) = ((Kp + Kd/T) z - Kd/T)/z, i.e. b0 = Kp + Kd/T, b1 = -Kd/T, a1 = 0;
- ``"matched"``: matched pole-zero. The finite zero s = -Kp/Kd maps to z = exp(-(Kp/Kd) T); the
  pole at s = infinity (C is improper) is mapped to z = 0 (NOT to z = -1 as some texts do for
  zeros at infinity: a pole at z = -1 would cancel the ZOH plant's zero at z = -1 exactly like
  Tustin does). The gain k is matched at low frequency, C(z = 1) = C(s = 0) = Kp:
  C(z) = k (z - alpha)/z, k = Kp/(1 - alpha), alpha = exp(-(Kp/Kd) T);
  b0 = k, b1 = -k alpha, a1 = 0.

Both Tustin variants put a pole of C(z) at z = -1 (see :mod:`robotfmu.design.sampled` for why that
matters); backward difference and matched pole-zero put it at z = 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np

from robotfmu.design._checks import finite, positive

__all__ = [
    "METHODS",
    "DiscretePD",
    "pd_coefficients",
    "discretize_pd",
    "pd_difference_equation",
]

METHODS = ("tustin", "prewarp", "backward", "matched")


def pd_coefficients(
    kp: float, kd: float, ts: float, method: str, prewarp_omega: float | None = None
) -> tuple[float, float, float]:
    """Coefficients (b0, b1, a1) of C(z) = (b0 z + b1)/(z + a1) for C(s) = Kd s + Kp (eq. 25-26).

    kp [1/s^2], kd [1/s], ts = sampling period T_s [s], method one of :data:`METHODS`,
    prewarp_omega [rad/s] (required for ``"prewarp"``, ignored by the others). The controller
    evaluates u_k = b0 e_k + b1 e_{k-1} - a1 u_{k-1}.
    """
    kp = positive("Kp (proportional gain)", kp, "1/s^2")
    kd = positive("Kd (derivative gain)", kd, "1/s")
    ts = positive("T_s (sampling period)", ts, "s")
    if method not in METHODS:
        raise ValueError(f"discretization method {method!r} unknown: choose one of {METHODS}")
    if method == "tustin":
        c = 2.0 / ts
        return kp + c * kd, kp - c * kd, 1.0
    if method == "prewarp":
        if prewarp_omega is None:
            raise ValueError("method 'prewarp' needs prewarp_omega [rad/s] (the paper uses 20)")
        w = positive("prewarp_omega (prewarping frequency)", prewarp_omega, "rad/s")
        if w * ts >= math.pi:
            raise ValueError(
                f"prewarp_omega = {w} rad/s with T_s = {ts} s: omega*T_s = {w * ts:.4g} must be "
                f"below pi (prewarp below the Nyquist frequency {math.pi / ts:.4g} rad/s)"
            )
        c = w / math.tan(w * ts / 2.0)
        return kp + c * kd, kp - c * kd, 1.0
    if method == "backward":
        return kp + kd / ts, -kd / ts, 0.0
    alpha = math.exp(-(kp / kd) * ts)
    k = kp / (1.0 - alpha)
    return k, -k * alpha, 0.0


@dataclass(frozen=True)
class DiscretePD:
    """C(z) = (b0 z + b1)/(z + a1) with its python-control transfer function (dt = ts)."""

    method: str
    ts: float  # sampling period [s]
    b0: float
    b1: float
    a1: float
    prewarp_omega: float | None
    tf: control.TransferFunction

    @property
    def coefficients(self) -> tuple[float, float, float]:
        """(b0, b1, a1) of u_k = b0 e_k + b1 e_{k-1} - a1 u_{k-1}."""
        return self.b0, self.b1, self.a1

    @property
    def pole(self) -> float:
        """The pole of C(z): -a1 (z = -1 for both Tustin variants, 0 otherwise)."""
        return -self.a1

    def describe(self) -> str:
        """C(z) printed like eq. (26)."""
        sign = "-" if self.b1 < 0 else "+"
        den = "z" if self.a1 == 0 else f"(z {'+' if self.a1 > 0 else '-'} {abs(self.a1):.6g})"
        return f"({self.b0:.2f} z {sign} {abs(self.b1):.2f}) / {den}"


def discretize_pd(
    kp: float, kd: float, ts: float, method: str = "tustin", prewarp_omega: float | None = None
) -> DiscretePD:
    """C(z) of C(s) = Kd s + Kp (eq. 25-26) by ``method`` (see :func:`pd_coefficients`)."""
    if method == "prewarp" and prewarp_omega is None:
        prewarp_omega = 20.0  # paper, Fig. 11
    w = prewarp_omega if method == "prewarp" else None
    b0, b1, a1 = pd_coefficients(kp, kd, ts, method, w)
    tf = control.tf([b0, b1], [1.0, a1], ts)
    return DiscretePD(method=method, ts=float(ts), b0=b0, b1=b1, a1=a1, prewarp_omega=w, tf=tf)


def pd_difference_equation(
    coefficients: tuple[float, float, float],
    e: np.ndarray,
    e_prev: float = 0.0,
    u_prev: float = 0.0,
) -> np.ndarray:
    """Run u_k = b0 e_k + b1 e_{k-1} - a1 u_{k-1} over the error samples e (the controller FMU's
    recursion), starting from e_{-1} = e_prev, u_{-1} = u_prev."""
    b0, b1, a1 = (finite(n, c) for n, c in zip(("b0", "b1", "a1"), coefficients, strict=True))
    e = np.asarray(e, dtype=float).ravel()
    u = np.empty_like(e)
    for k, ek in enumerate(e):
        u_prev = b0 * ek + b1 * e_prev - a1 * u_prev
        e_prev = ek
        u[k] = u_prev
    return u
