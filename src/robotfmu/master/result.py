"""Result of a co-simulation run: a time vector and one numpy array per recorded variable."""

from __future__ import annotations

import os
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

__all__ = ["LogRecord", "Result"]


@dataclass(frozen=True)
class LogRecord:
    """One log message of an FMU (through the FMI logger callback)."""

    instance: str
    status: str  # "OK", "WARNING", "DISCARD", "ERROR", "FATAL"
    category: str
    message: str

    def __str__(self) -> str:
        cat = f" {self.category}" if self.category else ""
        return f"[{self.status}]{cat} {self.message}"


@dataclass
class Result:
    """Time series of a co-simulation.

    ``time`` [s] holds t_k = start_time + k * step_size for every recorded tick; ``values`` maps
    "instance.variable" (e.g. ``"plant.q1"``) to an array of the same length. ``result["plant.q1"]``
    and ``result["time"]`` index it. ``n_ticks`` counts the master's ticks (exchanges), including
    those not recorded; ``clock_ticks`` counts activations per input clock ("controller.sample"),
    ``clock_intervals`` gives the interval [s] each clock was ticked at;
    ``logs`` holds the FMUs' log messages per instance, ``fmi_calls`` the FMI call log if enabled,
    ``timing`` the wall-time split if ``run(profile=True)`` (loop_total, fmu_total,
    master_overhead, ``fmu:<instance>``; from the native engine also ``do_step:<instance>``,
    the time inside doStep, all timed in C); ``terminated_by`` says who stopped
    a run early (an FMU's terminateSimulation or the step callback), else None; ``engine`` the
    stepping engine that ran ("native" or "python"), ``engine_reason`` why not the native one
    (None when it was), ``exchange`` the exchange scheme ("same-step" or "jacobi").
    """

    time: np.ndarray
    values: dict[str, np.ndarray]
    step_size: float
    start_time: float
    stop_time: float
    n_ticks: int = 0
    clock_ticks: dict[str, int] = field(default_factory=dict)
    clock_intervals: dict[str, float] = field(default_factory=dict)
    logs: dict[str, list[LogRecord]] = field(default_factory=dict)
    fmi_calls: list[str] = field(default_factory=list)
    terminated_by: str | None = None
    timing: dict[str, float] = field(default_factory=dict)
    engine: str = "python"
    engine_reason: str | None = None
    exchange: str = "same-step"

    def __repr__(self) -> str:
        span = f"{self.time[0]:g}..{self.time[-1]:g} s" if len(self.time) else "empty"
        return (
            f"Result({len(self.time)} samples, {span}, T_s = {self.step_size:g} s, "
            f"{len(self.values)} variables, n_ticks = {self.n_ticks})"
        )

    @property
    def names(self) -> list[str]:
        """Recorded variable names in recording order."""
        return list(self.values)

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "time":
            return self.time
        try:
            return self.values[name]
        except KeyError:
            from .graph import unknown_name_message

            raise KeyError(unknown_name_message("recorded variable", name, self.values)) from None

    def __contains__(self, name: object) -> bool:
        return name == "time" or name in self.values

    def __iter__(self) -> Iterator[str]:
        return iter(self.values)

    def __len__(self) -> int:
        return len(self.time)

    def final(self) -> dict[str, float]:
        """Last recorded value of every variable."""
        return {k: v[-1].item() for k, v in self.values.items()}

    def to_structured(self, names: Sequence[str] | None = None) -> np.ndarray:
        """numpy structured array with a 'time' field and one field per variable.

        The form fmpy's ``fmpy.util.write_csv`` and ``fmpy.util.plot_result`` accept.
        """
        names = list(self.values) if names is None else list(names)
        dtype = [("time", np.float64)] + [(n, self[n].dtype) for n in names]
        out = np.empty(len(self.time), dtype=dtype)
        out["time"] = self.time
        for n in names:
            out[n] = self[n]
        return out

    def to_csv(
        self, path: str | os.PathLike, names: Sequence[str] | None = None, record=None
    ) -> None:
        """Write a CSV file: header ``time,<names>``, full double precision (%.17g);
        ``record`` (:func:`robotfmu.run_record.run_record`: robot, T_s, method, delay): written
        beside it as ``<path stem>.meta.json``, which ``robotfmu animate`` reads."""
        names = list(self.values) if names is None else list(names)
        cols = [self.time] + [np.asarray(self[n], dtype=np.float64) for n in names]
        data = np.column_stack(cols) if cols else np.empty((0, 0))
        np.savetxt(
            path, data, delimiter=",", header=",".join(["time", *names]), comments="", fmt="%.17g"
        )
        if record is not None:
            from robotfmu.run_record import write_record

            write_record(path, dict(record))

    @classmethod
    def from_csv(cls, path: str | os.PathLike, step_size: float | None = None) -> Result:
        """Read a CSV written by :meth:`to_csv` (values as float64)."""
        with open(path) as f:
            header = f.readline().strip().split(",")
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        time = data[:, 0].copy()
        values: Mapping[str, np.ndarray] = {
            n: data[:, i + 1].copy() for i, n in enumerate(header[1:])
        }
        if step_size is None:
            step_size = float(time[1] - time[0]) if len(time) > 1 else 0.0
        return cls(
            time=time,
            values=dict(values),
            step_size=step_size,
            start_time=float(time[0]) if len(time) else 0.0,
            stop_time=float(time[-1]) if len(time) else 0.0,
            n_ticks=len(time),
        )
