"""The generic FMI layer (fmu_src/fmi/) through fmpy's low-level API, FMI 2.0 and FMI 3.0: call
sequences, value checks, independence of instances, reset, FMU state and serialization on the
built plant FMU; the sample-clock semantics on a tiny clocked test model
(tests/fmu_models/clocked)."""

from __future__ import annotations

import math

import pytest
from fmi_helpers import FMICallException, LowLevelFmu

from robotfmu.description import load_robot

VERSIONS = (2, 3)
PUMA = load_robot("puma560")


def step_fn(v: int) -> str:
    return "fmi3DoStep" if v == 3 else "fmi2DoStep"


@pytest.fixture(params=VERSIONS, ids=lambda v: f"fmi{v}")
def plant(request, plant_fmu_paths):
    fmu = LowLevelFmu(plant_fmu_paths[request.param])
    yield fmu
    fmu.free()


def error_message(fmu: LowLevelFmu, call, *args) -> str:
    """Run ``call``; it must raise FMICallException with status Error; return the new log."""
    n = len(fmu.log)
    with pytest.raises(FMICallException) as exc:
        call(*args)
    assert exc.value.status == 3  # fmi2Error == fmi3Error == 3
    return "\n".join(m for _, m in fmu.log[n:])


# ---- call sequences -----------------------------------------------------------------------------
def test_do_step_before_initialization(plant):
    msg = error_message(plant, plant.do_step, 0.0, 0.01)
    assert f"{step_fn(plant.version)} called in Instantiated mode" in msg
    assert "allowed only in" in msg and "Step" in msg


def test_exit_initialization_before_enter(plant):
    msg = error_message(plant, plant.fmu.exitInitializationMode)
    assert "ExitInitializationMode called in Instantiated mode" in msg
    assert "allowed only in Initialization mode" in msg


def test_enter_initialization_twice_and_get_before_init(plant):
    msg = error_message(plant, plant.get, "q1")
    assert "called in Instantiated mode" in msg
    plant.enter_init()
    msg = error_message(plant, plant.fmu.enterInitializationMode)
    assert "EnterInitializationMode called in Initialization mode" in msg
    assert "allowed only in Instantiated mode" in msg


def test_step_after_terminate(plant):
    plant.initialize()
    plant.do_step(0.0, 0.01)
    plant.fmu.terminate()
    msg = error_message(plant, plant.do_step, 0.01, 0.01)
    assert "called in Terminated mode" in msg


def test_event_mode_needs_event_mode_used(plant_fmu_paths):
    fmu = LowLevelFmu(plant_fmu_paths[3])
    try:
        fmu.initialize()
        msg = error_message(fmu, fmu.fmu.enterEventMode)
        assert "eventModeUsed = false" in msg
        fmu.do_step(0.0, 0.01)  # the instance is still usable
    finally:
        fmu.free()


def test_null_instance_never_crashes(plant):
    if plant.version == 3:
        calls = [
            (plant.fmu.fmi3DoStep, (None, 0.0, 0.1, True, None, None, None, None)),
            (plant.fmu.fmi3ExitInitializationMode, (None,)),
            (plant.fmu.fmi3Reset, (None,)),
            (plant.fmu.fmi3GetFMUState, (None, None)),
        ]
        plant.fmu.fmi3FreeInstance(None)
    else:
        calls = [
            (plant.fmu.fmi2DoStep, (None, 0.0, 0.1, True)),
            (plant.fmu.fmi2ExitInitializationMode, (None,)),
            (plant.fmu.fmi2Reset, (None,)),
            (plant.fmu.fmi2GetFMUstate, (None, None)),
        ]
        plant.fmu.fmi2FreeInstance(None)
    for fn, args in calls:
        with pytest.raises(FMICallException):
            fn(*args)


def test_unsupported_entry_points_report(plant):
    plant.initialize()
    if plant.version == 3:
        msg = error_message(plant, plant.fmu.fmi3EnterContinuousTimeMode, plant.fmu.component)
    else:
        msg = error_message(plant, plant.fmu.fmi2CancelStep, plant.fmu.component)
    assert "is not supported by this FMU (" in msg


