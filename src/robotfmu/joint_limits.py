"""A start outside the joint limits of the robot description: accepted (the models have no
joint stops), but never without a word -- :class:`JointLimitWarning` names the joint, the value
and the limits."""

from __future__ import annotations

import warnings

import numpy as np

from robotfmu.description import RobotDescription

__all__ = ["JointLimitWarning", "warn_outside_limits"]


class JointLimitWarning(UserWarning):
    """A joint position outside the description's limits [q_min, q_max]."""


def warn_outside_limits(robot: RobotDescription, q, what: str, stacklevel: int = 3) -> list[int]:
    """Warn (once per call) for the joints of ``q`` (n,) [rad] outside [q_min, q_max]; ``what``
    names the value ("q0", "plant.q_start"). Returns the 1-based joints outside."""
    q = np.asarray(q, dtype=float).reshape(-1)
    lo, hi = np.asarray(robot.q_min, dtype=float), np.asarray(robot.q_max, dtype=float)
    bad = [j for j in range(min(q.size, lo.size)) if not lo[j] <= q[j] <= hi[j]]
    if bad:
        items = ", ".join(f"joint {j + 1}: {q[j]:g} not in [{lo[j]:g}, {hi[j]:g}]" for j in bad)
        warnings.warn(
            f"{what} is outside the joint limits of {robot.name} ({items} rad): the model has "
            "no joint stops, so the run goes on, but the arm cannot start there",
            JointLimitWarning,
            stacklevel=stacklevel,
        )
    return [j + 1 for j in bad]
