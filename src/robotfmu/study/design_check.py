"""The design check beside a study's measured z = -1 verdicts.

Each run's loop, as `robotfmu design` sees it (the controller's model exact, no payload, the
run's method, T_s, gains, velocity source and Kb scale): its eigenvalue verdict
(:meth:`robotfmu.design.discrete_loops.SampledDataCheck.verdict`), once per distinct loop, and
where a run's measured verdict (:func:`robotfmu.analysis.z_minus_one_mode`) contradicts it
(:func:`robotfmu.analysis.disagrees`) a note for ``summary.md`` that says so and why, instead
of a red cell that nothing explains.
"""

from __future__ import annotations

from collections import Counter
from typing import Any

from robotfmu.analysis import ALTERNATING_FLOOR_V, ALTERNATING_MIN_WINDOWS, disagrees

from .factors import is_raw
from .runs import run_point
from .spec import StudySpec

__all__ = ["design_key", "design_verdicts", "disagreement_notes"]

#: the run values the design check's loop depends on
_KEYS = ("method", "ts", "kp", "kd", "velocity", "prewarp_omega", "kb_scale")


def design_key(spec: StudySpec, run: int) -> tuple | None:
    """The values of ``_KEYS`` of run ``run``; None where the design check does not model the
    run's loop (a loop delay, another control law, an FMU parameter set by name)."""
    v = run_point(spec, run).values
    if v["delay"] != 0 or v["law"] != "fl" or any(is_raw(k) for k in v):
        return None
    return tuple(v[k] for k in _KEYS)


def design_verdicts(spec: StudySpec, keys: set[tuple]) -> dict[tuple, tuple[str, float]]:
    """(verdict, max |z|) of the design check for each loop key (:func:`design_key`)."""
    from robotfmu.design.discrete_loops import sampled_data_check

    out: dict[tuple, tuple[str, float]] = {}
    for key in sorted(keys, key=repr):
        method, ts, kp, kd, velocity, prewarp, kb = key
        robot = spec.robot
        if kb != 1.0:
            robot = robot.replace(back_emf_constant=robot.back_emf_constant * kb)
        try:
            chk = sampled_data_check(robot, kp, kd, ts, (method,), prewarp, velocity, ts_grid=[ts])
        except (RuntimeError, ValueError):  # no inertia samples, an inadmissible method
            continue
        out[key] = (chk.verdict(method, ts), chk.max_abs_z(method, ts))
    return out


def disagreement_notes(spec: StudySpec, rows: list[dict[str, Any]]) -> list[str]:
    """One line per variant whose measured z = -1 verdicts contradict the design check for the
    same loop (``rows``: the status-ok rows of the table); empty where they agree."""
    keyed = [(r, design_key(spec, int(r["run"]))) for r in rows]
    design = design_verdicts(spec, {k for _, k in keyed if k is not None})
    notes = []
    for v in spec.variants:
        mine = [(r, design[k]) for r, k in keyed if r["variant"] == v.name and k in design]
        bad = [(r, d) for r, d in mine if disagrees(r["verdict"], d[0])]
        if not bad:
            continue
        said = Counter((r["verdict"], d) for r, d in bad)
        parts = [
            f"{n} run(s) measured {m} where the design check finds the loop {d[0]} "
            f"(max |z| = {d[1]:.4g})"
            for (m, d), n in sorted(said.items(), key=repr)
        ]
        notes.append(
            f"- {v.name}: {'; '.join(parts)}. The design check is the loop with the "
            "controller's model exact and no payload (`robotfmu design`); the runs differ from "
            "it by their factors (model error, payload, friction, encoder, limits), and the "
            "growth is measured on the run's voltages (at least "
            f"{ALTERNATING_MIN_WINDOWS} unsaturated 10-tick windows above the "
            f"{1e3 * ALTERNATING_FLOOR_V:g} mV floor, the mode still above it at the end)."
        )
    return notes
