"""``robotfmu import-urdf``: its parser (argparse only) and handler, which imports the URDF
importer (:mod:`robotfmu.importers.urdf`) when it runs."""

from __future__ import annotations

from pathlib import Path

from robotfmu.commands import COMMANDS

__all__ = ["add_parser"]


def _parse_fix(items: list[str]) -> dict[str, float]:
    from robotfmu.importers.urdf_tree import UrdfError

    out = {}
    for item in items or []:
        name, _, value = item.partition("=")
        try:
            out[name] = float(value) if value else 0.0
        except ValueError:
            raise UrdfError(
                f"--fix {item!r}: expected JOINT or JOINT=POSITION (a number)"
            ) from None
    return out


def _cmd_import(args) -> int:
    from robotfmu.description import RobotDescriptionError, from_dict
    from robotfmu.description_toml import dump_description
    from robotfmu.importers.urdf import UrdfError, import_urdf

    table, notes = import_urdf(
        args.urdf, args.motors, base=args.base, tip=args.tip, fix=_parse_fix(args.fix),
        name=args.name, gravity=tuple(args.gravity), fold_friction=not args.no_urdf_friction,
    )  # fmt: skip
    from robotfmu.cli_options import output_file

    out = output_file(args, ".toml", Path(f"{table['name']}.toml"))
    try:  # the result must load as an ordinary description
        robot = from_dict(table, origin=str(out))
    except RobotDescriptionError as exc:
        raise UrdfError(f"the converted description does not validate: {exc}") from None
    command = (
        f"robotfmu import-urdf {Path(args.urdf).name} --motors {Path(args.motors).name}"
        + (f" --base {args.base}" if args.base else "")
        + (f" --tip {args.tip}" if args.tip else "")
        + "".join(f" --fix {x}" for x in args.fix or [])
        + (f" --name {args.name}" if args.name else "")
        + (" --no-urdf-friction" if args.no_urdf_friction else "")
    )
    header = (
        f"{robot.title}.\nConverted by `{command}`.\n"
        "SI units; angles in degrees where the key ends in _deg, rpy in radians."
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(dump_description(table, header), encoding="utf-8")
    for note in notes:
        print(f"  {note}")
    print(f"wrote {out}: {robot.n} joints {list(robot.joint_names)}")
    return 0


def add_parser(subparsers) -> None:
    """Register ``import-urdf`` on the ``robotfmu`` command's subparsers."""
    p = subparsers.add_parser(
        "import-urdf",
        help=COMMANDS["import-urdf"].help,
        description="Convert the chain BASE -> TIP of a URDF into a robot description (general "
        "joint form): fixed joints merged, limits carried over, the drive and electrical data "
        "from MOTORS.toml ([drive], [electrical]; see robotfmu.importers.chain).",
    )
    p.add_argument("urdf", metavar="FILE.urdf", help="the URDF file")
    p.add_argument("--motors", required=True, metavar="MOTORS.toml", help="the motor table")
    from robotfmu.cli_options import add_output_file

    add_output_file(p, "ROBOT.toml", "<robot name>.toml")
    p.add_argument("--base", help="first link of the chain (default: the URDF's root link)")
    p.add_argument("--tip", help="last link of the chain (default: follow the moving branch)")
    p.add_argument(
        "--fix",
        action="append",
        metavar="JOINT[=POS]",
        help="freeze a joint at POS (default 0; rad or m) and merge it like a fixed joint "
        "(repeatable), e.g. gripper fingers",
    )
    p.add_argument("--name", help="the robot's name, which names the FMUs (default: the motor "
                   "table's, else the URDF's <robot name>)")  # fmt: skip
    p.add_argument(
        "--no-urdf-friction",
        action="store_true",
        help="leave the URDF's <dynamics damping friction> out of the motors' Bm and Tc "
        "(default: added, as damping/G^2 and friction/|G|, and printed)",
    )
    p.add_argument(
        "--gravity",
        type=float,
        nargs=3,
        default=[0.0, 0.0, -9.81],
        metavar=("GX", "GY", "GZ"),
        help="gravity in the base frame [m/s2] (0 0 -9.81)",
    )
    p.set_defaults(func=_cmd_import)
