"""The controller FMU (issue 4): digital feedback linearization (paper sections III-V, Fig. 2) as a
clocked FMI 3.0 and an FMI 2.0 Co-Simulation FMU.

References: the numpy reference model (:mod:`robotfmu.dynamics`, itself checked against
Pinocchio) for the computed torque u = D(q) v + h(q, qd) (eq. 14-19) and the forward dynamics
(eq. 27), and hand-written difference equations for the PID baseline, the delay and the
saturation. C(z) is compared with the design toolkit's (:func:`robotfmu.design.pd_coefficients`,
run by scipy ``dlsim``), which comes from the same PD_FORMULAS table as the FMU's C code: those
are consistency checks; the table-free reference is
tests/test_design.py::test_c_of_z_without_the_table.
"""

from __future__ import annotations

import math
import subprocess

import fmpy
import numpy as np
import pytest
import scipy.signal
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.fmi3 import FMU3Slave, fmi3Float64, fmi3IntervalQualifier, fmi3ValueReference

from robotfmu import dynamics
from robotfmu.description import load_robot
from robotfmu.design import pd_coefficients

TS = 0.01
METHODS = ("tustin", "prewarp", "backward", "matched")
N = 6


# -- harness ---------------------------------------------------------------------------------------
class Ctrl:
    """One controller instance on fmpy's low-level API; variables by name, messages captured.

    ``event_mode=True`` (FMI 3 only): the clock-aware sequence of ``shared/reference/fmi.md``;
    otherwise the FMU samples itself inside doStep (FMI 3 with eventModeUsed = false, FMI 2).
    """

    def __init__(
        self, fmu, version: int, *, event_mode=False, params=None, start=0.0, initialize=True
    ):
        self.md, unzip = fmu
        self.version = version
        self.event_mode = event_mode
        self.var = {v.name: v for v in self.md.modelVariables}
        self.log: list[tuple[int, str]] = []
        self.start = start
        kw = dict(
            guid=self.md.guid,
            unzipDirectory=unzip,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName="controller",
        )
        if version == 3:
            self.fmu = FMU3Slave(**kw)

            def log3(_env, status, _category, message):
                self.log.append((status, message.decode()))

            self.fmu.instantiate(eventModeUsed=event_mode, logMessage=log3)
        else:
            assert not event_mode
            self.fmu = FMU2Slave(**kw)

            def log2(_env, _name, status, _category, message):
                self.log.append((status, message.decode()))

            cb = fmi2CallbackFunctions()
            cb.logger = fmi2CallbackLoggerTYPE(log2)
            cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
            cb.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
            self._cb = cb
            self.fmu.instantiate(callbacks=cb)
        self.k = 0
        if initialize:
            self.initialize(params or {})

    def initialize(self, params: dict) -> None:
        if self.version == 3:
            self.fmu.enterInitializationMode(startTime=self.start)
        else:
            self.fmu.setupExperiment(startTime=self.start)
            self.fmu.enterInitializationMode()
        self.set(**params)
        self.fmu.exitInitializationMode()
        self.k = 0

    def vrs(self, names) -> list[int]:
        return [self.var[n].valueReference for n in names]

    def set(self, **values) -> None:
        by_type: dict[str, list] = {}
        for name, value in values.items():
            v = self.var[name]
            by_type.setdefault(v.type, []).append((v.valueReference, value))
        for typ, pairs in by_type.items():
            vr = [p[0] for p in pairs]
            val = [p[1] for p in pairs]
            if typ in ("Real", "Float64"):
                (self.fmu.setReal if self.version == 2 else self.fmu.setFloat64)(vr, val)
            elif typ in ("Integer", "Int32"):
                (self.fmu.setInteger if self.version == 2 else self.fmu.setInt32)(vr, val)
            else:
                self.fmu.setBoolean(vr, val)

    def get(self, names) -> np.ndarray:
        getter = self.fmu.getReal if self.version == 2 else self.fmu.getFloat64
        return np.array(getter(self.vrs(names)))

    def joints(self, family: str) -> list[str]:
        return [f"{family}{j + 1}" for j in range(N)]

    def tick(self, inputs: dict, outputs: list[str], h: float = TS) -> np.ndarray:
        """Tick k at t_k = start + k Ts: set inputs, read outputs, advance by h (= Ts)."""
        t = self.start + self.k * TS
        if self.event_mode:
            if self.k > 0:
                self.fmu.enterEventMode()
            self.fmu.setClock(self.vrs(["sample"]), [True])
            self.set(**inputs)
            out = self.get(outputs)
            self.fmu.updateDiscreteStates()
            self.fmu.enterStepMode()
            self.fmu.doStep(t, h)
        else:
            self.set(**inputs)
            out = self.get(outputs)
            self.fmu.doStep(t, h)
        self.k += 1
        return out

    def messages(self) -> str:
        return "\n".join(m for _, m in self.log)

    def free(self) -> None:
        try:
            self.fmu.terminate()
        except FMICallException:
            pass
        self.fmu.freeInstance()


def q_inputs(q, qd=None) -> dict:
    d = {f"q{j + 1}": float(q[j]) for j in range(N)}
    if qd is not None:
        d.update({f"qd{j + 1}": float(qd[j]) for j in range(N)})
    return d


def ext_ref(q_ref, qd_ref, qdd_ref) -> dict:
    d = {}
    for j in range(N):
        d[f"q_ref_in{j + 1}"] = float(q_ref[j])
        d[f"qd_ref_in{j + 1}"] = float(qd_ref[j])
        d[f"qdd_ref_in{j + 1}"] = float(qdd_ref[j])
    return d


def synthetic_q(k: int) -> np.ndarray:
    """A fixed measurement sequence (smooth + a deterministic wiggle), rad."""
    j = np.arange(1, N + 1)
    t = k * TS
    return 0.4 * np.sin(1.3 * j * t) + 1e-3 * np.cos(7.0 * k + j)


PUMA = load_robot("puma560")
V_OUT = [f"V{j + 1}" for j in range(N)]
ALL_OUT = [f"{f}{j + 1}" for f in ("V", "e", "q_ref", "qd_ref", "qdd_ref", "v") for j in range(N)]


