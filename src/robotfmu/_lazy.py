"""Public names of a package imported on first use (PEP 562), so that importing one light
submodule (or a command's ``--help``) does not import what the package's other parts need
(python-control, scipy.signal, matplotlib, Dask, fmpy)."""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["lazy_exports"]


def lazy_exports(
    package: str, exports: Mapping[str, str]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``__getattr__`` and ``__dir__`` for ``package`` whose public name ``n`` lives in the
    submodule ``exports[n]`` (relative to the package, e.g. ``".bandwidth"``).

    Use: ``__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)``;
    ``__all__ = sorted(_EXPORTS)``."""

    def __getattr__(name: str) -> Any:
        try:
            module = exports[name]
        except KeyError:
            raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        value = getattr(importlib.import_module(module, package), name)
        setattr(sys.modules[package], name, value)  # later look-ups skip this function
        return value

    def __dir__() -> list[str]:
        return sorted(set(vars(sys.modules[package])) | set(exports))

    return __getattr__, __dir__