# ---- values -------------------------------------------------------------------------------------
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_input_rejected(plant, bad):
    plant.initialize()
    plant.set("V2", 3.0)
    msg = error_message(plant, plant.set, "V2", bad)
    assert f"V2 = {bad!r:s}".replace("nan", "nan") in msg.replace("-nan", "nan")
    assert "not a finite number" in msg
    assert plant.get("V2") == 3.0  # nothing applied
    plant.do_step(0.0, 0.01)  # and the instance goes on


def test_rejected_set_applies_nothing(plant):
    plant.initialize()
    vr = [plant.vr("V1"), plant.vr("V2")]
    setter = plant.fmu.setFloat64 if plant.version == 3 else plant.fmu.setReal
    msg = error_message(plant, setter, vr, [1.5, math.nan])
    assert "V2 = nan" in msg
    assert plant.get("V1") == 0.0


def test_output_cannot_be_set(plant):
    plant.initialize()
    msg = error_message(plant, plant.set, "q1", 0.5)
    assert "'q1'" in msg and "output" in msg and "cannot be set" in msg


def test_fixed_parameter_in_step_mode(plant):
    plant.initialize()
    msg = error_message(plant, plant.set, "R1", 3.0)
    assert "fixed parameter 'R1' cannot be set in" in msg and "Step" in msg
    assert plant.get("R1") == PUMA.resistance[0]


def test_tunable_parameter_in_step_mode(plant):
    plant.initialize()
    plant.set("rtol", 1e-6)
    plant.do_step(0.0, 0.01)
    assert plant.get("rtol") == 1e-6


@pytest.mark.parametrize(
    ("name", "value", "words"),
    [
        ("R1", -2.1, "R1 = -2.1000000000000001 is below its minimum"),
        ("R3", 0.0, "R3 = 0 is below its minimum"),
        ("rtol", -1e-6, "rtol = -9.9999999999999995e-07 is below its minimum"),
        ("atol", -1.0, "atol = -1 is below its minimum"),
        ("m2", -17.4, "m2 = -17.399999999999999 is below its minimum 0"),
        ("V_max4", 0.0, "V_max4 = 0 is below its minimum"),
    ],
)
def test_out_of_range_parameter(plant, name, value, words):
    plant.enter_init()
    msg = error_message(plant, plant.set, name, value)
    assert words in msg


def test_negative_encoder_counts(plant):
    plant.enter_init()
    msg = error_message(plant, plant.set, "enc_counts", -5)
    assert "enc_counts = -5 is below its minimum 0" in msg


def test_type_mismatch(plant):
    plant.initialize()
    vr = [plant.vr("q1")]
    getter = plant.fmu.getInt32 if plant.version == 3 else plant.fmu.getInteger
    msg = error_message(plant, getter, vr)
    assert "variable 'q1'" in msg and "is of type" in msg
    msg = error_message(plant, plant.fmu.getBoolean, [10**6])
    assert "value reference 1000000 does not exist" in msg


# ---- communication points -----------------------------------------------------------------------
def test_non_monotonic_communication_point(plant):
    plant.initialize()
    plant.do_step(0.0, 0.01)
    msg = error_message(plant, plant.do_step, 0.0, 0.01)
    assert "currentCommunicationPoint = 0 differs from the FMU's time 0.01" in msg
    msg = error_message(plant, plant.do_step, 0.5, 0.01)
    assert "currentCommunicationPoint = 0.5 differs" in msg
    plant.do_step(0.01, 0.01)  # the right point still works


@pytest.mark.parametrize("h", [-0.01, 0.0, math.nan])
def test_bad_step_size(plant, h):
    plant.initialize()
    msg = error_message(plant, plant.do_step, 0.0, h)
    assert "communicationStepSize = " in msg and "must be finite and > 0" in msg


def test_start_time_other_than_zero(plant):
    plant.initialize(start_time=2.5)
    plant.do_step(2.5, 0.01)
    msg = error_message(plant, plant.do_step, 0.0, 0.01)
    assert "FMU's time 2.5099999999999998" in msg or "FMU's time 2.51" in msg


