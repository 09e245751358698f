"""The plant + controller system as an SSP archive: :func:`export_ssp`."""

from __future__ import annotations

import math
import os
import re
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from robotfmu.closed_loop import robot_connections  # documented here (docs/using-the-fmus.md)
from robotfmu.master.value_names import named_value, read_value_names

from .archive import Component, _fmu_interface, _format_value, _parse_value, _Var, write_ssp


def _robot_parameter_names() -> re.Pattern:
    from robotfmu.builder.robot_params import ROBOT_FAMILIES, ROBOT_SCALARS

    fams = "|".join(re.escape(f) for f in ROBOT_FAMILIES)
    scalars = "|".join(ROBOT_SCALARS)
    return re.compile(rf"(?:(?:{fams})\d+|{scalars})")


def _default_parameters(interface: Mapping[str, _Var], all_parameters: bool) -> dict[str, Any]:
    """The FMU's own start values of its parameters: every parameter if ``all_parameters``,
    else those that are not robot-description parameters (initial state, tolerances, gains,
    T_s, reference, ...; the robot's values stay in the FMU's modelDescription)."""
    robot = _robot_parameter_names()
    out: dict[str, Any] = {}
    for v in interface.values():
        if v.causality != "parameter" or v.start is None or v.variability == "constant":
            continue
        if not all_parameters and robot.fullmatch(v.name):
            continue
        out[v.name] = _parse_value(v.type, v.start)
    return out


def _check_steps(
    cparams: Mapping[str, Any], ctrl_if: Mapping[str, _Var], step_size: float, stop_time: float
) -> None:
    """The communication step divides the controller's Ts (else it samples stale measurements)
    and the stop time (else masters disagree on the last step); ValueError otherwise."""
    if not (isinstance(step_size, int | float) and math.isfinite(step_size) and step_size > 0):
        return  # write_ssp reports it
    ts_start = ctrl_if["Ts"].start if "Ts" in ctrl_if else None
    if "Ts" in cparams or ts_start is not None:
        ts = float(_format_value("Real", cparams.get("Ts", ts_start), "controller.Ts"))
        if ts <= 0:
            raise ValueError(f"controller.Ts = {ts!r} s: must be > 0")
        if isinstance(stop_time, int | float) and math.isfinite(stop_time) and 0 < stop_time < ts:
            raise ValueError(
                f"controller.Ts = {ts!r} s is longer than the run (stop_time = {stop_time!r} s): "
                "the controller would tick only once, at t = 0, and the arm never move"
            )
        m = round(ts / step_size)
        if m < 1 or abs(m * step_size - ts) > 1e-9 * ts:
            raise ValueError(
                f"step_size = {step_size!r} s does not divide the controller's sample period "
                f"Ts = {ts!r} s: the controller would sample on stale measurements; give "
                "step_size = Ts / m (m = 1, 2, ...)"
            )
    if isinstance(stop_time, int | float) and math.isfinite(stop_time) and stop_time > 0:
        m = round(stop_time / step_size)
        if m < 1 or abs(m * step_size - stop_time) > 1e-9 * max(1.0, stop_time):
            raise ValueError(
                f"stop_time = {stop_time!r} s is not an integer multiple of step_size = "
                f"{step_size!r} s: give stop_time = m * step_size"
            )


