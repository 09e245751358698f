"""Variable table of the clocked test model (tests/fmu_models/clocked/clocked_model.c)."""

from __future__ import annotations

from pathlib import Path

from robotfmu.builder.kinds import FmuKind
from robotfmu.builder.variables import Variable, check_table, time_variable

HERE = Path(__file__).resolve().parent


def clocked_table(robot) -> list[Variable]:
    del robot
    return check_table(
        [
            time_variable(),
            Variable(
                "sample",
                type="Clock",
                causality="input",
                variability="discrete",
                interval_parameter="T_s",
                description="sample clock",
            ),
            Variable(
                "u",
                causality="input",
                variability="discrete",
                start=0.0,
                clocked=True,
                description="clocked input",
            ),
            Variable(
                "y",
                causality="output",
                variability="discrete",
                clocked=True,
                depends_on=("u",),
                description="u + sum of u over past ticks",
            ),
            Variable(
                "ticks",
                causality="output",
                variability="discrete",
                depends_on=(),
                description="number of committed ticks",
            ),
            Variable(
                "t_last",
                causality="output",
                variability="discrete",
                depends_on=(),
                unit="s",
                description="time of the last committed tick",
            ),
            Variable(
                "x",
                causality="output",
                variability="continuous",
                depends_on=(),
                description="integral of the held input",
            ),
            Variable(
                "T_s",
                causality="parameter",
                variability="fixed",
                start=0.01,
                min=1e-6,
                unit="s",
                description="sample period",
            ),
            Variable("x_start", causality="parameter", variability="fixed", start=0.0),
            Variable(
                "x_stop",
                causality="parameter",
                variability="fixed",
                start=1e300,
                description="a step ending with x >= x_stop asks to end the simulation",
            ),
            Variable(
                "y_stop",
                causality="parameter",
                variability="fixed",
                start=1e300,
                description="a committed tick with y >= y_stop asks to end the simulation",
            ),
        ]
    )


SPEC = FmuKind(
    kind="clocked",
    model_dir=HERE,
    table=clocked_table,
    shared_dirs=("fmi",),
    description="clocked test model",
    step_size=0.01,
    stop_time=1.0,
)