# ---- instances, reset, state --------------------------------------------------------------------
OUTS = [f"{f}{j + 1}" for f in ("q", "qd", "i", "tau") for j in range(PUMA.n)]


def run(fmu: LowLevelFmu, volts: list[float], steps: int, h: float = 0.01, t0: float = 0.0):
    for j, v in enumerate(volts):
        fmu.set(f"V{j + 1}", v)
    rows = []
    t = t0
    for k in range(steps):
        fmu.do_step(t, h)
        t = t0 + (k + 1) * h
        rows.append(fmu.get_many(OUTS))
    return rows


@pytest.mark.parametrize("version", VERSIONS)
def test_two_instances_are_independent(plant_fmu_paths, version):
    a = LowLevelFmu(plant_fmu_paths[version], name="a")
    b = LowLevelFmu(plant_fmu_paths[version], name="b")
    c = LowLevelFmu(plant_fmu_paths[version], name="c")
    try:
        for f in (a, b, c):
            f.initialize()
        volts = [1.0, -2.0, 3.0, 0.5, -0.5, 0.25]
        # interleaved: a and c get the same inputs, b others
        for j, v in enumerate(volts):
            a.set(f"V{j + 1}", v)
            b.set(f"V{j + 1}", -v)
            c.set(f"V{j + 1}", v)
        ra, rb, rc = [], [], []
        for k in range(10):
            t = k * 0.01
            a.do_step(t, 0.01)
            b.do_step(t, 0.01)
            c.do_step(t, 0.01)
            ra.append(a.get_many(OUTS))
            rb.append(b.get_many(OUTS))
            rc.append(c.get_many(OUTS))
        assert ra == rc  # bit for bit
        assert ra != rb
        assert ra[-1][0] != 0.0
    finally:
        for f in (a, b, c):
            f.free()


def test_reset_returns_to_start_values(plant):
    plant.enter_init()
    plant.set("q_start2", 0.3)
    plant.set("rtol", 1e-6)
    plant.fmu.exitInitializationMode()
    first = run(plant, [2.0] * PUMA.n, 5)
    plant.fmu.reset()
    plant.enter_init()
    # parameters are back at their start values (the description's)
    assert plant.get("q_start2") == 0.0
    assert plant.get("rtol") == float(plant.vars["rtol"].start)
    assert plant.get("R2") == PUMA.resistance[1]
    assert plant.get("V1") == 0.0
    plant.set("q_start2", 0.3)
    plant.set("rtol", 1e-6)
    plant.fmu.exitInitializationMode()
    assert run(plant, [2.0] * PUMA.n, 5) == first


def test_fmu_state_round_trip(plant):
    plant.initialize()
    run(plant, [4.0, -3.0, 2.0, 1.0, 0.5, -1.0], 7)
    state = plant.fmu.getFMUState()
    t1 = 0.07
    after = run(plant, [1.0, 1.0, -1.0, 0.0, 0.0, 2.0], 6, t0=t1)
    plant.fmu.setFMUState(state)
    again = run(plant, [1.0, 1.0, -1.0, 0.0, 0.0, 2.0], 6, t0=t1)
    assert again == after  # bit for bit
    plant.fmu.freeFMUState(state)


def test_serialized_state_into_another_instance(plant_fmu_paths):
    for version in VERSIONS:
        a = LowLevelFmu(plant_fmu_paths[version], name="a")
        b = LowLevelFmu(plant_fmu_paths[version], name="b")
        try:
            a.initialize()
            b.initialize()
            run(a, [4.0, -3.0, 2.0, 1.0, 0.5, -1.0], 5)
            state = a.fmu.getFMUState()
            blob = a.fmu.serializeFMUState(state)
            after = run(a, [0.0] * PUMA.n, 4, t0=0.05)
            sb = b.fmu.deserializeFMUState(blob)
            b.fmu.setFMUState(sb)
            assert b.get("time") == pytest.approx(0.05, abs=1e-15)
            assert run(b, [0.0] * PUMA.n, 4, t0=0.05) == after
            # corrupted: a changed token or a truncated blob is refused with a message
            bad = bytearray(blob)
            bad[40] ^= 0xFF
            msg = error_message(b, b.fmu.deserializeFMUState, bytes(bad))
            assert "different FMU" in msg
            msg = error_message(b, b.fmu.deserializeFMUState, blob[:-8])
            assert "bytes" in msg
            msg = error_message(b, b.fmu.deserializeFMUState, b"hello world, not a state")
            assert "not a serialized robotfmu FMU state" in msg
            a.fmu.freeFMUState(state)
            b.fmu.freeFMUState(sb)
        finally:
            a.free()
            b.free()


