"""The native stepping engine (a C loop over the FMUs' entry points): not in this commit yet;
engine="auto" runs the python engine and engine="native" is refused with this reason."""

from __future__ import annotations

from typing import Any

_REASON = "the native engine is not part of this version of robotfmu yet"


def kernel_obstacle() -> str | None:
    return _REASON


def instance_obstacle(insts: Any) -> str | None:
    return _REASON


def run_native(*args: Any, **kwargs: Any) -> Any:
    raise NotImplementedError(_REASON)