def export_ssp(
    path: str | os.PathLike,
    plant_fmu: str | os.PathLike,
    controller_fmu: str | os.PathLike,
    *,
    stop_time: float = 3.0,
    step_size: float | None = None,
    measured_velocity: bool = False,
    delay: int | None = 1,
    plant_parameters: Mapping[str, Any] | None = None,
    controller_parameters: Mapping[str, Any] | None = None,
    all_parameters: bool = False,
    system_name: str = "robot",
    robot=None,
) -> Path:
    """Write the plant + controller system (the seed paper's Fig. 2) as an SSP 1.0 archive.

    Connections: :func:`robot_connections` (qd too if ``measured_velocity``, which also sets
    the controller's ``velocity_source = 1``). ``delay``: the controller's computation delay
    written to its .ssv, 1 sample by default: then V(t_k) does not depend on q(t_k), so masters
    that exchange after every step (Jacobi: fmpy.ssp, ecos) and masters that feed q(t_k) to the
    controller before reading V(t_k) (the robotfmu master) compute the same run; with
    ``delay=0`` a Jacobi master reads V(t_k) before q(t_k) is set (see docs/using-the-fmus.md);
    None keeps the FMU's own start value. ``step_size`` [s]: the communication step,
    default the controller's sample period ``Ts`` (given ``controller_parameters["Ts"]`` or the
    FMU's start value); a different step makes the controller sample internally at its own
    Ts, which needs a step that divides Ts for every tick to see fresh measurements.
    The .ssv files hold the FMUs' start values of their non-robot parameters (all of them with
    ``all_parameters``), updated by ``plant_parameters`` / ``controller_parameters``.
    ``robot``: the plant FMU's robot description, for a warning when ``q_start`` lies outside
    its joint limits. A plant and a controller of different FMI versions give a warning
    (fmpy.ssp runs FMI 2.0 archives only); a controller ``Ts`` longer than the run an error.
    """
    plant_version, plant_if = _fmu_interface(plant_fmu)
    ctrl_version, ctrl_if = _fmu_interface(controller_fmu)
    if plant_version != ctrl_version:
        warnings.warn(
            f"the plant is FMI {plant_version} and the controller FMI {ctrl_version}: "
            "fmpy.ssp runs FMI 2.0 archives only (ecos runs mixed ones); give both FMUs of "
            "one version unless the importer needs the mix",
            UserWarning,
            stacklevel=2,
        )
    n = 0
    while f"V{n + 1}" in plant_if and f"q{n + 1}" in plant_if:
        n += 1
    if n == 0:
        raise ValueError(f"{plant_fmu}: no inputs V1.. / outputs q1..: not a robotfmu plant")
    for role, fmu, itf, inputs, outputs in (
        ("plant", plant_fmu, plant_if, "V", "q"),
        ("controller", controller_fmu, ctrl_if, "q", "V"),
    ):
        for prefix, causality in ((inputs, "input"), (outputs, "output")):
            v = itf.get(f"{prefix}1")
            if v is not None and v.causality != causality:
                raise ValueError(
                    f"{fmu} as the {role}: {prefix}1 has causality {v.causality!r}, not "
                    f"{causality!r} (plant and controller FMUs swapped?)"
                )
    for j in range(1, n + 1):
        for var in (f"V{j}", f"q{j}") + ((f"qd{j}",) if measured_velocity else ()):
            if var not in ctrl_if:
                raise ValueError(
                    f"{controller_fmu}: no variable {var!r}: not a controller for the "
                    f"{n}-joint plant {Path(plant_fmu).name}"
                )
    cparams = _default_parameters(ctrl_if, all_parameters)
    if measured_velocity:
        if "velocity_source" not in ctrl_if:
            raise ValueError(f"{controller_fmu}: no parameter 'velocity_source'")
        cparams["velocity_source"] = 1
    if delay is not None:
        if "delay" not in ctrl_if:
            raise ValueError(f"{controller_fmu}: no parameter 'delay'")
        cparams["delay"] = delay
    cparams.update(controller_parameters or {})
    pparams = _default_parameters(plant_if, all_parameters)
    pparams.update(plant_parameters or {})
    for role, fmu, params in (
        ("plant", plant_fmu, pparams),
        ("controller", controller_fmu, cparams),
    ):
        names = read_value_names(fmu)  # e.g. controller.method = "backward" -> 2
        for k, v in params.items():
            if isinstance(v, str) and k in names:
                params[k] = named_value(v, names[k], f"{role}.{k}")
    if robot is not None and robot.n == n:
        from robotfmu.joint_limits import warn_outside_limits

        q_start = [
            float(
                _format_value(
                    "Real",
                    pparams.get(f"q_start{j}", plant_if[f"q_start{j}"].start),
                    f"plant.q_start{j}",
                )
            )
            for j in range(1, n + 1)
            if f"q_start{j}" in plant_if
        ]
        if len(q_start) == n:
            warn_outside_limits(robot, q_start, "plant.q_start", stacklevel=3)
    if step_size is None:
        if "Ts" not in cparams and "Ts" in ctrl_if and ctrl_if["Ts"].start is not None:
            cparams["Ts"] = float(ctrl_if["Ts"].start)
        if "Ts" not in cparams:
            raise ValueError(f"{controller_fmu}: no parameter 'Ts': give step_size")
        step_size = float(_format_value("Real", cparams["Ts"], "controller.Ts"))
    _check_steps(cparams, ctrl_if, step_size, stop_time)
    outputs_plant = [
        v
        for v in plant_if.values()
        if v.causality == "output" and not re.fullmatch(r"q\d+", v.name)
    ]
    outputs_ctrl = [
        v for v in ctrl_if.values() if v.causality == "output" and not re.fullmatch(r"V\d+", v.name)
    ]
    comps = [
        Component("plant", plant_fmu, pparams, [v.name for v in outputs_plant]),
        Component("controller", controller_fmu, cparams, [v.name for v in outputs_ctrl]),
    ]
    return write_ssp(
        path,
        comps,
        robot_connections(n, measured_velocity=measured_velocity),
        step_size=step_size,
        stop_time=stop_time,
        system_name=system_name,
        description=f"{n}-joint robot: plant {Path(plant_fmu).name} in closed loop with "
        f"controller {Path(controller_fmu).name} (seed paper Fig. 2)",
    )


# --------------------------------------------------------------------------------------------
# reading back
# --------------------------------------------------------------------------------------------
