"""Python stand-ins for FMU binaries, to test the master's call sequence without a compiler.

The modelDescription.xml files are real (fmpy parses them); only the shared library is replaced
by a Python object with fmpy's FMU2Slave / FMU3Slave methods. The fakes enforce the FMI state
machine the master must follow (Event Mode vs Step Mode, clocked variables only while the clock
is active) and raise fmpy's FMICallException like the real wrappers do.
"""

from __future__ import annotations

import math
from pathlib import Path

from fmpy.fmi1 import FMICallException

INTEGRATOR3 = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="integrator" instantiationToken="{int3}">
  <CoSimulation modelIdentifier="integrator" canHandleVariableCommunicationStepSize="true"/>
  <ModelVariables>
    <Float64 name="u" valueReference="1" causality="input" start="0"/>
    <Float64 name="x" valueReference="2" causality="output"/>
    <Float64 name="y" valueReference="3" causality="output"/>
    <Float64 name="x0" valueReference="4" causality="parameter" variability="fixed" start="0"/>
    <Float64 name="x_max" valueReference="5" causality="parameter" variability="fixed"
             start="1e300"/>
    <Float64 name="w" valueReference="6" causality="input" start="0"/>
    <Float64 name="x_stop" valueReference="7" causality="parameter" variability="fixed"
             start="-1e300"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="2" dependencies=""/>
    <Output valueReference="3" dependencies="1"/>
  </ModelStructure>
</fmiModelDescription>
"""

INTEGRATOR2 = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="integrator2" guid="{int2}">
  <CoSimulation modelIdentifier="integrator2"/>
  <ModelVariables>
    <ScalarVariable name="u" valueReference="1" causality="input" variability="continuous">
      <Real start="0"/></ScalarVariable>
    <ScalarVariable name="x" valueReference="2" causality="output" variability="continuous"
      initial="calculated"><Real/></ScalarVariable>
    <ScalarVariable name="y" valueReference="3" causality="output" variability="continuous"
      initial="calculated"><Real/></ScalarVariable>
    <ScalarVariable name="x0" valueReference="4" causality="parameter" variability="fixed">
      <Real start="0"/></ScalarVariable>
    <ScalarVariable name="x_max" valueReference="5" causality="parameter" variability="fixed">
      <Real start="1e300"/></ScalarVariable>
    <ScalarVariable name="w" valueReference="6" causality="input" variability="continuous">
      <Real start="0"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="2" dependencies=""/><Unknown index="3" dependencies="1"/></Outputs>
  </ModelStructure>
</fmiModelDescription>
"""

SAMPLER3 = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="sampler" instantiationToken="{smp3}">
  <CoSimulation modelIdentifier="sampler" hasEventMode="true"/>
  <ModelVariables>
    <Float64 name="e" valueReference="1" causality="input" variability="discrete" clocks="10"
             start="0"/>
    <Float64 name="v" valueReference="2" causality="output" variability="discrete" clocks="10"/>
    <Float64 name="gain" valueReference="3" causality="parameter" variability="fixed" start="1"/>
    <Int32 name="count" valueReference="4" causality="output" variability="discrete"/>
    <Clock name="tick" valueReference="10" causality="input" intervalVariability="fixed"
           intervalDecimal="INTERVAL" SHIFT/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="2" dependencies="1"/>
    <Output valueReference="4" dependencies="10"/>
  </ModelStructure>
</fmiModelDescription>
"""


def write_fakes(folder: Path, interval: float = 0.02, shift: float = 0.0) -> dict[str, Path]:
    """Write the fake FMUs' modelDescription.xml into folder/<name>/ and return the paths."""
    paths = {}
    for name, xml in [
        ("integrator", INTEGRATOR3),
        ("integrator2", INTEGRATOR2),
        (
            "sampler",
            SAMPLER3.replace("INTERVAL", repr(interval)).replace(
                "SHIFT", f'shiftDecimal="{shift!r}"' if shift else ""
            ),
        ),
    ]:
        d = folder / name
        d.mkdir(parents=True, exist_ok=True)
        (d / "modelDescription.xml").write_text(xml)
        paths[name] = d
    return paths


