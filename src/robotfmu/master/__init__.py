"""Co-simulation master: FMI 2.0 / 3.0 Co-Simulation FMUs, ZOH exchange, clocked FMI 3 FMUs.

``CoSimulation`` (add_fmu / connect / connect_by_name / run / session) and the one-call
``cosimulate``; results as :class:`Result`. See :mod:`robotfmu.master.cosim` for the step
algorithm, :mod:`robotfmu.master.graph` for the evaluation order and algebraic-loop detection,
:mod:`robotfmu.master.schedule` for the exchange schemes and :mod:`robotfmu.master.session` for
many runs on the same loaded FMUs. :func:`read_description` is the one cached reader of an
FMU's model description (:mod:`robotfmu.master.fmu_description`).
"""

from .cosim import CoSimulation, CoSimulationWarning, cosimulate
from .fmu_description import ModelInfo, read_description
from .graph import (
    Action,
    AlgebraicLoopError,
    ConfigurationError,
    CoSimulationError,
    FMUInterface,
    build_schedule,
)
from .result import LogRecord, Result
from .session import Session

__all__ = [
    "Action",
    "AlgebraicLoopError",
    "ConfigurationError",
    "CoSimulation",
    "CoSimulationError",
    "CoSimulationWarning",
    "FMUInterface",
    "LogRecord",
    "ModelInfo",
    "Result",
    "Session",
    "build_schedule",
    "cosimulate",
    "read_description",
]