# -- fixtures --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def fmus(controller_fmu_paths, built_fmus):
    """{2: (model description, unzip dir), 3: (...), "noclock": (...)} of the default (puma560)
    controller; "noclock" is the FMI 3.0 build without the clock."""
    paths = {**controller_fmu_paths, "noclock": noclock_path(built_fmus)}
    return {v: (read_model_description(p), extract(p)) for v, p in paths.items()}


def noclock_path(built_fmus) -> str:
    return built_fmus.kind("puma560", "controller_noclock")[3]


def make(fmus, version=3, **kw) -> Ctrl:
    """``version`` 2, 3 or "noclock" (an FMI 3.0 FMU)."""
    return Ctrl(fmus[version], 3 if version == "noclock" else version, **kw)


# -- interface -------------------------------------------------------------------------------------
def test_model_description_interface(controller_fmu_paths, fmus):
    """fmpy's validator is silent; the clock and the clocked variables are declared as in fmi.md;
    the defaults are the documented ones."""
    from fmpy.validation import validate_fmu

    for version, path in controller_fmu_paths.items():
        assert validate_fmu(path) == [], version
    md3 = fmus[3][0]
    assert md3.coSimulation.hasEventMode
    var = {v.name: v for v in md3.modelVariables}
    clock = var["sample"]
    assert clock.type == "Clock" and clock.causality == "input"
    import zipfile

    with zipfile.ZipFile(controller_fmu_paths[3]) as z:
        xml = z.read("modelDescription.xml").decode()
    assert 'intervalVariability="fixed"' in xml and 'intervalDecimal="0.01"' in xml
    for name in ("V1", "e6", "q_ref3", "qd_ref2", "qdd_ref4", "q1", "qd6", "q_ref_in1"):
        assert var[name].variability == "discrete"
        assert var[name].clocks and var[name].clocks[0] is clock, name
    for name in ("q1", "qd1", "q_ref_in1", "qd_ref_in1", "qdd_ref_in1"):
        assert var[name].start is not None, f"clocked input {name} needs a start value"
    expected = {
        "Ts": "0.01",
        "Kp": "1000.0",
        "method": "2",
        "prewarp_omega": "20.0",
        "delay": "0",
        "law": "0",
        "velocity_source": "0",
        "reference_source": "0",
    }
    for name, start in expected.items():
        assert float(var[name].start) == float(start), name
    assert float(var["Kd"].start) == math.sqrt(2000.0)  # exact LQR value, eq. (22)
    # the nominal model's parameters carry the plant's names and the description's values
    assert float(var["G2"].start) == PUMA.gear_ratio[1]
    assert float(var["Km4"].start) == PUMA.torque_constant[3]
    # FMI 2: same names, no clock
    names2 = {v.name for v in fmus[2][0].modelVariables}
    assert names2 == set(var) - {"sample"}


def test_exported_symbols(controller_fmu_paths, fmus):
    """Every FMI entry point of the version exported unprefixed, nothing else."""
    import os

    for version in (2, 3):
        md, unzip = fmus[version]
        plat = "linux64" if version == 2 else "x86_64-linux"
        so = os.path.join(unzip, "binaries", plat, md.coSimulation.modelIdentifier + ".so")
        out = subprocess.run(
            ["nm", "-D", "--defined-only", so], capture_output=True, text=True, check=True
        ).stdout
        syms = {line.split()[-1] for line in out.splitlines() if line.strip()}
        prefix = f"fmi{version}"
        assert all(s.startswith(prefix) for s in syms), sorted(
            s for s in syms if not s.startswith(prefix)
        )
        assert len(syms) == (75 if version == 3 else 44), len(syms)
        for must in ("DoStep", "GetFMUstate" if version == 2 else "GetFMUState"):
            assert prefix + must in syms


# -- clock-driven path == internal sampling == FMI 2 -----------------------------------------------
def run_sequence(fmus, version, event_mode, n_ticks=60, params=None, h=TS):
    c = make(fmus, version, event_mode=event_mode, params=params)
    try:
        rows = []
        for k in range(n_ticks):
            q = synthetic_q(k)
            rows.append(c.tick(q_inputs(q, 0.5 * q), ALL_OUT, h=h))
        return np.array(rows)
    finally:
        c.free()


@pytest.mark.parametrize(
    "params", [{}, {"delay": 1, "method": 0}, {"law": 1}, {"velocity_source": 1}]
)
def test_clock_driven_equals_internal_sampling(fmus, params):
    """The clock-aware FMI 3 sequence, FMI 3 without event mode, FMI 2 and the FMI 3 build
    without the clock give bit-identical outputs for the same measurement sequence."""
    a = run_sequence(fmus, 3, True, params=params)
    b = run_sequence(fmus, 3, False, params=params)
    c = run_sequence(fmus, 2, False, params=params)
    d = run_sequence(fmus, "noclock", False, params=params)
    assert np.all(np.isfinite(a))
    assert np.array_equal(a, b)
    assert np.array_equal(a, c)
    assert np.array_equal(b, d)


