"""``robotfmu export-ssp``."""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from robotfmu.cli_options import add_deprecated, add_output_file, output_file, refuse_foreign_file
from robotfmu.commands import COMMANDS


def _is_ssp(path: Path) -> bool:
    import zipfile

    try:
        with zipfile.ZipFile(path) as zf:
            return "SystemStructure.ssd" in zf.namelist()
    except (OSError, zipfile.BadZipFile):
        return False


def _parse_assignment(text: str) -> tuple[str, str, str]:
    lhs, eq, value = text.partition("=")
    comp, dot, var = lhs.strip().partition(".")
    if not eq or not dot or comp not in ("plant", "controller") or not var:
        raise ValueError(
            f"--set {text!r}: expected plant.<variable>=<value> or controller.<variable>=<value>"
        )
    return comp, var, value.strip()


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``export-ssp`` on the ``robotfmu`` command's subparsers."""
    p = subparsers.add_parser(
        "export-ssp",
        help=COMMANDS["export-ssp"].help,
        description="Write SystemStructure.ssd (plant and controller connected by name, the "
        "communication step), the FMUs under resources/ and the parameter values as .ssv files. "
        "Without --plant/--controller the FMUs of --robot are built first.",
    )
    p.add_argument("--robot", default="puma560", help="robot name or TOML path (default puma560)")
    p.add_argument(
        "--fmi-version",
        choices=("2", "3"),
        default="2",
        help="FMI version of the FMUs to build (default 2: what fmpy.ssp runs)",
    )
    p.add_argument("--plant", help="plant .fmu to use instead of building one")
    p.add_argument("--controller", help="controller .fmu to use instead of building one")
    add_output_file(p, "FILE.ssp", "dist/<robot>_fmi<version>.ssp; an existing file that is "
                    "not an SSP archive is never overwritten")  # fmt: skip
    p.add_argument("--stop-time", type=float, default=3.0, help="DefaultExperiment stop [s]")
    add_deprecated(p, "--t-end", "--stop-time", "stop_time", type=float)
    add_deprecated(p, "--ts", "--step-size", "step_size", type=float)
    p.add_argument(
        "--delay",
        type=int,
        choices=(0, 1),
        default=1,
        help="controller computation delay in samples written to its .ssv (default 1: every "
        "master computes the same run, see docs/using-the-fmus.md)",
    )
    p.add_argument(
        "--step-size", type=float, help="communication step [s] (default: the controller's Ts)"
    )
    p.add_argument(
        "--measured-velocity",
        action="store_true",
        help="connect plant.qd -> controller.qd and set velocity_source = 1",
    )
    p.add_argument(
        "--all-parameters",
        action="store_true",
        help="write every parameter to the .ssv (default: all but the robot's)",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="COMP.VAR=VALUE",
        help="a parameter value for the .ssv, e.g. controller.Kp=900 (repeatable)",
    )
    p.set_defaults(func=run)
    return p


def _robot_of(plant_fmu, robot_name: str):
    """The description of ``--robot`` if ``plant_fmu`` is its plant (model identifier), else
    None (then no joint limits are known)."""
    from robotfmu.builder.compile import model_identifier
    from robotfmu.description import load_robot
    from robotfmu.master import read_description

    try:
        robot = load_robot(robot_name)
        ident = read_description(plant_fmu).model_identifier
    except Exception:  # noqa: BLE001 -- export_ssp reports unreadable FMUs itself
        return None
    return robot if ident == model_identifier(robot.name, "plant") else None


def run(args: argparse.Namespace) -> int:
    from .export import export_ssp
    from .read import validate_ssp

    sets: dict[str, dict[str, str]] = {"plant": {}, "controller": {}}
    for text in args.set:
        comp, var, value = _parse_assignment(text)
        sets[comp][var] = value
    robot_name = Path(args.robot).stem
    out = output_file(args, ".ssp", Path(f"dist/{robot_name}_fmi{args.fmi_version}.ssp"))
    replaced = refuse_foreign_file(out, _is_ssp, "an SSP archive")  # before the build
    with tempfile.TemporaryDirectory(prefix="robotfmu_ssp_") as tmp:
        plant, controller = args.plant, args.controller
        if plant is None or controller is None:
            from robotfmu.builder import build_fmus

            which = [k for k, f in (("plant", plant), ("controller", controller)) if f is None]
            built = build_fmus(
                robot=args.robot, fmi_versions=[args.fmi_version], which=which, out_dir=tmp
            )
            by_kind = {k: p for p in built for k in ("plant", "controller") if f"_{k}_" in p.name}
            plant = plant or by_kind.get("plant")
            controller = controller or by_kind.get("controller")
            if plant is None or controller is None:
                raise RuntimeError("the controller FMU could not be built in this installation")
        path = export_ssp(
            out,
            plant,
            controller,
            robot=_robot_of(plant, args.robot),
            stop_time=args.stop_time,
            step_size=args.step_size,
            measured_velocity=args.measured_velocity,
            delay=args.delay,
            plant_parameters=sets["plant"],
            controller_parameters=sets["controller"],
            all_parameters=args.all_parameters,
        )
    problems = validate_ssp(path)
    if problems:
        raise RuntimeError(f"{path} does not validate:\n  " + "\n  ".join(problems))
    print(f"{path} (replaced the earlier archive)" if replaced else path)
    return 0
