"""A thin wrapper over fmpy's low-level FMU2Slave / FMU3Slave for interface tests: variables by
name, and every log message the FMU sends captured in ``.log`` as ``(status, message)``."""

from __future__ import annotations

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.fmi3 import FMU3Slave

__all__ = ["LowLevelFmu", "FMICallException", "unpack", "require_ecospy"]

#: what README says for the ecos tests
ECOSPY_HINT = "its wheel needs Debian's libtbb12: sudo apt-get install libtbb12"


def require_ecospy():
    """The ecospy module, or skip the test with the reason: ecospy missing (ImportError) or its
    wheel's libtbb.so.12 missing (the import raises OSError, which pytest.importorskip does not
    catch)."""
    import pytest

    try:
        import ecospy
    except ImportError as exc:
        pytest.skip(f"ecospy is not installed ({exc}): pip install -e '.[test]'")
    except OSError as exc:
        pytest.skip(f"ecospy cannot load its native library ({exc}): {ECOSPY_HINT}")
    return ecospy


_UNZIPPED: dict[str, tuple] = {}


def unpack(path: str):
    """(model description, unzip dir), cached per path."""
    if path not in _UNZIPPED:
        _UNZIPPED[path] = (read_model_description(path), extract(path))
    return _UNZIPPED[path]


class LowLevelFmu:
    """One instance of an FMU (FMI 2 or 3) with name-based get/set and captured log."""

    def __init__(
        self,
        path: str,
        name: str = "instance",
        event_mode: bool = False,
        early_return: bool = False,
        instantiate: bool = True,
    ):
        from fmpy import calloc, free

        self.md, unzip = unpack(path)
        self.version = int(self.md.fmiVersion[0])
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.log: list[tuple[int, str]] = []
        kw = dict(
            guid=self.md.guid,
            unzipDirectory=unzip,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        if self.version == 3:
            self.fmu = FMU3Slave(**kw)
        else:
            self.fmu = FMU2Slave(**kw)
            cb = fmi2CallbackFunctions()
            cb.logger = fmi2CallbackLoggerTYPE(self._log2)
            cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            self._callbacks = cb
        self.event_mode = event_mode
        self.early_return = early_return
        if instantiate:
            self.instantiate()

    # -- logging
    def _log2(self, env, instance_name, status, category, message):
        self.log.append((int(status), message.decode("utf-8", "replace")))

    def _log3(self, env, status, category, message):
        self.log.append((int(status), message.decode("utf-8", "replace")))

    @property
    def messages(self) -> str:
        return "\n".join(m for _, m in self.log)

    # -- lifecycle
    def instantiate(self) -> None:
        if self.version == 3:
            self.fmu.instantiate(
                eventModeUsed=self.event_mode,
                earlyReturnAllowed=self.early_return,
                logMessage=self._log3,
            )
        else:
            self.fmu.instantiate(callbacks=self._callbacks)

    def enter_init(self, start_time: float = 0.0, stop_time: float | None = None) -> None:
        if self.version == 3:
            self.fmu.enterInitializationMode(startTime=start_time, stopTime=stop_time)
        else:
            self.fmu.setupExperiment(startTime=start_time, stopTime=stop_time)
            self.fmu.enterInitializationMode()

    def initialize(self, start_time: float = 0.0, **params) -> None:
        """enter init, set ``params`` by name, exit init."""
        self.enter_init(start_time)
        for k, v in params.items():
            self.set(k, v)
        self.fmu.exitInitializationMode()

    def do_step(self, t: float, h: float):
        return self.fmu.doStep(t, h)

    def free(self) -> None:
        self.fmu.freeInstance()

    # -- values by name
    def vr(self, name: str) -> int:
        return self.vars[name].valueReference

    def _kind(self, name: str) -> str:
        t = self.vars[name].type
        return {"Real": "Float64", "Integer": "Int32"}.get(t, t)

    def get(self, name: str):
        kind, vr = self._kind(name), [self.vr(name)]
        if kind == "Float64":
            return (self.fmu.getFloat64(vr) if self.version == 3 else self.fmu.getReal(vr))[0]
        if kind == "Int32":
            return (self.fmu.getInt32(vr) if self.version == 3 else self.fmu.getInteger(vr))[0]
        return self.fmu.getBoolean(vr)[0]

    def get_many(self, names: list[str]) -> list[float]:
        vrs = [self.vr(n) for n in names]
        return list(self.fmu.getFloat64(vrs) if self.version == 3 else self.fmu.getReal(vrs))

    def set(self, name: str, value) -> None:
        kind, vr = self._kind(name), [self.vr(name)]
        if kind == "Float64":
            (self.fmu.setFloat64 if self.version == 3 else self.fmu.setReal)(vr, [float(value)])
        elif kind == "Int32":
            (self.fmu.setInt32 if self.version == 3 else self.fmu.setInteger)(vr, [int(value)])
        else:
            self.fmu.setBoolean(vr, [bool(value)])