def test_build_without_clock(built_fmus, controller_fmu_paths, fmus):
    """The FMI 3.0 controller without the clock (for importers that cannot load an FMU with a
    <Clock>): its own model identifier and file, valid, no Clock and no Event Mode, the same
    variables and value references as the clocked build; eventModeUsed and the clock functions
    are refused with a message; fmpy.simulate_fmu (no event mode) gives exactly what it gives
    on the clocked build."""
    from fmpy.validation import validate_fmu

    path = noclock_path(built_fmus)
    assert path.endswith("puma560_controller_noclock_fmi3.fmu")
    assert validate_fmu(path) == []
    md, md3 = fmus["noclock"][0], fmus[3][0]
    assert (
        md.fmiVersion == "3.0" and md.coSimulation.modelIdentifier == "puma560_controller_noclock"
    )
    assert not md.coSimulation.hasEventMode and not md.coSimulation.mightReturnEarlyFromDoStep
    assert all(v.type != "Clock" and not v.clocks for v in md.modelVariables)
    vr3 = {v.name: v.valueReference for v in md3.modelVariables if v.name != "sample"}
    assert {v.name: v.valueReference for v in md.modelVariables} == vr3
    assert {u.variable.name for u in md.initialUnknowns} == {
        v.name for v in md.modelVariables if v.causality == "output"
    }
    with pytest.raises(Exception, match="fmi3InstantiateCoSimulation|instantiate"):
        make(fmus, "noclock", event_mode=True)
    c = make(fmus, "noclock")
    try:
        with pytest.raises(FMICallException):
            c.fmu.setClock([1], [True])
        assert "fmi3SetClock: this FMU declares no clock (it samples itself every T_s)" in (
            c.messages()
        )
    finally:
        c.free()
    runs = [
        fmpy.simulate_fmu(p, stop_time=0.5, output_interval=TS, start_values={"method": 0})
        for p in (controller_fmu_paths[3], path)
    ]
    assert runs[0].dtype.names == runs[1].dtype.names and len(runs[0]) == 51
    for name in runs[0].dtype.names:
        assert np.array_equal(runs[0][name], runs[1][name]), name
    assert np.abs(runs[0]["V2"]).max() > 1.0  # not trivially equal


def test_internal_sampling_with_finer_communication_step(fmus):
    """A communication step that is not T_s (here T_s/4, measurement held between ticks) samples
    at the same instants: outputs at the ticks equal the clocked run."""
    ref = run_sequence(fmus, 3, True, n_ticks=20)
    c = make(fmus, 2)
    rows = []
    try:
        h = TS / 4
        for k in range(20):
            q = synthetic_q(k)
            for m in range(4):
                t = (4 * k + m) * h
                c.set(**q_inputs(q, 0.5 * q))
                out = c.get(ALL_OUT)
                if m == 0:
                    rows.append(out)
                else:  # between ticks the outputs are held
                    assert np.array_equal(out, rows[-1])
                c.fmu.doStep(t, h)
    finally:
        c.free()
    assert np.array_equal(np.array(rows), ref)
    # steps of 2.5 T_s: the ticks strictly inside a step are sampled with the held input, the
    # outputs read at 0.025 are those of the tick at 0.02, at 0.05 those of the tick at 0.05
    c = make(fmus, 2)
    try:
        q = synthetic_q(0)
        c.set(**q_inputs(q))
        c.fmu.doStep(0.0, 0.025)  # commits ticks 0.00, 0.01, 0.02
        got = c.get(["q_ref1", "e1"])
        assert got[0] == pytest.approx(quintic(0.02)[0], rel=1e-14)
        assert got[1] == pytest.approx(quintic(0.02)[0] - q[0], rel=1e-12)
        c.fmu.doStep(0.025, 0.025)  # tick 0.03, 0.04 inside; 0.05 pending at the end
        assert c.get(["q_ref1"])[0] == pytest.approx(quintic(0.05)[0], rel=1e-14)
    finally:
        c.free()


def quintic(t, q0=0.0, q1=1.0, t0=0.0, duration=2.0):
    s = min(max((t - t0) / duration, 0.0), 1.0)
    d = q1 - q0
    return (
        q0 + d * (10 * s**3 - 15 * s**4 + 6 * s**5),
        d * (30 * s**2 - 60 * s**3 + 30 * s**4) / duration,
        d * (60 * s - 180 * s**2 + 120 * s**3) / duration**2,
    )


# -- C(z): the compensator equals the design toolkit's ---------------------------------------------
@pytest.mark.parametrize("method", METHODS)
def test_compensator_step_response_equals_design_toolkit(fmus, method):
    """Unit step of e (external reference held at 0, q = -1): the FMU's v = qdd_ref + C(z) e equals
    scipy dlsim of the toolkit's C(z) = (b0 z + b1)/(z + a1) to 1e-12, for every method. A
    consistency check (the FMU's C and the toolkit share PD_FORMULAS): it sees the recursion,
    the clocking and the state, not the formulas."""
    kp, kd, omega = 1000.0, math.sqrt(2000.0), 20.0
    b0, b1, a1 = pd_coefficients(kp, kd, TS, method, omega if method == "prewarp" else None)
    n_ticks = 40
    _, expected = scipy.signal.dlsim(([b0, b1], [1.0, a1], TS), np.ones(n_ticks))
    c = make(
        fmus, 3, event_mode=True, params={"method": METHODS.index(method), "reference_source": 1}
    )
    try:
        got = np.array([c.tick(q_inputs(-np.ones(N)), ["v1", "v4", "e2"]) for _ in range(n_ticks)])
    finally:
        c.free()
    assert np.array_equal(got[:, 2], np.ones(n_ticks))  # e = q_ref - q = 1
    for col in (0, 1):
        np.testing.assert_allclose(got[:, col], expected.ravel(), rtol=1e-12, atol=1e-12 * abs(b0))
    if method == "tustin":  # eq. (26): (9944.27 z - 7944.27)/(z + 1)
        assert round(got[0, 0], 2) == 9944.27  # w_0 = b0
        assert round(got[1, 0], 2) == -7944.27  # w_1 = b0 + b1 - a1 b0 = b1 (a1 = 1)


