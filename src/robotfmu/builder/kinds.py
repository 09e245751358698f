"""The registry of FMU kinds: every FMU this project builds, one :class:`FmuKind` entry each.

A kind is a folder of ``fmu_src/`` (its C model file(s), ``model_data.h`` and its variable table
``variables.py``) plus how to build it: FMI versions, clock on/off, description, generated
sources. An importer variant (like ``controller_noclock``) is one more entry here, usually a
:func:`dataclasses.replace` of the kind it varies, plus its C if it needs any.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from .source_tree import BuildError, fmu_src_dir

__all__ = ["FmuKind", "REGISTRY", "KINDS", "SHARED_DIRS", "available_kinds"]

#: the shared C directories of fmu_src/ compiled into an FMU unless its entry says otherwise
SHARED_DIRS = ("fmi", "robot", "solver")


@dataclass(frozen=True)
class FmuKind:
    """One kind of FMU: ``kind`` (``"plant"``), the model's directory under fmu_src/ (or an
    absolute path), and ``table(robot) -> list[Variable]``. The FMU is clocked iff its table has
    a variable of type ``"Clock"``."""

    kind: str
    model_dir: str | Path
    table: Callable[..., list]
    description: str = ""
    shared_dirs: tuple[str, ...] = SHARED_DIRS
    stop_time: float = 10.0
    step_size: float = 0.01
    #: further generated sources, file name -> text (e.g. the controller's pd_formulas.h)
    generated_sources: Callable[[], dict[str, str]] | None = None
    #: the FMI versions this kind is built for
    fmi_versions: tuple[str, ...] = ("2.0", "3.0")
    #: False: the FMI 3.0 XML leaves the table's clock out (no Event Mode; the FMU samples
    #: itself every period, as the FMI 2.0 build does) -- for importers that cannot load an FMU
    #: with a <Clock>
    clock: bool = True
    #: one line for ``robotfmu build --help``
    summary: str = ""


def _ref(target: str) -> Callable[..., Any]:
    """``"module:function"`` as a callable that imports the module on first call (the tables
    import the builder, so the registry must not import them)."""
    module, name = target.split(":")

    def call(*args: Any) -> Any:
        return getattr(importlib.import_module(module), name)(*args)

    call.__qualname__ = call.__name__ = target
    return call


_PLANT = FmuKind(
    kind="plant",
    model_dir="plant",
    table=_ref("robotfmu._fmu_src.plant.variables:plant_table"),
    description="electrically driven robot arm (DC motors + rigid serial chain), "
    "seed paper eq. (1), (2), (13)-(15)",
    summary="plant",
)
_CONTROLLER = FmuKind(
    kind="controller",
    model_dir="controller",
    table=_ref("robotfmu._fmu_src.controller.variables:controller_table"),
    description="discrete (sampled, clock 'sample') feedback-linearization controller with a "
    "discretized PD compensator, seed paper Fig. 2, eq. (14)-(26)",
    # no integrator: it has no continuous part
    shared_dirs=("fmi", "robot"),
    generated_sources=_ref("robotfmu._fmu_src.controller.variables:generated_sources"),
    summary="controller (with the clock in FMI 3.0)",
)
_CONTROLLER_NOCLOCK = replace(
    _CONTROLLER,
    kind="controller_noclock",
    description=_CONTROLLER.description.replace("(sampled, clock 'sample')", "(sampled)")
    + "; FMI 3.0 build without the clock: samples itself every Ts inside doStep",
    fmi_versions=("3.0",),
    clock=False,
    summary="controller_noclock (FMI 3.0 without the clock: samples itself every T_s)",
)

#: every kind of FMU the project builds, by name, in build order
REGISTRY: dict[str, FmuKind] = {k.kind: k for k in (_PLANT, _CONTROLLER, _CONTROLLER_NOCLOCK)}
KINDS = tuple(REGISTRY)


def available_kinds() -> dict[str, FmuKind]:
    """The registry's kinds whose C model sources are in this installation."""
    try:
        root = fmu_src_dir()
    except BuildError:
        return {}
    return {
        name: k
        for name, k in REGISTRY.items()
        if (root / k.model_dir).is_dir() and any((root / k.model_dir).glob("*.c"))
    }