class FakeBase:
    """Common bookkeeping: every instance ever created, its calls, freed flag. ``reset`` brings
    an instance back to its instantiated state, or fails for the names in ``reset_fails``."""

    created: list[FakeBase] = []
    calls: list[tuple[str, str]] = []  # (instance, function) in call order, all instances
    reset_fails: set[str] = set()

    def __init__(
        self,
        guid=None,
        unzipDirectory=None,
        modelIdentifier=None,
        instanceName=None,
        fmiCallLogger=None,
        **_,
    ):
        self.name = instanceName
        self.values: dict[int, float] = {}
        self.freed = False
        self.terminated = False
        self.log_cb = None
        self.mode = "instantiated"
        FakeBase.created.append(self)

    def _c(self, fn: str) -> None:
        FakeBase.calls.append((self.name, fn))

    def _error(self, fn: str, message: str) -> None:
        if self.log_cb is not None:
            self.log_cb(None, 3, b"logStatusError", message.encode())
        raise FMICallException(function=fn, status=3)

    def terminate(self):
        self._c("terminate")
        self.terminated = True

    def freeInstance(self):
        self._c("freeInstance")
        self.freed = True

    def reset(self):
        self._c("reset")
        if self.name in FakeBase.reset_fails:
            raise FMICallException(function="fmi3Reset", status=3)
        self.mode = "instantiated"
        self.terminated = False
        self._restart()

    def _restart(self):
        raise NotImplementedError

    def freeLibrary(self):
        self.freed = True


class FakeIntegrator3(FakeBase):
    """x' = u (exact over a step: u is held), y = 2 u (direct feedthrough)."""

    fn = "fmi3"

    def instantiate(
        self,
        visible=False,
        loggingOn=False,
        eventModeUsed=False,
        earlyReturnAllowed=False,
        logMessage=None,
        **_,
    ):
        self._c("instantiate")
        self.log_cb = logMessage
        self._restart()

    def _restart(self):
        self.values = {1: 0.0, 2: 0.0, 4: 0.0, 5: 1e300, 6: 0.0, 7: -1e300}

    def setupExperiment(self, tolerance=None, startTime=0.0, stopTime=None):
        self._c("setupExperiment")

    def enterInitializationMode(self, *a, **k):
        self._c("enterInitializationMode")
        self.mode = "init"

    def exitInitializationMode(self):
        self._c("exitInitializationMode")
        self.values[2] = self.values[4]
        self.mode = "step"

    def _set(self, fn, vr, values):
        for r, v in zip(vr, values, strict=True):
            if not math.isfinite(v):
                self._error(fn, f"{self.name}: variable vr={r} set to {v}: not finite")
            self.values[r] = float(v)

    def _get(self, vr):
        self.values[3] = 2.0 * self.values[1]
        return [self.values[r] for r in vr]

    def setFloat64(self, vr, values):
        self._c("set")
        self._set("fmi3SetFloat64", vr, values)

    def getFloat64(self, vr, nValues=None):
        self._c("get")
        return self._get(vr)

    def doStep(self, t, h, noSetFMUStatePriorToCurrentPoint=True):
        self._c("doStep")
        self.values[2] += h * (self.values[1] + self.values[6])
        if abs(self.values[2]) > self.values[5]:
            self._error(
                self.fn + "DoStep", f"x = {self.values[2]} exceeds x_max = {self.values[5]}"
            )
        return False, self.values[2] < self.values.get(7, -1e300), False, t + h


class FakeIntegrator2(FakeIntegrator3):
    fn = "fmi2"

    def instantiate(self, visible=False, callbacks=None, loggingOn=False):
        self._c("instantiate")
        self._restart()

    def _restart(self):
        self.values = {1: 0.0, 2: 0.0, 4: 0.0, 5: 1e300, 6: 0.0}

    def setReal(self, vr, values):
        self._c("set")
        self._set("fmi2SetReal", vr, values)

    def getReal(self, vr):
        self._c("get")
        return self._get(vr)

    def doStep(self, t, h, noSetFMUStatePriorToCurrentPoint=True):
        super().doStep(t, h)