def test_tustin_sample_period_from_interval_decimal(fmus):
    """fmi3SetIntervalDecimal in Initialization Mode sets T_s (the parameter Ts reads it back, the
    clock reports it, and C(z) is derived for it): b0 = Kp + 2 Kd / T_s at T_s = 0.005."""
    c = make(fmus, 3, event_mode=True, initialize=False)
    fmu, var = c.fmu, {name: v.valueReference for name, v in c.var.items()}
    try:
        fmu.enterInitializationMode(startTime=0.0)
        fmu.setInt32([var["method"], var["reference_source"]], [0, 1])
        fmu.setIntervalDecimal((fmi3ValueReference * 1)(var["sample"]), (fmi3Float64 * 1)(0.005))
        fmu.exitInitializationMode()
        intervals, qualifiers = (fmi3Float64 * 1)(), (fmi3IntervalQualifier * 1)()
        fmu.getIntervalDecimal((fmi3ValueReference * 1)(var["sample"]), intervals, qualifiers)
        assert intervals[0] == 0.005
        assert qualifiers[0] == 1  # fmi3IntervalUnchanged
        shifts = (fmi3Float64 * 1)()
        fmu.getShiftDecimal((fmi3ValueReference * 1)(var["sample"]), shifts)
        assert shifts[0] == 0.0
        assert fmu.getFloat64([var["Ts"]]) == [0.005]
        fmu.setClock([var["sample"]], [True])
        fmu.setFloat64([var[f"q{j + 1}"] for j in range(N)], [-1.0] * N)
        v0 = fmu.getFloat64([var["v1"]])[0]
        assert v0 == 1000.0 + (2.0 / 0.005) * math.sqrt(2000.0)
        fmu.updateDiscreteStates()
        fmu.enterStepMode()
        fmu.doStep(0.0, 0.005)  # the next tick is at 0.005
        fmu.enterEventMode()
        fmu.setClock([var["sample"]], [True])  # accepted: 0.005 is a tick
    finally:
        c.free()


# -- feedback linearization = numpy computed torque ------------------------------------------------
BIG_V = {f"V_max{j + 1}": 1e6 for j in range(N)}  # no saturation: compare the raw law


def random_states(rng, count, *, speed=2.0, error=0.05, accel=20.0, robot=PUMA):
    """Random (q, qd, q_ref, qd_ref, qdd_ref) within the joint limits [rad, rad/s, rad/s^2]."""
    lo, hi = robot.q_min, robot.q_max
    q = rng.uniform(lo, hi, size=(count, N))
    qd = rng.uniform(-speed, speed, size=(count, N))
    q_ref = q + rng.uniform(-error, error, size=(count, N))
    qd_ref = rng.uniform(-speed, speed, size=(count, N))
    qdd_ref = rng.uniform(-accel, accel, size=(count, N))
    return q, qd, q_ref, qd_ref, qdd_ref


def first_tick_batch(fmus, states, params):
    """The first tick's (V, v) for each state, batched through one FMI 2 instance that is
    restored to its post-initialization FMU state before every sample."""
    c = make(fmus, 2, params={"velocity_source": 1, "reference_source": 1, **params})
    try:
        s0 = c.fmu.getFMUstate()
        out = []
        for q, qd, q_ref, qd_ref, qdd_ref in zip(*states, strict=True):
            c.fmu.setFMUstate(s0)
            c.set(**q_inputs(q, qd), **ext_ref(q_ref, qd_ref, qdd_ref))
            out.append(c.get(V_OUT + [f"v{j + 1}" for j in range(N)]))
        c.fmu.freeFMUstate(s0)
    finally:
        c.free()
    out = np.array(out)
    return out[:, :N], out[:, N:]


def test_feedback_linearization_equals_numpy_computed_torque(fmus):
    """u = D^(q) v + h^(q, qd^), V = u R / (G Km) (eq. 14-19) at 1,000 random states equals the
    numpy reference model's inverse_dynamics_voltage; v = qdd_ref + b0 e at the first tick."""
    rng = np.random.default_rng(4)
    states = random_states(rng, 1000)
    V, v = first_tick_batch(fmus, states, BIG_V)
    q, qd, q_ref, _, qdd_ref = states
    b0 = pd_coefficients(1000.0, math.sqrt(2000.0), TS, "backward")[0]
    np.testing.assert_allclose(v, qdd_ref + b0 * (q_ref - q), rtol=1e-13, atol=1e-9)
    V_np = dynamics.inverse_dynamics_voltage(PUMA, q, qd, v)
    scale = np.max(np.abs(V_np), axis=1, keepdims=True)
    assert np.max(np.abs(V - V_np) / scale) < 1e-12
    assert np.median(scale) > 10.0  # the states exercise the law (tens to hundreds of volts)


def test_nominal_model_is_the_controllers_own(fmus):
    """Mismatch studies: the nominal parameters (payload on link 6, a weaker joint-2 motor) are
    the controller's own; numpy with the same nominal description agrees, the plant's does not."""
    rng = np.random.default_rng(5)
    states = random_states(rng, 50)
    mass = PUMA.mass.copy()
    mass[5] = 2.5
    km = PUMA.torque_constant.copy()
    km[1] = 0.2
    nominal = PUMA.replace(mass=mass, torque_constant=km)
    V, v = first_tick_batch(fmus, states, {**BIG_V, "m6": 2.5, "Km2": 0.2})
    q, qd = states[0], states[1]
    V_nom = dynamics.inverse_dynamics_voltage(nominal, q, qd, v)
    V_puma = dynamics.inverse_dynamics_voltage(PUMA, q, qd, v)
    scale = np.max(np.abs(V_nom), axis=1, keepdims=True)
    assert np.max(np.abs(V - V_nom) / scale) < 1e-12
    assert np.max(np.abs(V - V_puma) / scale) > 1e-3


def test_backward_difference_velocity_estimate(fmus):
    """velocity_source = 0: h^ uses qd^ = (q_k - q_{k-1}) / T_s (0 at the first tick)."""
    rng = np.random.default_rng(6)
    c = make(fmus, 3, event_mode=True, params={"reference_source": 1, **BIG_V})
    try:
        q_prev = None
        for _ in range(5):
            q, _, q_ref, qd_ref, qdd_ref = (x[0] for x in random_states(rng, 1))
            out = c.tick(
                {**q_inputs(q, 99.0 * np.ones(N)), **ext_ref(q_ref, qd_ref, qdd_ref)},
                V_OUT + [f"v{j + 1}" for j in range(N)],
            )
            qd_hat = np.zeros(N) if q_prev is None else (q - q_prev) / TS
            V_np = dynamics.inverse_dynamics_voltage(PUMA, q, qd_hat, out[N:])
            np.testing.assert_allclose(out[:N], V_np, rtol=1e-11, atol=1e-9)
            q_prev = q
    finally:
        c.free()