@pytest.mark.parametrize("version", VERSIONS)
def test_model_error_puts_instance_in_error_mode(clocked_test_fmu_paths, version):
    """A failure reported by the model (not a rejected argument) enters Error mode: doStep is
    then refused, get still works, reset recovers."""
    g = LowLevelFmu(clocked_test_fmu_paths[version])
    try:
        g.initialize()
        g.set("u", 99.0)
        msg = error_message(g, g.do_step, 0.0, 0.01)
        assert "u = 99: the test model fails its step" in msg
        msg = error_message(g, g.do_step, 0.0, 0.01)
        assert "called in Error mode" in msg
        assert g.get("u") == 99.0
        g.fmu.reset()
        g.initialize()
        g.do_step(0.0, 0.01)
        assert g.get("ticks") == 1
    finally:
        g.free()


# ---- the sample clock (tiny clocked test model) --------------------------------------------------
@pytest.fixture
def clocked3(clocked_test_fmu_paths):
    made = []

    def make(**kw):
        f = LowLevelFmu(clocked_test_fmu_paths[3], **kw)
        made.append(f)
        return f

    yield make
    for f in made:
        f.free()


def tick(fmu: LowLevelFmu, u: float) -> float:
    """One clock tick in Event Mode: activate, set u, read y, update."""
    fmu.fmu.setClock([fmu.vr("sample")], [True])
    fmu.set("u", u)
    y = fmu.get("y")
    fmu.fmu.updateDiscreteStates()
    return y


def test_clock_driven_sequence(clocked3):
    f = clocked3(event_mode=True)
    f.initialize()  # -> Event Mode at t0 (eventModeUsed)
    msg = error_message(f, f.get, "y")
    assert "clocked variable 'y' can be read only while clock 'sample' is active" in msg
    ys = []
    for k, u in enumerate([1.0, 2.0, 4.0, 8.0]):
        if k > 0:
            f.fmu.enterEventMode()
        ys.append(tick(f, u))
        assert f.get("ticks") == k + 1
        assert f.get("t_last") == pytest.approx(k * 0.01, abs=1e-15)
        f.fmu.enterStepMode()
        f.do_step(k * 0.01, 0.01)
    assert ys == [1.0, 3.0, 7.0, 15.0]
    assert f.get("x") == pytest.approx(0.01 * 15.0, rel=1e-14)


def test_clock_errors(clocked3):
    f = clocked3(event_mode=True)
    f.enter_init()
    msg = error_message(f, f.fmu.setClock, [f.vr("sample")], [True])
    assert "fmi3SetClock called in Initialization mode; allowed only in Event mode" in msg
    f.fmu.exitInitializationMode()
    f.fmu.setClock([f.vr("sample")], [True])
    f.set("u", 1.0)
    msg = error_message(f, f.fmu.enterStepMode)
    assert "clock 'sample' is still active" in msg
    f.fmu.updateDiscreteStates()
    msg = error_message(f, f.set, "u", 2.0)
    assert "clocked variable 'u' can be set only while clock 'sample' is active" in msg
    f.fmu.enterStepMode()
    msg = error_message(f, f.fmu.setClock, [f.vr("sample")], [True])
    assert "fmi3SetClock called in Step mode" in msg
    # a step that ends off the tick grid; activating the clock there is refused
    f.do_step(0.0, 0.005)
    f.fmu.enterEventMode()
    msg = error_message(f, f.fmu.setClock, [f.vr("sample")], [True])
    assert "not a tick" in msg
    msg = error_message(f, f.fmu.setClock, [f.vr("u")], [True])
    assert "is not a clock" in msg


