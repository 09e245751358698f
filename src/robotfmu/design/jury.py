"""Jury stability criterion for discrete-time characteristic polynomials (paper eq. 31-32, [23]).

For P(z) = a_0 z^n + a_1 z^(n-1) + ... + a_n (a_0 > 0 after normalizing the sign) all roots lie
strictly inside the unit circle iff

1. P(1) > 0,
2. (-1)^n P(-1) > 0,
3. every row of the Jury table has |last| < |first|: starting from c = (a_0, ..., a_n), the next
   row is c'_k = c_0 c_k - c_m c_(m-k), k = 0..m-1 (m = current degree), and the condition is
   c'_0 = c_0^2 - c_m^2 > 0 at every stage (this is the Schur-Cohn-Jury reduction; conditions 1
   and 2 are the table's classic necessary checks, implied by 3 but reported for readability).

A condition that is zero within ``tol`` signals a root on the unit circle: P(1) = 0 (z = 1) or
P(-1) = 0 (z = -1) are deflated and the rest tested again, so a simple root at z = +-1 with the
other roots inside gives the verdict ``"marginal"``; a singular table that cannot be resolved that
way gives ``"singular"`` (not asymptotically stable; marginal or unstable).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["JuryResult", "jury_test", "verdict_from_poles"]


@dataclass(frozen=True)
class JuryResult:
    """Outcome of :func:`jury_test`."""

    coefficients: np.ndarray  # normalized (a_0 > 0), highest power first
    verdict: str  # "stable" | "marginal" | "unstable" | "singular"
    conditions: list[tuple[str, float]] = field(default_factory=list)  # (name, value > 0 is ok)
    table: list[np.ndarray] = field(default_factory=list)  # rows c of each stage
    unit_circle_roots: list[float] = field(default_factory=list)  # deflated roots at +-1

    @property
    def stable(self) -> bool:
        """True iff every root is strictly inside the unit circle."""
        return self.verdict == "stable"


def jury_test(coefficients, tol: float = 1e-9) -> JuryResult:
    """Jury test of the polynomial with ``coefficients`` (highest power first, like np.roots).

    ``tol`` is relative to the largest coefficient magnitude of each stage.
    """
    c = np.trim_zeros(np.asarray(coefficients, dtype=float).ravel(), "f")
    if c.size == 0:
        raise ValueError("jury_test: the zero polynomial has no roots to test")
    if not np.all(np.isfinite(c)):
        raise ValueError(f"jury_test: coefficients {c.tolist()} contain NaN or Inf")
    if c[0] < 0:
        c = -c
    conditions: list[tuple[str, float]] = []
    table: list[np.ndarray] = []
    on_circle: list[float] = []
    poly = c.copy()
    # deflate roots at z = +1 / -1 that make condition 1 or 2 vanish
    for _ in range(2 * max(0, c.size - 1)):
        n = poly.size - 1
        if n == 0:
            break
        scale = float(np.abs(poly).max())
        p1 = float(np.polyval(poly, 1.0))
        pm1 = float((-1) ** n * np.polyval(poly, -1.0))
        conditions.append((f"P(1) [deg {n}]", p1))
        conditions.append((f"(-1)^{n} P(-1) [deg {n}]", pm1))
        if abs(p1) <= tol * scale:
            on_circle.append(1.0)
            poly, _ = np.polydiv(poly, [1.0, -1.0])
            continue
        if abs(pm1) <= tol * scale:
            on_circle.append(-1.0)
            poly, _ = np.polydiv(poly, [1.0, 1.0])
            continue
        break
    verdict = "stable"
    row = poly / np.abs(poly).max()
    table.append(row.copy())
    if row.size > 1:
        n = row.size - 1
        p1 = float(np.polyval(row, 1.0))
        pm1 = float((-1) ** n * np.polyval(row, -1.0))
        if p1 < 0 or pm1 < 0:
            verdict = "unstable"
    while verdict == "stable" and row.size > 1:
        m = row.size - 1
        scale = float(np.abs(row).max()) ** 2
        first = row[0] ** 2 - row[m] ** 2
        conditions.append((f"|a_0| - |a_{m}| stage deg {m} (c0^2 - cm^2)", float(first)))
        if abs(first) <= tol * scale:
            verdict = "singular"
            break
        if first < 0:
            verdict = "unstable"
            break
        row = row[0] * row[:m] - row[m] * row[::-1][:m]
        row = row / np.abs(row).max()  # positive scaling: same conditions, no overflow
        table.append(row.copy())
    if verdict == "stable" and on_circle:
        repeated = len(on_circle) != len(set(on_circle))
        verdict = "unstable" if repeated else "marginal"
    return JuryResult(
        coefficients=c,
        verdict=verdict,
        conditions=conditions,
        table=table,
        unit_circle_roots=on_circle,
    )


def verdict_from_poles(poles, tol: float = 1e-9) -> str:
    """ "stable" if max |z| < 1 - tol, "unstable" if > 1 + tol, else "marginal"."""
    r = float(np.max(np.abs(np.asarray(poles)))) if np.size(poles) else 0.0
    if r < 1.0 - tol:
        return "stable"
    if r > 1.0 + tol:
        return "unstable"
    return "marginal"