def test_perfect_model_reduces_to_double_integrator(fmus):
    """Eq. (27): with the nominal model equal to the plant and the measured velocity, the plant's
    acceleration under the held V equals v at the sample instant (numpy forward dynamics); with a
    mismatched plant (2.5 kg payload) it does not."""
    rng = np.random.default_rng(7)
    states = random_states(rng, 100, speed=0.3, error=0.002, accel=3.0)
    V, v = first_tick_batch(fmus, states, {})
    q, qd = states[0], states[1]
    unsat = np.all(np.abs(V) < PUMA.voltage_limit, axis=1)
    assert unsat.sum() > 30  # enough states below the 40 V limit
    mass = PUMA.mass.copy()
    mass[5] = 2.5
    heavy = PUMA.replace(mass=mass)
    err, err_heavy = [], []
    for i in np.flatnonzero(unsat):
        qdd = dynamics.forward_dynamics(PUMA, q[i], qd[i], V[i])
        err.append(np.max(np.abs(qdd - v[i])) / max(1.0, np.max(np.abs(v[i]))))
        qdd_h = dynamics.forward_dynamics(heavy, q[i], qd[i], V[i])
        err_heavy.append(np.max(np.abs(qdd_h - v[i])) / max(1.0, np.max(np.abs(v[i]))))
    assert max(err) < 1e-10
    assert min(err_heavy) > 1e-4


# -- saturation, delay, PID baseline ---------------------------------------------------------------
def test_saturation_at_nominal_voltage_limit(fmus):
    """V is clipped at the nominal +-V_max exactly; unsaturated joints are untouched."""
    rng = np.random.default_rng(8)
    states = random_states(rng, 20)
    V_raw, _ = first_tick_batch(fmus, states, BIG_V)
    limits = {f"V_max{j + 1}": 5.0 + j for j in range(N)}
    V_sat, _ = first_tick_batch(fmus, states, limits)
    lim = 5.0 + np.arange(N)
    np.testing.assert_array_equal(V_sat, np.clip(V_raw, -lim, lim))
    assert np.any(V_sat == lim) and np.any(V_sat == -lim) and np.any(np.abs(V_sat) < lim)
    # default: 40 V, a 1 rad step error on joint 2 saturates (b0 = 5472 rad/s^2 per rad)
    c = make(fmus, 3, event_mode=True, params={"reference_source": 1})
    try:
        out = c.tick(q_inputs(np.array([0.0, -1.0, 0.0, 0.0, 0.0, 0.0])), V_OUT)
    finally:
        c.free()
    assert out[1] == 40.0


def test_one_sample_delay(fmus):
    """delay = 1 outputs the previous tick's (saturated) command, 0 V at the first tick; e and the
    references are not delayed."""
    names = V_OUT + ["e1", "e2", "q_ref2"]
    a = run_sequence(fmus, 3, True, n_ticks=30, params={})
    b = run_sequence(fmus, 3, True, n_ticks=30, params={"delay": 1})
    iv = slice(0, N)
    np.testing.assert_array_equal(b[0, iv], np.zeros(N))
    np.testing.assert_array_equal(b[1:, iv], a[:-1, iv])
    np.testing.assert_array_equal(b[:, N:], a[:, N:])
    assert np.max(np.abs(a[1:, iv] - a[:-1, iv])) > 0.1  # the shift is visible
    del names


def test_pid_baseline(fmus):
    """law = 1: V_j = R_j/(G_j Km_j) (Kp e + Ki sum(e) T_s + Kd (e_k - e_{k-1})/T_s) per joint,
    link-side gains [N.m/rad, N.m/(rad.s), N.m.s/rad]; the arm model D^, h^ is not used."""
    kp, ki, kd = 300.0, 150.0, 12.0
    params = {"law": 1, "pid_Kp": kp, "pid_Ki": ki, "pid_Kd": kd, **BIG_V}
    got = run_sequence(fmus, 3, True, n_ticks=25, params=params)
    got_mass = run_sequence(fmus, 3, True, n_ticks=25, params={**params, "m2": 40.0, "Izz3": 1.0})
    np.testing.assert_array_equal(got, got_mass)  # no arm model
    e = got[:, N : 2 * N]
    q_ref = np.array([quintic(k * TS)[0] for k in range(25)])
    q = np.array([synthetic_q(k) for k in range(25)])
    np.testing.assert_allclose(e, q_ref[:, None] - q, rtol=1e-13, atol=1e-15)
    integral = np.cumsum(e, axis=0) * TS
    de = np.vstack([np.zeros(N), np.diff(e, axis=0) / TS])
    u = kp * e + ki * integral + kd * de
    V = u * PUMA.resistance / (PUMA.gear_ratio * PUMA.torque_constant)
    np.testing.assert_allclose(got[:, :N], V, rtol=1e-10, atol=1e-12)
    assert np.all(got[:, 6 * 5 :] == 0.0)  # v is 0 under the PID law
    # signs: G < 0 on joints 1 and 3, so a positive error asks for a negative voltage there
    assert np.sign(V[5, 0]) == -np.sign(e[5, 0]) and np.sign(V[5, 1]) == np.sign(e[5, 1])


def test_internal_reference_quintic(fmus):
    """Default reference: every joint 0 -> 1 rad in 2 s (quintic), held after; per-joint start,
    goal, start time and duration."""
    params = {"ref_start3": 0.5, "ref_goal3": -0.5, "ref_t03": 0.1, "ref_duration3": 0.2}
    c = make(fmus, 2, params=params)
    try:
        for k in range(0, 260, 10):
            t = k * TS
            c.set(**q_inputs(np.zeros(N)))
            got = c.get(["q_ref1", "qd_ref1", "qdd_ref1", "q_ref3", "qd_ref3", "qdd_ref3"])
            np.testing.assert_allclose(got[:3], quintic(t), rtol=1e-13, atol=1e-14)
            np.testing.assert_allclose(
                got[3:], quintic(t, 0.5, -0.5, 0.1, 0.2), rtol=1e-13, atol=1e-12
            )
            c.fmu.doStep(t, 10 * TS)
    finally:
        c.free()
    assert quintic(1.0) == (0.5, 0.9375, 0.0)  # the midpoint, independently