def test_clock_ticks_once_per_instant(clocked3):
    f = clocked3(event_mode=True)
    f.initialize()
    tick(f, 1.0)
    msg = error_message(f, f.fmu.setClock, [f.vr("sample")], [True])
    assert "clock 'sample' already ticked at t = 0" in msg and "next tick is at t = 0.01" in msg
    # deactivating an active tick drops it uncommitted
    f.fmu.enterStepMode()
    f.do_step(0.0, 0.01)
    f.fmu.enterEventMode()
    f.fmu.setClock([f.vr("sample")], [True])
    f.set("u", 5.0)
    f.fmu.setClock([f.vr("sample")], [False])
    f.fmu.updateDiscreteStates()
    assert f.get("ticks") == 1
    assert tick(f, 2.0) == 3.0  # tick 1 again, acc = 1 from tick 0


def test_interval_decimal(clocked3):
    from ctypes import c_double, c_int, c_uint

    f = clocked3(event_mode=True)
    f.enter_init()
    vr = (c_uint * 1)(f.vr("sample"))
    intervals, qualifiers = (c_double * 1)(), (c_int * 1)()
    f.fmu.fmi3GetIntervalDecimal(f.fmu.component, vr, 1, intervals, qualifiers)
    assert intervals[0] == 0.01 and qualifiers[0] == 1  # fmi3IntervalUnchanged
    shifts = (c_double * 1)(7.0)
    f.fmu.fmi3GetShiftDecimal(f.fmu.component, vr, 1, shifts)
    assert shifts[0] == 0.0
    f.fmu.setIntervalDecimal(vr, (c_double * 1)(0.02))
    assert f.get("T_s") == 0.02
    f.fmu.exitInitializationMode()
    f.fmu.fmi3GetIntervalDecimal(f.fmu.component, vr, 1, intervals, qualifiers)
    assert intervals[0] == 0.02
    msg = error_message(f, f.fmu.setIntervalDecimal, vr, (c_double * 1)(0.05))
    assert "fmi3SetIntervalDecimal called in Event mode" in msg
    tick(f, 1.0)
    f.fmu.enterStepMode()
    f.do_step(0.0, 0.02)
    f.fmu.enterEventMode()
    tick(f, 1.0)  # t = 0.02 is a tick with T_s = 0.02
    assert f.get("ticks") == 2


def test_early_return_at_tick(clocked3):
    f = clocked3(event_mode=True, early_return=True)
    f.initialize()
    tick(f, 1.0)
    f.fmu.enterStepMode()
    event, terminate, early, last = f.do_step(0.0, 0.025)
    assert event and early and not terminate
    assert last == pytest.approx(0.01, abs=1e-15)
    assert f.get("x") == pytest.approx(0.01, rel=1e-14)
    f.fmu.enterEventMode()
    tick(f, 1.0)


def test_step_over_tick_warns_without_early_return(clocked3):
    f = clocked3(event_mode=True)
    f.initialize()
    tick(f, 1.0)
    f.fmu.enterStepMode()
    n = len(f.log)
    f.do_step(0.0, 0.025)
    assert any(s == 1 and "steps over the tick" in m for s, m in f.log[n:])


def internal_run(fmu: LowLevelFmu, inputs: list[float], h: float, n_steps: int):
    """A clock-unaware master: set u at each communication point, read y, step."""
    fmu.initialize()
    ys = []
    t = 0.0
    for k in range(n_steps):
        t = k * h
        fmu.set("u", inputs[k])
        ys.append((fmu.get("y"), fmu.get("ticks")))
        fmu.do_step(t, h)
    return ys


