"""The closed loop of the seed paper's Fig. 2 as two FMUs, in one place: which FMUs, how they
connect, which start values they get and which signals a run records. Used by the experiments
(:mod:`robotfmu.experiments.engine`), the study (:mod:`robotfmu.study`), the SSP export
(:mod:`robotfmu.ssp`) and the benchmarks alike.

- the FMUs: :data:`FMU_KINDS` of one robot, built into a folder if missing (:func:`ensure_fmus`,
  :func:`fmu_status`);
- the connections (:func:`robot_connections`): controller.V{j} -> plant.V{j},
  plant.q{j} (or the encoder's plant.q_enc{j}) -> controller.q{j}, and
  plant.qd{j} -> controller.qd{j} for the measured velocity;
- the start values: every number of the plant and of the controller's nominal model from the
  robot descriptions (:func:`plant_start_values`, :func:`controller_start_values`), so a run
  never depends on the start values the FMUs were built with;
- the recorded signals: :data:`SIGNALS` (result key -> variable family), :func:`record_names`,
  :func:`signal_arrays`;
- :func:`prepare`: the robot resolved once (plant, nominal model, reference, initial state) and
  everything above derived from it in one pass (a :class:`LoopSetup`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from robotfmu.control import REFERENCES, ControllerConfig, QuinticTrajectory
from robotfmu.description import RobotDescription
from robotfmu.joint_limits import warn_outside_limits

__all__ = [
    "FMU_KINDS",
    "SIGNALS",
    "METRIC_SIGNALS",
    "LoopSetup",
    "controller_setting_values",
    "controller_start_values",
    "ensure_fmus",
    "fmu_status",
    "known_names",
    "plant_start_values",
    "prepare",
    "record_names",
    "reference_inputs_unused",
    "robot_values",
    "robot_connections",
    "signal_arrays",
]

#: the loop's FMUs, by instance name (also the kinds robotfmu.builder builds)
FMU_KINDS = ("plant", "controller")

#: recordable signals: result key -> "instance.family" (one variable per joint, family{j})
SIGNALS: Mapping[str, str] = {
    "q": "plant.q",
    "qd": "plant.qd",
    "i": "plant.i",
    "tau": "plant.tau",
    "V": "controller.V",
    "e": "controller.e",
    "q_ref": "controller.q_ref",
    "qd_ref": "controller.qd_ref",
    "qdd_ref": "controller.qdd_ref",
}

#: the signals a study's run metrics read (tracking error, voltage, current)
METRIC_SIGNALS = ("e", "V", "i")


# -- the FMUs ------------------------------------------------------------------------------------
def fmu_status() -> tuple[bool, str]:
    """(True, "") if the master and the builder with a controller FMU are importable; else
    (False, the reason), so a run can fall back to :mod:`robotfmu.sampled`."""
    try:
        import robotfmu.master  # noqa: F401
        from robotfmu.builder.compile import known_specs
    except ImportError as exc:
        return False, f"FMU path not available ({exc})"
    specs = known_specs()
    missing = [k for k in FMU_KINDS if k not in specs]
    if missing:
        return False, f"FMU path not available: no sources for the {', '.join(missing)} FMU"
    return True, ""


#: ensure_fmus' verdicts on the FMU files it checked (None: reusable)
_CHECKED: dict[tuple, str | None] = {}


def ensure_fmus(
    robot: RobotDescription,
    fmu_dir: str | Path = "dist",
    fmi_version: str = "3.0",
    progress=None,
) -> tuple[Path, Path]:
    """Paths of the plant and controller FMUs of ``robot`` in ``fmu_dir``; builds the missing
    ones and rebuilds (with a warning) a stale one: an FMU is reused only if it was built from
    the same description and sources (its content key, :mod:`robotfmu.builder.build_info`).
    The builds run side by side in threads (the compilers are child processes);
    ``progress(fraction, detail)`` before them."""
    import warnings
    from concurrent.futures import ThreadPoolExecutor

    from robotfmu.builder.build_info import stale_reason
    from robotfmu.builder.compile import build_fmus, expected_key, fmu_filename, known_specs

    fmu_dir = Path(fmu_dir)
    paths = [fmu_dir / fmu_filename(robot.name, kind, fmi_version) for kind in FMU_KINDS]
    missing = []
    for i, (kind, path) in enumerate(zip(FMU_KINDS, paths, strict=True)):
        stale = None
        if path.is_file() and kind in known_specs():
            st = path.stat()
            memo = (str(path.resolve()), st.st_mtime_ns, st.st_size, kind, fmi_version, repr(robot))
            if memo not in _CHECKED:  # once per process and file version (sweeps: many runs)
                key = expected_key(known_specs()[kind], robot, fmi_version)
                _CHECKED[memo] = stale_reason(path, key)
            stale = _CHECKED.pop(memo) if _CHECKED[memo] else None
            if stale:
                warnings.warn(f"{path} is stale: {stale}; rebuilt", UserWarning, stacklevel=2)
        if stale or not path.is_file():
            missing.append(i)
    if not missing:
        return paths[0], paths[1]
    if progress is not None:
        progress(0.0, "building " + ", ".join(paths[i].name for i in missing))

    def build(i: int) -> Path:
        kind = FMU_KINDS[i]
        built = build_fmus(robot, fmi_versions=[fmi_version], which=[kind], out_dir=fmu_dir)
        if not built:
            raise RuntimeError(f"cannot build the {kind} FMU: its sources are missing")
        return built[0]

    with ThreadPoolExecutor(max_workers=len(missing)) as pool:
        for i, path in zip(missing, pool.map(build, missing), strict=True):
            paths[i] = path
    return paths[0], paths[1]


def known_names(path: str | Path) -> set[str]:
    """The variable names an FMU (file or unzipped folder) declares."""
    from robotfmu.master import read_description

    return set(read_description(path).variables)


# -- the connections -----------------------------------------------------------------------------
def robot_connections(
    n_joints: int, *, measured_velocity: bool = False, encoder: bool = False
) -> list[tuple[str, str]]:
    """The loop of Fig. 2 by variable name: controller.V{j} -> plant.V{j},
    plant.q{j} -> controller.q{j} (plant.q_enc{j}, the encoder's quantized position, with
    ``encoder``), and plant.qd{j} -> controller.qd{j} if the controller uses the measured
    velocity (``velocity_source = 1``) instead of its backward difference."""
    if n_joints < 1:
        raise ValueError(f"n_joints = {n_joints}: must be >= 1")
    position = "q_enc" if encoder else "q"
    out = []
    for j in range(1, n_joints + 1):
        out.append((f"controller.V{j}", f"plant.V{j}"))
        out.append((f"plant.{position}{j}", f"controller.q{j}"))
        if measured_velocity:
            out.append((f"plant.qd{j}", f"controller.qd{j}"))
    return out


# -- the start values ----------------------------------------------------------------------------
def robot_values(robot: RobotDescription) -> dict[str, float | bool]:
    """The robot-description parameters of either FMU (the plant's, or the controller's
    nominal model) as start values."""
    from robotfmu.builder.robot_params import robot_parameter_values

    return robot_parameter_values(robot)


def plant_start_values(
    plant: RobotDescription,
    q0: np.ndarray,
    qd0: np.ndarray,
    *,
    rtol: float = 1e-10,
    atol: float = 1e-12,
) -> dict[str, float | bool]:
    """Start values of the plant FMU: the robot description, the initial state, tolerances."""
    values = robot_values(plant)
    for j in range(plant.n):
        values[f"q_start{j + 1}"] = float(q0[j])
        values[f"qd_start{j + 1}"] = float(qd0[j])
    values["rtol"], values["atol"] = float(rtol), float(atol)
    return values


def controller_start_values(
    config: ControllerConfig, nominal: RobotDescription, ts: float
) -> dict[str, float | int | bool]:
    """Start values of the controller FMU for ``config`` (names of fmu_src/controller and
    fmu_src/controller/variables.py): nominal model, gains, T_s, method, delay, law, reference."""
    settings = controller_setting_values(config, nominal, ts)
    values: dict[str, float | int | bool] = dict(robot_values(nominal))
    values.update(settings)
    return values


def controller_setting_values(
    config: ControllerConfig, nominal: RobotDescription, ts: float
) -> dict[str, float | int | bool]:
    """The start values of :func:`controller_start_values` other than the nominal model's
    parameters (the external-reference inputs, gains, T_s, method, delay, law, reference): they
    depend on ``nominal`` only through its number of joints and, without a trajectory in
    ``config``, its start pose."""
    from robotfmu._fmu_src.controller.variables import ITEMS

    if not config.saturate:
        raise ValueError("the controller FMU always saturates at V_max: use saturate=True")
    traj = config.trajectory or QuinticTrajectory.for_robot(nominal)
    values: dict[str, float | int | bool] = reference_inputs_unused(nominal.n)
    values.update(
        {
            "Ts": float(ts),
            "Kp": float(config.kp),
            "Kd": float(config.kd),
            "method": ITEMS["method"].index(config.method),
            "prewarp_omega": float(config.prewarp_omega),
            "delay": int(config.delay),
            "law": ITEMS["law"].index(config.law),
            "velocity_source": ITEMS["velocity_source"].index(config.velocity),
            "reference_source": ITEMS["reference_source"].index(REFERENCES[0]),
            "pid_Kp": float(config.pid_kp),
            "pid_Ki": float(config.pid_ki),
            "pid_Kd": float(config.pid_kd),
        }
    )
    for j in range(nominal.n):
        values[f"ref_start{j + 1}"] = float(traj.start[j])
        values[f"ref_goal{j + 1}"] = float(traj.goal[j])
        values[f"ref_t0{j + 1}"] = float(traj.t_start[j])
        values[f"ref_duration{j + 1}"] = float(traj.duration[j])
    return values


def reference_inputs_unused(n: int) -> dict[str, float]:
    """Start values 0 for the controller's external-reference inputs ``q_ref_in{j}``,
    ``qd_ref_in{j}``, ``qdd_ref_in{j}``, which it reads only with ``reference_source =
    "external"``: given, they are no unconnected inputs to the master."""
    return {
        f"{fam}{j}": 0.0 for fam in ("q_ref_in", "qd_ref_in", "qdd_ref_in") for j in range(1, n + 1)
    }


# -- the recorded signals ------------------------------------------------------------------------
def record_names(n: int, keys: Sequence[str] = tuple(SIGNALS)) -> list[str]:
    """The variable names to record for the signals ``keys`` (of :data:`SIGNALS`), joint by
    joint within each signal."""
    return [f"{SIGNALS[key]}{j}" for key in keys for j in range(1, n + 1)]


def signal_arrays(result, n: int, keys: Sequence[str] = tuple(SIGNALS)) -> dict[str, np.ndarray]:
    """The recorded signals ``keys`` of a master's ``result`` as arrays (ticks x joints)."""
    return {
        key: np.column_stack(
            [np.asarray(result[f"{SIGNALS[key]}{j}"], dtype=float) for j in range(1, n + 1)]
        )
        for key in keys
    }