# -- bad input -------------------------------------------------------------------------------------
def expect_error(c: Ctrl, call, *words: str) -> None:
    """``call`` raises an FMI error status and the FMU logs a message containing ``words``."""
    c.log.clear()
    with pytest.raises(FMICallException) as info:
        call()
    assert info.value.status >= 3  # fmi2Error / fmi3Error
    text = c.messages()
    for w in words:
        assert w in text, (w, text)


@pytest.mark.parametrize("version", [2, 3])
def test_non_finite_measurements_are_rejected(fmus, version):
    c = make(fmus, version, event_mode=version == 3)
    try:
        if version == 3:
            c.fmu.setClock(c.vrs(["sample"]), [True])
        expect_error(c, lambda: c.set(q2=float("nan")), "q2", "nan", "not a finite")
        expect_error(c, lambda: c.set(qd1=float("inf")), "qd1", "inf")
        expect_error(c, lambda: c.set(q_ref_in4=float("-inf")), "q_ref_in4", "-inf")
        # nothing was applied: the tick still evaluates from the start values (q = 0)
        assert c.get(["e2"])[0] == 0.0
    finally:
        c.free()


def test_overflowing_command_is_an_error_not_a_crash(fmus):
    c = make(fmus, 2, params={"velocity_source": 1})
    try:
        c.set(qd2=1e300)
        expect_error(c, lambda: c.get(["V2"]), "voltage command", "V")
    finally:
        c.free()


@pytest.mark.parametrize(
    ("name", "value", "words"),
    [
        ("Ts", 0.0, ("Ts = 0", "below its minimum 9.9999999999999995e-07")),
        ("Ts", -0.01, ("Ts = -0.01",)),
        ("Kp", -1.0, ("Kp = -1",)),
        ("Kd", -44.7, ("Kd = -44.7",)),
        ("pid_Ki", -2.0, ("pid_Ki = -2",)),
        ("method", 4, ("method = 4",)),
        ("delay", 2, ("delay = 2",)),
        ("prewarp_omega", 0.0, ("prewarp_omega = 0",)),
        ("ref_duration2", 0.0, ("ref_duration2 = 0",)),
        ("R3", -1.0, ("R3 = -1",)),
        ("G1", 0.0, ("G1 = 0",)),
    ],
)
def test_out_of_range_parameters_are_rejected(fmus, name, value, words):
    c = make(fmus, 3, event_mode=True, initialize=False)  # parameters are set before init
    try:
        expect_error(c, lambda: c.set(**{name: value}), *words)
        c.initialize({})  # the rejected value was not applied: initialization succeeds
    finally:
        c.free()


def test_cross_field_parameter_check_at_initialization(fmus):
    """Prewarping above the Nyquist frequency (omega T_s >= pi) is refused: at once when the
    method is already prewarp, else when the FMU leaves Initialization Mode; the messages name
    both values."""
    for order in ("method first", "omega first"):
        c = make(fmus, 3, event_mode=True, initialize=False)
        try:
            c.fmu.enterInitializationMode(startTime=0.0)
            if order == "method first":
                c.set(method=1)
                expect_error(c, lambda c=c: c.set(prewarp_omega=400.0), "prewarp_omega = 400")
            else:
                c.set(prewarp_omega=400.0, method=1)
                expect_error(c, c.fmu.exitInitializationMode, "prewarp_omega = 400")
            assert "Ts = 0.01" in c.messages()
        finally:
            c.fmu.freeInstance()


def test_clock_call_sequence_errors(fmus):
    """setClock outside Event Mode, clocked variables got or set while the clock is inactive, and
    entering Step Mode with the clock still active are FMI errors with a message."""
    c = make(fmus, 3, event_mode=True)
    try:
        # Event Mode after initialization, clock not yet active
        expect_error(c, lambda: c.get(["V1"]), "V1", "only while clock 'sample' is active")
        expect_error(c, lambda: c.set(q1=0.1), "q1", "only while clock 'sample' is active")
        c.fmu.setClock(c.vrs(["sample"]), [True])
        expect_error(c, lambda: c.fmu.enterStepMode(), "still active")
        c.fmu.updateDiscreteStates()  # commits the tick and deactivates the clock
        expect_error(c, lambda: c.get(["e3"]), "e3", "inactive")
        c.fmu.enterStepMode()
        expect_error(c, lambda: c.fmu.setClock(c.vrs(["sample"]), [True]), "Step mode")
        expect_error(c, lambda: c.get(["V2"]), "V2", "inactive")
        c.fmu.doStep(0.0, TS)
        c.fmu.enterEventMode()
        c.fmu.setClock(c.vrs(["sample"]), [True])  # t = 0.01 is the next tick
        c.set(q1=0.1)
        assert c.get(["e1"])[0] == pytest.approx(quintic(0.01)[0] - 0.1, rel=1e-12)
    finally:
        c.free()


# -- FMU state -------------------------------------------------------------------------------------
@pytest.mark.parametrize("version", [2, 3])
def test_fmu_state_round_trip(fmus, version):
    """Continuing from a restored (or serialized and deserialized) FMU state reproduces the
    original continuation bit for bit: the discrete state e, w, q, V, I is all in the snapshot."""
    em = version == 3
    c = make(fmus, version, event_mode=em, params={"delay": 1})
    get = c.fmu.getFMUstate if version == 2 else c.fmu.getFMUState
    put = c.fmu.setFMUstate if version == 2 else c.fmu.setFMUState
    ser = c.fmu.serializeFMUstate if version == 2 else c.fmu.serializeFMUState
    des = c.fmu.deSerializeFMUstate if version == 2 else c.fmu.deserializeFMUState
    try:
        for k in range(15):
            c.tick(q_inputs(synthetic_q(k)), V_OUT)
        state = get()
        blob = ser(state)
        k0 = c.k

        def continuation():
            c.k = k0
            return np.array([c.tick(q_inputs(synthetic_q(k)), ALL_OUT) for k in range(k0, k0 + 15)])

        a = continuation()
        put(state)
        b = continuation()
        put(des(blob))
        d = continuation()
    finally:
        c.free()
    assert np.array_equal(a, b) and np.array_equal(a, d)
    assert np.max(np.abs(a[:, :N])) > 0.0