@pytest.mark.parametrize("version", VERSIONS)
def test_internal_sampling_equals_clock_driven(clocked_test_fmu_paths, clocked3, version):
    """With h = T_s a clock-unaware master (eventModeUsed = false / FMI 2) sees exactly the
    clock-driven outputs."""
    inputs = [1.0, -2.0, 0.5, 3.0, 0.0, 7.0, -1.0, 2.0]
    f = clocked3(event_mode=True)
    f.initialize()
    expected = []
    for k, u in enumerate(inputs):
        if k > 0:
            f.fmu.enterEventMode()
        expected.append(tick(f, u))
        f.fmu.enterStepMode()
        f.do_step(k * 0.01, 0.01)
    g = LowLevelFmu(clocked_test_fmu_paths[version])
    try:
        got = internal_run(g, inputs, 0.01, len(inputs))
        assert [y for y, _ in got] == expected
        assert [n for _, n in got] == list(range(len(inputs)))  # commit happens in doStep
        assert g.get("ticks") == len(inputs)
        assert g.get("x") == f.get("x")
    finally:
        g.free()


@pytest.mark.parametrize("version", VERSIONS)
def test_internal_sampling_with_long_steps(clocked_test_fmu_paths, version):
    """Steps of 2.5 T_s: ticks strictly inside a step are evaluated with the held input; a tick
    at the end of a step stays pending for the next get."""
    g = LowLevelFmu(clocked_test_fmu_paths[version])
    try:
        g.initialize()
        g.set("u", 1.0)
        assert g.get("y") == 1.0  # tick 0 at t = 0 is pending, evaluated lazily
        g.do_step(0.0, 0.025)  # commits ticks 0, 1, 2 (t = 0, 0.01, 0.02)
        assert g.get("ticks") == 3
        assert g.get("t_last") == pytest.approx(0.02, abs=1e-15)
        assert g.get("y") == 3.0  # tick 2 output: u + acc(2 ticks)
        g.do_step(0.025, 0.005)  # ends at the tick t = 0.03: pending, not committed
        assert g.get("ticks") == 3
        g.set("u", 10.0)
        assert g.get("y") == 13.0  # evaluated at t = 0.03 with the input set now
        g.do_step(0.03, 0.001)
        assert g.get("ticks") == 4
        assert g.get("t_last") == pytest.approx(0.03, abs=1e-15)
        assert g.get("x") == pytest.approx(0.03 * 1.0 + 0.001 * 10.0, rel=1e-13)
    finally:
        g.free()


def test_clocked_model_check_value(clocked_test_fmu_paths):
    g = LowLevelFmu(clocked_test_fmu_paths[2])
    try:
        g.initialize()
        msg = error_message(g, g.set, "u", 13.0)
        assert "u = 13: unlucky input refused by the model" in msg
    finally:
        g.free()


def test_clocked_fmu_state_round_trip(clocked3):
    f = clocked3(event_mode=True)
    f.initialize()
    tick(f, 1.0)
    f.fmu.enterStepMode()
    f.do_step(0.0, 0.01)
    f.fmu.enterEventMode()
    f.fmu.setClock([f.vr("sample")], [True])
    f.set("u", 2.0)
    state = f.fmu.getFMUState()  # inside an active tick
    blob = f.fmu.serializeFMUState(state)
    y1 = f.get("y")
    f.fmu.updateDiscreteStates()
    s2 = f.fmu.deserializeFMUState(blob)
    f.fmu.setFMUState(s2)
    assert f.get("ticks") == 1  # back before the commit, clock active
    assert f.get("y") == y1 == 3.0
    f.fmu.updateDiscreteStates()
    assert f.get("ticks") == 2


# ---- standards review: call sequences, status information, logging (FMI 2.0.4 / FMI 3.0) -----
def test_event_mode_used_needs_has_event_mode(plant_fmu_paths):
    """FMI 3.0 fmi3InstantiateCoSimulation: eventModeUsed may only be true if hasEventMode is
    true (the plant has no clock and no Event Mode), otherwise the FMU must raise an error."""
    fmu = LowLevelFmu(plant_fmu_paths[3], event_mode=True, instantiate=False)
    with pytest.raises(Exception, match="[Ff]ailed to instantiate"):
        fmu.instantiate()
    assert fmu.log == [(3, _NO_EVENT_MODE)]
    fmu.fmu.freeLibrary()


