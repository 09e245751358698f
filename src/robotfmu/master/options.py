"""The settings of one run, built once from the keyword arguments of ``CoSimulation.run``,
``Session.run`` or ``cosimulate`` and checked once: :class:`RunOptions`, the accepted
:data:`ENGINES`, and :class:`RunSetup`, what :meth:`.system.System.prepare` derives from the
options and the system before any FMU is touched.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import engine_native
from .graph import Action, ConfigurationError
from .result import LogRecord
from .schedule import EXCHANGES

__all__ = ["ENGINES", "CallLoggerArg", "RunOptions", "RunSetup"]

ENGINES = ("auto", "native", "python")
CallLoggerArg = Callable[[str], None] | bool | None


@dataclass(frozen=True)
class RunOptions:
    """One run's settings (see :meth:`.cosim.CoSimulation.run` for each): the value checks are
    made on construction; :meth:`check_native` adds what ``engine="native"`` needs.
    ``start_values`` / ``step_size`` / ``stop_time`` override the system's (None: its own);
    ``logger`` / ``fmi_call_logger`` override the session's (None: the session's)."""

    record: Sequence[str] | None = None
    record_every: int = 1
    strict: bool = False
    engine: str = "auto"
    exchange: str = "same-step"
    initial_exchange: bool = True
    step_callback: Callable[[int, float], bool | None] | None = None
    logger: Callable[[LogRecord], None] | None = None
    fmi_call_logger: CallLoggerArg = None
    profile: bool = False
    start_values: Mapping[str, Mapping[str, Any]] | None = None
    step_size: float | None = None
    stop_time: float | None = None

    def __post_init__(self) -> None:
        every = self.record_every
        if isinstance(every, bool) or not isinstance(every, int | np.integer):
            raise ConfigurationError(f"record_every = {every!r}: must be an integer >= 1")
        if every < 1:
            raise ConfigurationError(f"record_every must be >= 1, not {every}")
        object.__setattr__(self, "record_every", int(every))
        if isinstance(self.record, str):
            raise ConfigurationError(
                f"record = {self.record!r} must be a list of 'instance.variable' names, e.g. "
                f"[{self.record!r}]"
            )
        check_engine_args(self.engine, self.exchange, self.initial_exchange)

    def check_native(self, call_logger: CallLoggerArg) -> None:
        """With ``engine="native"``: no Python per step (no step_callback, no FMI call logger:
        ``call_logger`` is the one in force, the run's or the session's) and a usable kernel."""
        if self.engine != "native":
            return
        if self.step_callback is not None:
            raise ConfigurationError(
                "engine='native' runs no Python per step: step_callback needs "
                "engine='python' (or 'auto')"
            )
        if call_logger is not None and call_logger is not False:
            raise ConfigurationError(
                "engine='native' calls the FMUs from C: fmi_call_logger needs "
                "engine='python' (or 'auto')"
            )
        reason = engine_native.kernel_obstacle()
        if reason is not None:
            raise ConfigurationError(f"engine='native' is not available: {reason}")


def check_engine_args(engine: str, exchange: str, initial_exchange: Any) -> None:
    """``engine`` / ``exchange`` / ``initial_exchange`` are among the accepted values."""
    if engine not in ENGINES:
        raise ConfigurationError(
            f"engine = {engine!r}: must be one of {', '.join(map(repr, ENGINES))}"
        )
    if exchange not in EXCHANGES:
        raise ConfigurationError(
            f"exchange = {exchange!r}: must be one of {', '.join(map(repr, EXCHANGES))}"
        )
    if not isinstance(initial_exchange, bool):
        raise ConfigurationError(f"initial_exchange = {initial_exchange!r}: must be True or False")
    if not initial_exchange and exchange != "jacobi":
        raise ConfigurationError(
            "initial_exchange=False applies to exchange='jacobi' only (a same-step master "
            "passes every output at t_0 on before the first step)"
        )


@dataclass
class RunSetup:
    """A run as prepared before any FMU is touched (:meth:`.system.System.prepare`): its
    options, the time grid, the recorded variables, the tick's actions and the start values
    (the base ones of ``add_fmu`` overlaid by the run's)."""

    options: RunOptions
    h: float
    t0: float
    t_end: float
    n_steps: int
    rec_vars: list[tuple[str, str]]
    actions: list[Action]
    start_values: dict[str, dict[str, Any]]
