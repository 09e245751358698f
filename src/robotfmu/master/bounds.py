"""Resource bounds checked up front, before anything large is read, allocated or run, each
with a message that says what was asked, the bound and what to do: the size of a
modelDescription.xml and its number of variables, the number of communication steps of a run
and the memory its recording takes. And the message of a model description fmpy cannot read.
"""

from __future__ import annotations

import math

from .graph import ConfigurationError

__all__ = [
    "MAX_MD_BYTES",
    "MAX_RECORD_BYTES",
    "MAX_STEPS",
    "MAX_VARIABLES",
    "check_md_size",
    "check_record_size",
    "check_step_count",
    "check_variable_count",
    "md_error_text",
]

#: the largest modelDescription.xml read (the project's FMUs: a few tens of kB)
MAX_MD_BYTES = 64 * 2**20
#: the most variables (valueReference attributes) a model description may declare
MAX_VARIABLES = 100_000
#: the most communication steps of one run
MAX_STEPS = 10**8
#: the most memory a run's recording may take (rows x (recorded variables + time) x 8 bytes)
MAX_RECORD_BYTES = 2**30


def check_md_size(name: str, path: str, size: int) -> None:
    """Refuse a modelDescription.xml of ``size`` bytes (the size its zip entry declares, or
    the file's) larger than :data:`MAX_MD_BYTES`, before it is read."""
    if size > MAX_MD_BYTES:
        raise ConfigurationError(
            f"FMU {name!r}: the modelDescription.xml of {path} has {size} bytes; robotfmu "
            f"reads at most {MAX_MD_BYTES} (64 MiB): is this the right FMU?"
        )


def check_variable_count(name: str, path: str, xml: bytes) -> None:
    """Refuse a model description with more than :data:`MAX_VARIABLES` variables before fmpy
    parses it (counted as valueReference attributes: an upper bound, cheap on the bytes)."""
    n = xml.count(b"valueReference=") if len(xml) > MAX_VARIABLES * 10 else 0
    if n > MAX_VARIABLES:
        raise ConfigurationError(
            f"FMU {name!r}: the modelDescription.xml of {path} declares about {n} variables "
            f"(valueReference attributes); robotfmu reads at most {MAX_VARIABLES}"
        )


def check_step_count(span: float, step_size: float) -> None:
    """Refuse a run of more than :data:`MAX_STEPS` communication steps (before the ratio is
    rounded: 1e9 s at 1e-300 s would overflow)."""
    ratio = span / step_size if step_size > 0 else math.inf
    if span > 0 and not ratio <= MAX_STEPS:
        raise ConfigurationError(
            f"a run of {span!r} s at step_size {step_size!r} s has {ratio:.3g} communication "
            f"steps; one run has at most {MAX_STEPS:.0e}: give a larger step_size or a shorter "
            "stop_time (a session can go on with run segments)"
        )


def check_record_size(n_rows: int, n_recorded: int) -> None:
    """Refuse a recording larger than :data:`MAX_RECORD_BYTES` before it is allocated."""
    size = n_rows * (n_recorded + 1) * 8
    if size > MAX_RECORD_BYTES:
        raise ConfigurationError(
            f"the run records {n_rows} rows of {n_recorded} variable(s): {size / 2**30:.1f} GiB, "
            f"more than the {MAX_RECORD_BYTES // 2**30} GiB a recording may take; record fewer "
            "variables (record=[...]) or fewer rows (record_every = n)"
        )


def md_error_text(exc: BaseException) -> str:
    """What went wrong when fmpy read a model description: its own message, or for the bare
    KeyError / IndexError of a reference to no variable, one that says so."""
    if isinstance(exc, KeyError):
        return (
            f"it refers to valueReference {exc.args[0] if exc.args else '?'}, which no "
            "variable has (ModelStructure, dependencies or clocks)"
        )
    if isinstance(exc, IndexError):
        return "it refers to a variable index that no variable has (ModelStructure)"
    return str(exc) or type(exc).__name__