class FakeSampler3(FakeBase):
    """Clocked: at each tick v = -gain * e and count += 1; enforces the FMI 3 clock rules."""

    def instantiate(
        self,
        visible=False,
        loggingOn=False,
        eventModeUsed=False,
        earlyReturnAllowed=False,
        logMessage=None,
        **_,
    ):
        self._c("instantiate")
        if not eventModeUsed:
            raise Exception("sampler needs eventModeUsed")
        self.log_cb = logMessage
        self._restart()

    def _restart(self):
        self.values = {1: 0.0, 2: 0.0, 3: 1.0, 4: 0}
        self.active = False
        self.interval = None

    def enterInitializationMode(self, *a, **k):
        self._c("enterInitializationMode")
        self.mode = "init"

    def setIntervalDecimal(self, vrs, intervals):
        self._c("setIntervalDecimal")
        assert self.mode == "init"
        self.interval = intervals[0]

    def exitInitializationMode(self):
        self._c("exitInitializationMode")
        self.mode = "event"

    def getIntervalDecimal(self, vrs, intervals, qualifiers):
        self._c("getIntervalDecimal")
        intervals[0] = self.interval if self.interval is not None else 0.02
        qualifiers[0] = 1  # fmi3IntervalUnchanged

    def enterEventMode(self):
        self._c("enterEventMode")
        if self.mode != "step":
            self._error("fmi3EnterEventMode", f"enterEventMode in mode {self.mode}")
        self.mode = "event"

    def setClock(self, vr, values):
        self._c("setClock")
        if self.mode != "event":
            self._error("fmi3SetClock", "setClock outside Event Mode")
        self.active = True
        self.values[4] += 1

    def setFloat64(self, vr, values):
        self._c("set")
        for r, v in zip(vr, values, strict=True):
            if r in (1, 2) and not self.active:
                self._error("fmi3SetFloat64", f"clocked variable {r} set while clock inactive")
            if not math.isfinite(v):
                self._error("fmi3SetFloat64", f"gain = {v} is not finite")
            self.values[r] = float(v)

    def getFloat64(self, vr, nValues=None):
        self._c("get")
        if 2 in vr:
            if not self.active:
                self._error("fmi3GetFloat64", "clocked output v read while clock inactive")
            self.values[2] = -self.values[3] * self.values[1]
        return [self.values[r] for r in vr]

    def getInt32(self, vr, nValues=None):
        self._c("get")
        return [int(self.values[r]) for r in vr]

    def updateDiscreteStates(self):
        self._c("updateDiscreteStates")
        self.active = False
        return False, False, False, False, False, 0.0

    def enterStepMode(self):
        self._c("enterStepMode")
        if self.mode != "event":
            self._error("fmi3EnterStepMode", "not in Event Mode")
        self.mode = "step"

    def doStep(self, t, h, noSetFMUStatePriorToCurrentPoint=True):
        self._c("doStep")
        if self.mode != "step":
            self._error("fmi3DoStep", f"doStep in mode {self.mode}")
        return False, False, False, t + h


def install_fakes(monkeypatch, folder: Path, **xml) -> dict[str, Path]:
    """Replace fmpy's FMU2Slave / FMU3Slave in the master's FMI call layer by the fakes, clear
    the bookkeeping and write the fakes' XML into ``folder`` (see :func:`write_fakes`)."""
    from robotfmu.master import fmi_calls

    monkeypatch.setattr(fmi_calls, "FMU2Slave", fake_factory)
    monkeypatch.setattr(fmi_calls, "FMU3Slave", fake_factory)
    FakeBase.created.clear()
    FakeBase.calls.clear()
    FakeBase.reset_fails.clear()
    return write_fakes(folder, **xml)


def fake_factory(**kwargs):
    """Stand-in for FMU2Slave / FMU3Slave: picks the fake by model identifier."""
    cls = {
        "integrator": FakeIntegrator3,
        "integrator2": FakeIntegrator2,
        "sampler": FakeSampler3,
    }[kwargs["modelIdentifier"]]
    return cls(**kwargs)
