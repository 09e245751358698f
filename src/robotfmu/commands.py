"""The ``robotfmu`` subcommands: each one's name, the module whose ``add_parser`` registers it
and its one-line help (the same line in ``robotfmu --help`` and in that module's parser).

:mod:`robotfmu.cli` imports only the module of the command given on the command line; the
others are listed from this table, so ``robotfmu --help`` imports no command at all.
"""

from __future__ import annotations

from typing import NamedTuple

__all__ = ["COMMANDS", "Command"]


class Command(NamedTuple):
    module: str  # defines ``add_parser(subparsers)``, which registers this command
    help: str


#: in the order ``robotfmu --help`` lists them
COMMANDS: dict[str, Command] = {
    "design": Command(
        "robotfmu.design.cli",
        "derive the controller: LQR gains, bandwidth, T_s, C(z), stability checks",
    ),
    "build": Command(
        "robotfmu.builder.cli",
        "build the FMUs (FMI 2.0 / 3.0 Co-Simulation) into an output directory",
    ),
    "run": Command(
        "robotfmu.experiments.cli",
        "run the paper's experiments: figures + results table (the main job)",
    ),
    "experiment": Command("robotfmu.experiments.cli", "run one experiment"),
    "export-ssp": Command(
        "robotfmu.ssp.cli", "write the plant + controller system as an SSP 1.0 archive (.ssp)"
    ),
    "animate": Command(
        "robotfmu.animation_cli",
        "animate a result: the arm as a 3-D stick figure, actual and reference (GIF)",
    ),
    "import-urdf": Command(
        "robotfmu.importers.cli",
        "convert a URDF serial chain + a motor table into a robot description TOML",
    ),
    "info": Command(
        "robotfmu.fmu_info",
        "what an FMU is: FMI version, platforms, the build's robot and options, clocks, variables",
    ),
    "simulate": Command(
        "robotfmu.simulate_cli",
        "simulate an SSP archive or one FMU on the master (fmpy's option names)",
    ),
    "study": Command(
        "robotfmu.study.cli", "robustness study on the FMUs (grid / Monte-Carlo), run on Dask"
    ),
}