_NO_EVENT_MODE = (
    "fmi3InstantiateCoSimulation: eventModeUsed = true, but this FMU has no Event Mode "
    "(hasEventMode = false in modelDescription.xml)"
)


def test_terminate_only_after_exit_initialization(plant):
    """fmi*Terminate belongs to the Initialized super state (FMI 3.0) / slaveInitialized (FMI
    2.0): not allowed in Instantiated or Initialization Mode."""
    name = "fmi3Terminate" if plant.version == 3 else "fmi2Terminate"
    msg = error_message(plant, plant.fmu.terminate)
    assert f"{name} called in Instantiated mode" in msg
    plant.enter_init()
    msg = error_message(plant, plant.fmu.terminate)
    assert f"{name} called in Initialization mode; allowed only in" in msg
    plant.fmu.exitInitializationMode()  # the rejected call left the instance usable
    plant.do_step(0.0, 0.01)
    plant.fmu.terminate()
    assert plant.get("time") == 0.01  # Terminated: final values still readable
    plant.fmu.reset()  # and reset from Terminated gives a fresh instance
    plant.initialize()
    plant.do_step(0.0, 0.01)


def test_do_step_beyond_stop_time_is_an_error(plant):
    """FMI 3.0 fmi3EnterInitializationMode / FMI 2.0 fmi2SetupExperiment: if the importer tries
    to compute past stopTime, the FMU has to return Error."""
    plant.enter_init(stop_time=0.03)
    plant.fmu.exitInitializationMode()
    for k in range(3):
        plant.do_step(k * 0.01, 0.01)  # the last step ends at 0.03 (within rounding): fine
    msg = error_message(plant, plant.do_step, 0.03, 0.01)
    assert "t + h = 0.040000000000000001 is beyond stopTime = 0.029999999999999999" in msg
    assert plant.get("time") == pytest.approx(0.03, abs=1e-15)


def test_fmi2_status_not_available_is_discard(plant_fmu_paths):
    """FMI 2.0 section 2.1.3: fmi2Discard "is returned also if the slave is not able to return
    the required status information"; fmi2LastSuccessfulTime and fmi2Terminated are given."""
    from ctypes import byref, c_double, c_int

    fmu = LowLevelFmu(plant_fmu_paths[2])
    try:
        fmu.initialize()
        fmu.do_step(0.0, 0.01)
        c = fmu.fmu.component
        t, flag, value = c_double(), c_int(7), c_int()
        fmu.fmu.fmi2GetRealStatus(c, 2, byref(t))  # fmi2LastSuccessfulTime
        fmu.fmu.fmi2GetBooleanStatus(c, 3, byref(flag))  # fmi2Terminated
        assert (t.value, flag.value) == (0.01, 0)
        for fn, kind, out in (
            (fmu.fmu.fmi2GetStatus, 0, value),  # fmi2DoStepStatus
            (fmu.fmu.fmi2GetIntegerStatus, 0, value),
            (fmu.fmu.fmi2GetRealStatus, 0, t),
            (fmu.fmu.fmi2GetBooleanStatus, 2, flag),
        ):
            n = len(fmu.log)
            with pytest.raises(FMICallException) as exc:
                fn(c, kind, byref(out))
            assert exc.value.status == 2  # fmi2Discard, not fmi2Error
            assert fmu.log[n:][0][0] == 2 and "is not available from this FMU" in fmu.log[n][1]
        fmu.do_step(0.01, 0.01)  # Discard left the instance as it was
    finally:
        fmu.free()


def test_get_clock_with_null_values_is_an_error(clocked3):
    """fmi3GetClock with nValueReferences = 1 and values = NULL: Error with a message (it used
    to write through the NULL pointer)."""
    from ctypes import c_uint

    f = clocked3(event_mode=True)
    f.initialize()
    vr = (c_uint * 1)(f.vr("sample"))
    msg = error_message(f, f.fmu.fmi3GetClock, f.fmu.component, vr, 1, None)
    assert msg == "fmi3GetClock: values is NULL"
    assert f.fmu.getClock([f.vr("sample")]) == [False]  # still usable