# -- cross-checks: the monolithic reference controller, the plant FMU, another robot -------------
@pytest.mark.parametrize(
    "params",
    [
        {"method": 0},
        {"method": 1},
        {"method": 2},
        {"method": 3},
        {"method": 2, "delay": 1, "velocity_source": 1},
        {"law": 1, "pid_Kp": 800.0, "pid_Ki": 1500.0, "pid_Kd": 25.0},
    ],
)
def test_equals_monolithic_reference_controller(fmus, params):
    """The FMU equals robotfmu.sampled.DiscreteController (the numpy controller the co-simulation
    is checked against) tick for tick on the same measurement sequence. For C(z) a consistency
    check (both take it from PD_FORMULAS); for D^(q), h^(q, qd^) a reference (numpy model)."""
    from robotfmu.control import ControllerConfig
    from robotfmu.sampled import DiscreteController

    cfg = ControllerConfig(
        law=("fl", "pid")[params.get("law", 0)],
        kd=math.sqrt(2000.0),
        method=METHODS[params.get("method", 2)],
        velocity=("difference", "measured")[params.get("velocity_source", 0)],
        delay=params.get("delay", 0),
        pid_kp=params.get("pid_Kp", 0.0),
        pid_ki=params.get("pid_Ki", 0.0),
        pid_kd=params.get("pid_Kd", 0.0),
    )
    ref = DiscreteController(cfg, PUMA, TS)
    got = run_sequence(fmus, 3, True, n_ticks=40, params=params)
    for k in range(40):
        q = synthetic_q(k)
        out = ref.tick(k * TS, q, 0.5 * q)
        scale = max(1.0, np.max(np.abs(out["V_computed"])))
        assert np.max(np.abs(got[k, :N] - out["V"])) < 1e-11 * scale, k
        np.testing.assert_allclose(got[k, N : 2 * N], out["e"], rtol=1e-13, atol=1e-15)


def closed_loop_on_plant(controller_paths, plant_paths, params, t_end=3.0):
    """Controller FMU (clock-driven, FMI 3) + plant FMU (FMI 3) with fmpy's low-level API, ZOH
    every T_s. Returns (max |e| per joint, peak |V| per joint)."""
    ctrl = Ctrl(
        (read_model_description(controller_paths[3]), extract(controller_paths[3])),
        3,
        event_mode=True,
        params=params,
    )
    md = read_model_description(plant_paths[3])
    plant = FMU3Slave(
        guid=md.guid,
        unzipDirectory=extract(plant_paths[3]),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="plant",
    )
    pv = {v.name: v.valueReference for v in md.modelVariables}
    try:
        plant.instantiate()
        plant.enterInitializationMode(startTime=0.0)
        plant.exitInitializationMode()
        meas = [pv[f"q{j + 1}"] for j in range(N)] + [pv[f"qd{j + 1}"] for j in range(N)]
        e_max, v_max = np.zeros(N), np.zeros(N)
        for k in range(round(t_end / TS) + 1):
            y = np.array(plant.getFloat64(meas))
            out = ctrl.tick(q_inputs(y[:N], y[N:]), V_OUT + [f"e{j + 1}" for j in range(N)])
            e_max = np.maximum(e_max, np.abs(out[N:]))
            v_max = np.maximum(v_max, np.abs(out[:N]))
            plant.setFloat64([pv[f"V{j + 1}"] for j in range(N)], list(out[:N]))
            plant.doStep(k * TS, TS)
    finally:
        plant.terminate()
        plant.freeInstance()
        ctrl.free()
    return e_max, v_max


def test_default_method_tracks_on_plant_fmu_where_tustin_fails(
    controller_fmu_paths, plant_fmu_paths
):
    """Why backward difference is the default: on the plant FMU (full back-EMF), the paper's
    trajectory (0 -> 1 rad in 2 s), T_s = 0.01, it tracks every joint within 2e-3 rad without
    reaching the 40 V limit; the paper's Tustin C(z) saturates joints 1-3 and errs > 0.05 rad.
    Plant and controller share the C model (fmu_src/robot), so a bug in it cancels in the loop
    and is invisible here (the Coriolis sign flipped passed): the loop with a numpy-model
    controller on the plant FMU is tests/test_paper_claims.py::
    test_numpy_controller_on_the_plant_fmu_equals_monolithic."""
    e_bd, v_bd = closed_loop_on_plant(controller_fmu_paths, plant_fmu_paths, {})
    e_tu, v_tu = closed_loop_on_plant(controller_fmu_paths, plant_fmu_paths, {"method": 0})
    assert np.all(e_bd < 2e-3) and np.all(v_bd < 30.0), (e_bd, v_bd)
    assert np.all(v_tu[:3] == 40.0) and np.max(e_tu) > 0.05, (e_tu, v_tu)


def test_planar2_controller(built_fmus):
    """The same sources build a 2-joint controller (planar2); its law equals the numpy model."""
    path = built_fmus.kind("planar2", "controller", (2,))[2]  # (nothing else needed here)
    robot = load_robot("planar2")
    fmu = (read_model_description(path), extract(path))
    c = Ctrl(
        fmu, 2, params={"velocity_source": 1, "reference_source": 1, "V_max1": 1e6, "V_max2": 1e6}
    )
    q, qd = np.array([0.3, -0.7]), np.array([0.5, 1.5])
    q_ref, qdd_ref = np.array([0.31, -0.68]), np.array([2.0, -3.0])
    try:
        c.set(
            q1=q[0],
            q2=q[1],
            qd1=qd[0],
            qd2=qd[1],
            q_ref_in1=q_ref[0],
            q_ref_in2=q_ref[1],
            qdd_ref_in1=qdd_ref[0],
            qdd_ref_in2=qdd_ref[1],
        )
        V, v = c.get(["V1", "V2"]), c.get(["v1", "v2"])
    finally:
        c.free()
    b0 = pd_coefficients(1000.0, math.sqrt(2000.0), TS, "backward")[0]
    np.testing.assert_allclose(v, qdd_ref + b0 * (q_ref - q), rtol=1e-14)
    np.testing.assert_allclose(V, dynamics.inverse_dynamics_voltage(robot, q, qd, v), rtol=1e-12)


