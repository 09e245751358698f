"""The sampling-rate rule of the paper, eq. (11)-(12) and (23)-(24).

10 < omega_s / omega_b < 20 (eq. 11) and T_s = 2 pi / omega_s (eq. 12) give
T_s in (2 pi / (20 omega_b), 2 pi / (10 omega_b)); for omega_b = 65.0 rad/s that is
[0.00483, 0.00967] s (the paper prints 0.0048 to 0.0097 and then takes T_s = 0.01, just outside).
"""

from __future__ import annotations

import math

from robotfmu.validators import positive

__all__ = ["sampling_period_range", "sampling_ratio"]


def sampling_period_range(
    omega_b_rad_s: float, ratio_min: float = 10.0, ratio_max: float = 20.0
) -> tuple[float, float]:
    """(T_s min, T_s max) [s] from ratio_min < omega_s/omega_b < ratio_max (eq. 11, 12, 24)."""
    wb = positive("omega_b (closed-loop bandwidth)", omega_b_rad_s, "rad/s")
    lo = positive("ratio_min", ratio_min)
    hi = positive("ratio_max", ratio_max)
    if lo >= hi:
        raise ValueError(f"ratio_min = {lo} must be below ratio_max = {hi}")
    return 2.0 * math.pi / (hi * wb), 2.0 * math.pi / (lo * wb)


def sampling_ratio(omega_b_rad_s: float, ts_s: float) -> float:
    """omega_s / omega_b for a sampling period T_s [s] (eq. 11-12)."""
    wb = positive("omega_b (closed-loop bandwidth)", omega_b_rad_s, "rad/s")
    ts = positive("T_s (sampling period)", ts_s, "s")
    return 2.0 * math.pi / ts / wb