def test_set_clock_on_fmu_without_clock(plant_fmu_paths):
    """fmi3SetClock on the plant (no clock, never in Event Mode): a logged call-sequence error,
    and a value reference that is no clock is named."""
    fmu = LowLevelFmu(plant_fmu_paths[3])
    try:
        fmu.initialize()
        msg = error_message(fmu, fmu.fmu.setClock, [], [])
        assert msg == "fmi3SetClock called in Step mode; allowed only in Event mode"
        msg = error_message(fmu, fmu.fmu.setClock, [fmu.vr("q1")], [True])
        assert "value reference 7 ('q1') is not a clock" in msg
    finally:
        fmu.free()


def test_set_debug_logging_honours_and_checks_categories(plant):
    """fmi*SetDebugLogging: exactly the <LogCategories> of modelDescription.xml are accepted; an
    unknown one is an error naming it; a category switched off is not logged."""
    names = [c.name for c in plant.md.logCategories]
    assert names == ["logStatusWarning", "logStatusDiscard", "logStatusError"]
    plant.fmu.setDebugLogging(True, names)
    msg = error_message(plant, plant.fmu.setDebugLogging, True, ["logStatusError", "logEvents"])
    assert "unknown log category 'logEvents'" in msg
    plant.initialize()
    plant.fmu.setDebugLogging(False, ["logStatusError"])
    n = len(plant.log)
    with pytest.raises(FMICallException) as exc:
        plant.set("q1", 0.5)  # an output: still refused ...
    assert exc.value.status == 3 and len(plant.log) == n  # ... but not logged
    plant.fmu.setDebugLogging(True, ["logStatusError"])
    msg = error_message(plant, plant.set, "q1", 0.5)
    assert "'q1'" in msg and "cannot be set" in msg


def test_null_pointers_and_sizes_on_get_and_set(plant):
    """Every get/set: nValueReferences = 0 is a no-op (NULL arrays allowed), a NULL array with
    nValueReferences > 0 and (FMI 3) nValues != nValueReferences are errors with a message; the
    String/Binary functions of an FMU without such variables name the variable's type."""
    from ctypes import c_char_p, c_double, c_size_t, c_uint

    plant.initialize()
    c, f = plant.fmu.component, plant.fmu
    vr = (c_uint * 1)(plant.vr("q1"))
    two, text = (c_double * 2)(), (c_char_p * 1)()
    if plant.version == 3:
        f.fmi3GetFloat64(c, None, 0, None, 0)
        f.fmi3SetFloat64(c, None, 0, None, 0)
        f.fmi3GetString(c, None, 0, None, 0)
        msg = error_message(plant, f.fmi3GetFloat64, c, vr, 1, two, 2)
        assert "nValues = 2 differs from nValueReferences = 1" in msg
        msg = error_message(plant, f.fmi3SetFloat64, c, None, 1, two, 1)
        assert "NULL array argument with 1 value references" in msg
        msg = error_message(plant, f.fmi3GetString, c, vr, 1, text, 1)
        assert "variable 'q1' (vr 7) is of type Float64, not String" in msg
        msg = error_message(plant, f.fmi3GetBinary, c, vr, 1, (c_size_t * 1)(), None, 1)
        assert "variable 'q1' (vr 7) is of type Float64, not Binary" in msg
    else:
        f.fmi2GetReal(c, None, 0, None)
        f.fmi2SetReal(c, None, 0, None)
        f.fmi2GetString(c, None, 0, None)
        msg = error_message(plant, f.fmi2GetReal, c, vr, 1, None)
        assert "NULL array argument with 1 value references" in msg
        msg = error_message(plant, f.fmi2GetString, c, None, 1, text)
        assert msg == "fmi2GetString: valueReferences is NULL with 1 values"
        msg = error_message(plant, f.fmi2SetString, c, vr, 1, text)
        assert "variable 'q1' (vr 7) is of type Real, not String" in msg
    plant.do_step(0.0, 0.01)  # none of it changed the instance