def test_default_method_is_the_one_the_design_check_finds_stable(fmus):
    """The FMU's default discretization (the table's DEFAULTS) is stable on every joint in the
    design toolkit's sampled-data check of the default plant at T_s = 0.01; Tustin is not."""
    from robotfmu._fmu_src.controller.variables import DEFAULTS
    from robotfmu.design import sampled_data_check

    check = sampled_data_check(PUMA, 1000.0, math.sqrt(2000.0), TS, n_poses=20, ts_grid=[TS])
    default = METHODS[DEFAULTS["method"]]
    assert default == "backward"
    assert all(j.verdict[default] == "stable" for j in check.joints)
    assert all(j.verdict["tustin"] == "unstable" for j in check.joints)
    radius = {m: max(j.max_abs_z[m] for j in check.joints) for m in METHODS}
    assert radius[default] == min(radius.values()) < 0.9  # the most stability margin
    var = {v.name: v for v in fmus[3][0].modelVariables}
    assert int(var["method"].start) == DEFAULTS["method"]


def test_sample_period_parameter_drives_internal_sampling(fmus):
    """Ts = 0.005 set as a parameter (FMI 2, internal sampling): doStep(0, 0.01) samples at 0 and
    0.005, and 0.01 is the third tick, as the PID integral I = 3 e T_s shows."""
    kp, ki = 100.0, 1000.0
    params = {"Ts": 0.005, "law": 1, "pid_Kp": kp, "pid_Ki": ki, "pid_Kd": 0.0}
    params.update({"reference_source": 1, **BIG_V})
    c = make(fmus, 2, params=params)
    try:
        c.set(**q_inputs(-0.01 * np.ones(N)))  # e = 0.01 rad, held
        c.fmu.doStep(0.0, 0.01)
        V = c.get(V_OUT)
        assert c.get(["Ts"])[0] == 0.005
    finally:
        c.free()
    e = 0.01
    expected = (
        (kp * e + ki * 3 * e * 0.005) * PUMA.resistance / (PUMA.gear_ratio * PUMA.torque_constant)
    )
    np.testing.assert_allclose(V, expected, rtol=1e-13)


def test_tunable_gain_change_between_ticks(fmus):
    """Kp and Kd are tunable: set in Step Mode between ticks, the next tick's C(z) uses them."""
    c = make(fmus, 3, event_mode=True, params={"reference_source": 1})
    try:
        first = c.tick(q_inputs(-np.ones(N)), ["v1"])[0]
        c.set(Kp=500.0, Kd=20.0)  # Step Mode, clock inactive: parameters are not clocked
        second = c.tick(q_inputs(-np.ones(N)), ["v1"])[0]
    finally:
        c.free()
    b0, b1, _ = pd_coefficients(1000.0, math.sqrt(2000.0), TS, "backward")
    assert first == b0
    n0, n1, _ = pd_coefficients(500.0, 20.0, TS, "backward")
    assert second == pytest.approx(n0 + n1, rel=1e-14)  # w_1 = b0' e_1 + b1' e_0, a1 = 0


def test_reset_returns_to_start_values(fmus):
    """fmi3Reset: the same run again after reset and re-initialization, bit for bit."""
    c = make(fmus, 3, event_mode=True, params={"delay": 1, "method": 0})
    try:
        a = np.array([c.tick(q_inputs(synthetic_q(k)), ALL_OUT) for k in range(20)])
        c.fmu.reset()
        c.initialize({"delay": 1, "method": 0})
        b = np.array([c.tick(q_inputs(synthetic_q(k)), ALL_OUT) for k in range(20)])
    finally:
        c.free()
    assert np.array_equal(a, b)


def test_refused_tunable_change_keeps_the_instance_running(fmus):
    """A tunable value the law cannot use (Kd = 0 with matched pole-zero) is refused at the set,
    with a message, and the run goes on with the old value."""
    c = make(fmus, 3, event_mode=True, params={"method": 3, "reference_source": 1})
    try:
        first = c.tick(q_inputs(-np.ones(N)), ["v1"])[0]
        expect_error(c, lambda: c.set(Kd=0.0), "Kd = 0", "matched")
        second = c.tick(q_inputs(-np.ones(N)), ["v1"])[0]
    finally:
        c.free()
    b0, b1, _ = pd_coefficients(1000.0, math.sqrt(2000.0), TS, "matched")
    assert first == pytest.approx(b0, rel=1e-15) and second == pytest.approx(b0 + b1, rel=1e-13)


def test_rebuilt_source_fmu_gives_same_results(controller_fmu_paths, fmus, tmp_path):
    """The FMI 3 controller rebuilt from its sources/ by fmpy compile (CMake) runs the same."""
    import shutil
    import zipfile

    from fmpy.build import build_platform_binary
    from fmpy.util import create_zip_archive

    if shutil.which("cmake") is None:
        pytest.skip("cmake not installed: fmpy compile needs it")
    unzip = tmp_path / "unzipped"
    with zipfile.ZipFile(controller_fmu_paths[3]) as zf:
        zf.extractall(unzip)
    shutil.rmtree(unzip / "binaries")  # the rebuilt binary must come from sources/ alone
    (tmp_path / "build").mkdir()
    build_platform_binary(unzip, build_dir=tmp_path / "build")
    rebuilt = tmp_path / "rebuilt.fmu"
    create_zip_archive(rebuilt, unzip)
    again = {3: (read_model_description(str(rebuilt)), extract(str(rebuilt)))}
    a = run_sequence(fmus, 3, True, n_ticks=30, params={"method": 0})
    b = run_sequence(again, 3, True, n_ticks=30, params={"method": 0})
    np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-12)