# -- the loop in one pass ------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class LoopSetup:
    """One closed-loop run's set-up: the plant and the controller's nominal model, the
    reference, the initial state, the connections and the start values of both FMUs."""

    plant: RobotDescription
    nominal: RobotDescription
    config: ControllerConfig
    trajectory: QuinticTrajectory
    ts: float
    q0: np.ndarray
    qd0: np.ndarray
    connections: list[tuple[str, str]]
    start_values: dict[str, dict[str, Any]]

    @property
    def voltage_limit(self) -> np.ndarray:
        """The limit a held voltage is clipped to: min(amplifier, controller's) per joint."""
        return np.minimum(self.plant.voltage_limit, self.nominal.voltage_limit)


def prepare(
    plant: RobotDescription,
    config: ControllerConfig,
    ts: float,
    *,
    q0: np.ndarray | None = None,
    qd0: np.ndarray | None = None,
    rtol: float = 1e-10,
    atol: float = 1e-12,
) -> LoopSetup:
    """The loop of ``plant`` under ``config`` at T_s = ``ts`` [s]: nominal model (the plant's
    own unless ``config.nominal``), reference (``config.trajectory`` or the paper's scenario),
    initial state (default: the reference at t = 0, at rest), connections (q, qd, V) and both
    FMUs' start values."""
    nominal = config.nominal if config.nominal is not None else plant
    traj = config.trajectory or QuinticTrajectory.for_robot(nominal)
    n = plant.n
    q0 = traj(0.0)[0] if q0 is None else np.asarray(q0, dtype=float)
    qd0 = np.zeros(n) if qd0 is None else np.asarray(qd0, dtype=float)
    warn_outside_limits(plant, q0, "the initial position q0 (plant q_start)")
    start = {
        "plant": plant_start_values(plant, q0, qd0, rtol=rtol, atol=atol),
        "controller": controller_start_values(config, nominal, ts),
    }
    conns = robot_connections(n, measured_velocity=True)
    return LoopSetup(plant, nominal, config, traj, float(ts), q0, qd0, conns, start)
