"""The native stepping engine (robotfmu.master.engine_native, a C loop over the FMUs' own
entry points) equals the python engine bit for bit, in every recorded variable: FMI 3 and FMI 2
pairs, every controller method and law, delay 0 and 1, same-step and Jacobi exchange, the PD
test controller, record_every > 1, runs ended by an FMU's terminateSimulation, FMU errors mid
run (the same CoSimulationError). Ctrl-C stops a native run cleanly; without a compiler
engine="auto" falls back to python and says why, engine="native" refuses.
"""

from __future__ import annotations

import dataclasses
import gc
import json
import os
import signal
import subprocess
import sys
import threading

import numpy as np
import pytest
from cosim_helpers import assert_same_run, paper_pair, quiet_run
from master_fakes import install_fakes

from robotfmu.design.discretize import METHODS
from robotfmu.master import (
    ConfigurationError,
    CoSimulation,
    CoSimulationError,
    CoSimulationWarning,
    cosimulate,
    engine_native,
)

ENGINES = ("python", "native")
EXCHANGES = ("same-step", "jacobi")


@pytest.fixture(scope="module")
def native():
    reason = engine_native.kernel_obstacle()
    if reason is not None:
        pytest.skip(f"native kernel unavailable: {reason}")


def _both(run, **kw):
    """{engine: result} of the same run on both engines (checked to be what was asked)."""
    out = {e: quiet_run(run, engine=e, **kw) for e in ENGINES}
    assert out["native"].engine == "native", out["native"].engine_reason
    assert out["python"].engine == "python"
    return out


@pytest.mark.parametrize("vp, vc", [(3, 3), (2, 2), (3, 2)])
def test_native_equals_python_paper_pair(built_fmus, native, vp, vc):
    """Every output of both FMUs, over 0.3 s: every method, the PID law, measured velocity,
    delay 0 and 1, both exchange schemes; one session for all (reset between runs)."""
    fmus = built_fmus("puma560")
    sim = paper_pair(fmus[("plant", vp)], fmus[("controller", vc)], stop=0.3)
    cases = [{"method": m, "delay": d} for m in range(len(METHODS)) for d in (0, 1)]
    cases += [{"law": 1, "delay": 0}, {"velocity_source": 1, "delay": 1}]
    with sim.session() as s:
        for cv in cases:
            for exchange in EXCHANGES:
                r = _both(s.run, start_values={"controller": cv}, exchange=exchange)
                assert_same_run(r["python"], r["native"], f"{cv}, {exchange}")
                assert r["native"].exchange == exchange
        assert np.ptp(r["native"]["plant.q2"]) > 1e-4  # the arm moves
        # Jacobi without the initial exchange, record_every > 1, non-outputs recorded
        record = ["plant.q1", "plant.V1", "controller.q1", "controller.Kp", "controller.V1"]
        for kw in (
            {"exchange": "jacobi", "initial_exchange": False},
            {"record_every": 7, "record": record},
            {"record_every": 30, "exchange": "jacobi", "record": record},
        ):
            r = _both(s.run, **kw)
            assert_same_run(r["python"], r["native"], str(kw))
    assert len(r["native"]) == 2 and r["native"].n_ticks == 31  # t = 0 and the last tick
    assert len(_both(sim.run, record_every=7)["native"].time) == 6  # k = 0, 7, 14, 21, 28, 30
    np.testing.assert_array_equal(r["native"]["controller.Kp"], [1000.0, 1000.0])


def test_jacobi_differs_from_same_step(built_fmus, native):
    """The two exchange schemes are different runs (delay 0): the comparison above is not
    between two names for one thing."""
    fmus = built_fmus("puma560")
    sim = paper_pair(fmus[("plant", 3)], fmus[("controller", 3)], stop=0.3, delay=0)
    with sim.session() as s:
        same = quiet_run(s.run, record=["plant.q2", "controller.V2"])
        jac = quiet_run(s.run, record=["plant.q2", "controller.V2"], exchange="jacobi")
    # V(t_k) from q(t_k) or from q(t_{k-1}); equal while the arm still rests (k = 0, 1)
    assert np.all(same["controller.V2"][2:] != jac["controller.V2"][2:])
    assert np.abs(same["plant.q2"] - jac["plant.q2"]).max() > 1e-6


def test_native_equals_python_pd_joint(built_fmus, pd_fmu_paths, native):
    plants = built_fmus.kind("puma560", "plant")
    goal = {f"q_goal{j}": 0.1 * j for j in range(1, 7)}
    for version in (3, 2):
        sim = CoSimulation(step_size=0.01, stop_time=0.3)
        sim.add_fmu("plant", plants[version])
        sim.add_fmu("controller", pd_fmu_paths[version], start_values=goal)
        sim.connect_by_name("plant", "controller")
        sim.connect_by_name("controller", "plant")
        with sim.session() as s:
            for exchange in EXCHANGES:
                r = _both(s.run, exchange=exchange, strict=True)
                assert_same_run(r["python"], r["native"], f"FMI {version}, {exchange}")
        assert r["native"]["controller.ticks"][-1] == 30  # committed before t_30 is read
        assert np.ptp(r["native"]["plant.q6"]) > 1e-3


@pytest.mark.parametrize(
    "stop, expected_by, n_ticks",
    [
        ({"x_stop": 0.05}, "a (fmi3DoStep at t = 0.02 s)", 3),  # x = 2 t >= 0.05 at t = 0.03
        ({"y_stop": 7.0}, "a (fmi3UpdateDiscreteStates at t = 0.03 s)", 4),  # y_k = 2 (k + 1)
    ],
)
def test_terminate_simulation_native_equals_python(
    clocked_test_fmu_paths, native, stop, expected_by, n_ticks
):
    sim = CoSimulation(step_size=0.01, stop_time=0.1)
    sim.add_fmu("a", clocked_test_fmu_paths[3], start_values={"u": 2.0} | stop)
    r = {}
    for e in ENGINES:
        with pytest.warns(CoSimulationWarning, match=r"stopped early by a \(fmi3"):
            r[e] = sim.run(engine=e, strict=True)
    assert_same_run(r["python"], r["native"])
    assert r["native"].terminated_by == expected_by and r["native"].n_ticks == n_ticks
    assert len(r["native"]) == n_ticks and r["native"].engine == "native"


@pytest.mark.parametrize("version", [3, 2])
@pytest.mark.parametrize("u, where", [(6.5, "set"), (99.0, "doStep")])
def test_fmu_error_mid_run_native_equals_python(clocked_test_fmu_paths, native, version, u, where):
    """src.y = 6.5 (k + 1) reaches 13 at k = 1, which dst refuses (a set); u = 99 fails the
    first doStep. Same error from both engines: FMU, function, time, status, message, log; the
    FMUs are freed (they run again in this process)."""
    path = clocked_test_fmu_paths[version]
    fmus, conns = {"src": path, "dst": path}, [("src.y", "dst.u")]
    errors, seen = {}, {}
    for e in ENGINES:
        seen[e] = []
        with pytest.raises(CoSimulationError) as exc:
            cosimulate(
                fmus,
                conns,
                0.01,
                0.1,
                start_values={"src": {"u": u}},
                strict=True,
                engine=e,
                logger=seen[e].append,
            )
        errors[e] = exc.value
    a, b = errors["python"], errors["native"]
    assert (str(a), a.instance, a.function, a.time, a.status, a.log) == (
        str(b),
        b.instance,
        b.function,
        b.time,
        b.status,
        b.log,
    )
    fn = {("set", 2): "fmi2SetReal", ("set", 3): "fmi3SetFloat64"}.get((where, version))
    fn = fn or f"fmi{version}DoStep"
    assert b.function == fn and b.status == 3
    assert (b.instance, b.time) == (("dst", 0.01) if where == "set" else ("src", 0.0))
    assert b.log and ("unlucky input" in b.log[-1] or "fails its step" in b.log[-1])
    assert [str(x) for x in seen["native"]] == [str(x) for x in seen["python"]] != []
    ok = cosimulate(fmus, conns, 0.01, 0.1, start_values={"src": {"u": 1.0}}, engine="native")
    np.testing.assert_array_equal(ok["dst.y"][:3], [1.0, 3.0, 6.0])


def test_ctrl_c_stops_a_native_run_cleanly(built_fmus, native, monkeypatch):
    """SIGINT during a long native run: KeyboardInterrupt at the end of the chunk it came in
    (the kernel returns every CHUNK_SECONDS), FMUs terminated, the session usable afterwards,
    everything freed at the end. Deterministic: the signal is sent to the main thread from
    within the second chunk's call (a wrapper around the kernel's entry) and has surely arrived
    by the third; the number of chunks counted, not the wall time, shows that the run stopped
    there and not at t = 3000 s. The test's own SIGINT handler (what Python's default one does:
    raise KeyboardInterrupt, and count the calls) and no cyclic garbage collection during the
    run: what another test of the worker left behind (a handler, a finalizer run in the window,
    which would swallow the exception) cannot take the signal."""
    plant = built_fmus.kind("puma560", "plant")[3]
    sim = CoSimulation(step_size=0.01, stop_time=3000.0)  # ~3e5 steps: many chunks
    sim.add_fmu("plant", plant, start_values={f"V{j}": 0.0 for j in range(1, 7)})
    real = engine_native.kernel_library()
    chunks, handled = [], []
    main = threading.main_thread().ident
    sender = threading.Thread(target=signal.pthread_kill, args=(main, signal.SIGINT))

    def on_sigint(signum, frame):
        handled.append(len(chunks))
        raise KeyboardInterrupt

    class Kernel:  # the real kernel, with SIGINT sent while the second chunk is being called
        def __getattr__(self, name):
            return getattr(real, name)

        def rk_run(self, run, seconds):
            chunks.append(seconds)
            if len(chunks) == 2:  # sent while the kernel runs (ctypes releases the GIL) ...
                sender.start()
            elif len(chunks) == 3:  # ... and by the third call surely (the join sees it)
                sender.join()
            return real.rk_run(run, seconds)

    with sim.session() as s:
        s.run(stop_time=0.1, strict=True)  # warm: load, compile, page in
        monkeypatch.setattr(engine_native, "kernel_library", lambda *a, **k: Kernel())
        previous = signal.signal(signal.SIGINT, on_sigint)
        gc_was_on = gc.isenabled()
        gc.disable()
        try:
            with pytest.raises(KeyboardInterrupt):
                s.run(strict=True, record=["plant.q2"], engine="native")
        finally:
            signal.signal(signal.SIGINT, previous)
            if gc_was_on:
                gc.enable()
        assert len(handled) == 1 and handled[0] in (2, 3), (handled, len(chunks))
        assert len(chunks) in (2, 3)  # stopped at the signal, not after 3000 s of chunks
        monkeypatch.undo()
        r = s.run(stop_time=0.1, strict=True, engine="native")
        assert r.n_ticks == 11
    assert sim.active_instances == []


def test_engine_choice_and_reasons(built_fmus, native, tmp_path, monkeypatch):
    plant = built_fmus.kind("puma560", "plant")[3]
    sim = CoSimulation(step_size=0.01, stop_time=0.05)
    sim.add_fmu("plant", plant, start_values={f"V{j}": 0.5 for j in range(1, 7)})
    assert sim.run().engine == "native" and sim.run().engine_reason is None
    r = sim.run(step_callback=lambda k, t: None)
    assert (r.engine, r.engine_reason) == ("python", "step_callback needs the python engine")
    assert sim.run(fmi_call_logger=True).engine_reason == "fmi_call_logger needs the python engine"
    assert sim.run(profile=True).engine == "python"
    tm = sim.run(engine="native", profile=True).timing  # timed in C
    assert set(tm) >= {"loop_total", "fmu_total", "do_step:plant", "fmu:plant"}
    assert 0 < tm["do_step:plant"] <= tm["fmu:plant"] <= tm["fmu_total"] <= tm["loop_total"]
    with pytest.raises(ConfigurationError, match="step_callback needs engine='python'"):
        sim.run(engine="native", step_callback=lambda k, t: None)
    with pytest.raises(ConfigurationError, match="fmi_call_logger needs engine='python'"):
        sim.run(engine="native", fmi_call_logger=True)
    with pytest.raises(ConfigurationError, match="engine = 'c': must be one of 'auto', 'native'"):
        sim.run(engine="c")
    with pytest.raises(ConfigurationError, match="exchange = 'gauss-seidel': must be one of"):
        sim.run(exchange="gauss-seidel")
    with pytest.raises(ConfigurationError, match="initial_exchange=False applies to exchange="):
        sim.run(initial_exchange=False)
    # no compiler and no cached kernel: auto falls back with the reason, native refuses
    monkeypatch.setattr(engine_native, "CC", str(tmp_path / "no-such-gcc"))
    monkeypatch.setenv("ROBOTFMU_CACHE_DIR", str(tmp_path / "cache"))
    r = sim.run()
    assert r.engine == "python" and "no-such-gcc' not found" in r.engine_reason
    assert "install gcc" in r.engine_reason
    with pytest.raises(ConfigurationError, match="engine='native' is not available: C compiler"):
        sim.run(engine="native")


def test_fakes_run_on_python_under_auto(tmp_path, monkeypatch):
    """Python stand-ins are no loaded libraries: auto runs python and says so."""
    fakes = install_fakes(monkeypatch, tmp_path)
    sim = CoSimulation(step_size=0.01, stop_time=0.05)
    sim.add_fmu("plant", fakes["integrator"], start_values={"w": 0.0, "u": 1.0})
    r = sim.run(strict=True)
    assert r.engine == "python" and "not an instance of a library loaded by fmpy" in (
        r.engine_reason or ""
    )
    with pytest.raises(ConfigurationError, match="engine='native' cannot run this: FMU 'plant'"):
        sim.run(strict=True, engine="native")


_BUILD = """
import json, sys
from robotfmu.master import engine_native
lib = engine_native.kernel_library(directory=sys.argv[1])
print(json.dumps(lib._name))
"""


def test_kernel_build_is_safe_with_concurrent_processes(tmp_path, native):
    """Three processes build the kernel into one empty cache at once: each loads a complete
    library, one file results, no temporary file is left."""
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", _BUILD, str(tmp_path)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for _ in range(3)
    ]
    outs = [p.communicate(timeout=120) for p in procs]
    assert all(p.returncode == 0 for p in procs), outs
    names = {json.loads(o) for o, _ in outs}
    assert len(names) == 1
    files = sorted(f.name for f in tmp_path.iterdir())
    assert [f for f in files if f.endswith(".so")] == [os.path.basename(names.pop())]
    assert not [f for f in files if f.endswith(".tmp")], files


def test_fmi2_cannot_terminate_and_says_so(clocked_test_fmu_paths, native):
    """FMI 2.0's fmi2DoStep has no terminateSimulation: the model's request is a logged warning
    and the run goes on (both engines alike)."""
    sim = CoSimulation(step_size=0.01, stop_time=0.05)
    sim.add_fmu("a", clocked_test_fmu_paths[2], start_values={"u": 2.0, "x_stop": 0.05})
    r = _both(sim.run, strict=True)
    assert_same_run(r["python"], r["native"])
    assert r["native"].terminated_by is None and r["native"].n_ticks == 6
    log = [str(x) for x in r["native"].logs["a"]]
    assert len(log) == 3 and "asks to end the simulation (FMI 2.0" in log[0], log  # t = .03-.05


def test_kernel_checks_the_plan_before_calling_anything(built_fmus, native, monkeypatch):
    """An index out of range in the plan handed to C (a slot, here) is refused before the
    first FMI call: no read or write outside the arrays."""
    from robotfmu.master.session import Session

    plant = built_fmus.kind("puma560", "plant")[3]
    sim = CoSimulation(step_size=0.01, stop_time=0.05)
    sim.add_fmu("plant", plant, start_values={f"V{j}": 0.0 for j in range(1, 7)})
    good = Session._plan

    def corrupt(self, setup):  # a corrupt copy (plans are kept for later runs: never mutated)
        plan = good(self, setup)
        return dataclasses.replace(plan, rec_slots=[10**6, *plan.rec_slots[1:]])

    with sim.session() as s:
        monkeypatch.setattr(Session, "_plan", corrupt)
        with pytest.raises(RuntimeError, match="native kernel refused the run's plan"):
            s.run(strict=True, engine="native")
        monkeypatch.setattr(Session, "_plan", good)
        assert s.run(strict=True, engine="native").n_ticks == 6


# ---- issue 19: the event iteration is bounded; no unchecked double -> int conversion ------------
NEVER_SETTLES_CAP = 5000  # the shim gives in after this many calls (an unbounded loop would hang)


def _never_settling(monkeypatch):
    """Make every FMI 3 instance ask for another discrete-state update after each real
    fmi3UpdateDiscreteStates, for both engines (fmpy's wrapper for the python engine, the
    entry point handed to C for the native one). Returns the per-run call counter."""
    from ctypes import CFUNCTYPE, POINTER, c_bool, c_double, c_int, c_void_p

    from fmpy.fmi3 import FMU3Slave

    calls = [0]
    real_update = FMU3Slave.updateDiscreteStates

    def update(self):
        res = real_update(self)
        calls[0] += 1
        return (calls[0] < NEVER_SETTLES_CAP, *res[1:])

    monkeypatch.setattr(FMU3Slave, "updateDiscreteStates", update)
    proto = CFUNCTYPE(c_int, c_void_p, *[POINTER(c_bool)] * 5, POINTER(c_double))
    real_run = engine_native.run_native

    def run_native(plan, insts, caller, **kw):
        for inst in insts:
            if inst.spec.version != 3:
                continue
            real = proto(c_void_p.from_buffer(inst.fmu.dll.fmi3UpdateDiscreteStates).value)

            def shim(instance, need, *rest, real=real):
                st = real(instance, need, *rest)
                calls[0] += 1
                need[0] = calls[0] < NEVER_SETTLES_CAP
                return st

            cb = proto(shim)
            inst.keepalive.append(cb)
            monkeypatch.setattr(inst.fmu.dll, "fmi3UpdateDiscreteStates", cb)
        return real_run(plan, insts, caller, **kw)

    monkeypatch.setattr(engine_native, "run_native", run_native)
    return calls


def test_an_fmu_that_never_settles_stops_the_run(clocked_test_fmu_paths, native, monkeypatch):
    """An FMU that asks for a discrete-state update after every fmi3UpdateDiscreteStates: both
    engines call it exactly MAX_UPDATE_CALLS times in the first Event Mode and stop with the
    same CoSimulationError (before: the native kernel looped with no way out, Ctrl-C included;
    here the shim gives in after NEVER_SETTLES_CAP calls and the run 'succeeded')."""
    calls = _never_settling(monkeypatch)
    errors, counts = {}, {}
    for e in ENGINES:
        calls[0] = 0
        sim = CoSimulation(step_size=0.01, stop_time=0.05)
        sim.add_fmu("a", clocked_test_fmu_paths[3], start_values={"u": 1.0})
        with pytest.raises(CoSimulationError) as exc:
            sim.run(engine=e, strict=True)
        errors[e], counts[e] = exc.value, calls[0]
        assert sim.active_instances == []
    from robotfmu.master.event_iteration import MAX_UPDATE_CALLS

    a, b = errors["python"], errors["native"]
    assert counts == {"python": MAX_UPDATE_CALLS, "native": MAX_UPDATE_CALLS}
    assert (str(a), a.instance, a.function, a.time) == (str(b), b.instance, b.function, b.time)
    assert (b.instance, b.function, b.time) == ("a", "fmi3UpdateDiscreteStates", 0.0)
    assert f"discreteStatesNeedUpdate after {MAX_UPDATE_CALLS} calls" in str(b)


def _fake_int_fmu(received: list):
    """An FMI 3 'FMU' made of ctypes callbacks (for the kernel only): fmi3SetInt32 records
    what it gets, fmi3DoStep succeeds, the other entry points are never called."""
    from ctypes import CFUNCTYPE, POINTER, c_bool, c_double, c_int, c_int32, c_size_t, c_uint32
    from ctypes import c_void_p as vp
    from types import SimpleNamespace

    from robotfmu.master.fmi_calls import Instance

    def set_int32(instance, vr, n_vr, values, n):
        received.extend(values[i] for i in range(n))
        return 0

    def do_step(instance, t, h, no_set, event, term, early, last):
        event[0] = term[0] = early[0] = False
        last[0] = t + h
        return 0

    unused = CFUNCTYPE(c_int)(lambda: 3)
    fns = {name: unused for name in engine_native._FN3}
    fns["fmi3SetInt32"] = CFUNCTYPE(
        c_int, vp, POINTER(c_uint32), c_size_t, POINTER(c_int32), c_size_t
    )(set_int32)
    fns["fmi3DoStep"] = CFUNCTYPE(
        c_int, vp, c_double, c_double, c_bool, *[POINTER(c_bool)] * 3, POINTER(c_double)
    )(do_step)
    spec = SimpleNamespace(name="fake", version=3, clocks={})
    fmu = SimpleNamespace(component=vp(1), dll=SimpleNamespace(**fns))
    return Instance(spec=spec, unzip_dir="", fmu=fmu)


@pytest.mark.parametrize(
    "value", [float("nan"), float("inf"), 2.0**31, -(2.0**31) - 1, 2.5, 1e300, -0.5]
)
def test_native_int32_set_refuses_a_value_it_cannot_convert(native, value):
    """A slot set through fmi3SetInt32 holding no Int32 (the plan's start value here): the
    kernel stops with an error naming the slot and the value and sets nothing (before: an
    undefined double -> int conversion, on x86-64 INT32_MIN, passed to the FMU)."""
    from robotfmu.master.fmi_calls import Caller
    from robotfmu.master.schedule import Op, Plan
    from robotfmu.master.var_info import NATIVE_INT

    def plan(v):
        op = Op("set", 0, vrs=[7], slots=[0], names=["n"], method="setInt32", conv=int)
        op.native = NATIVE_INT
        return Plan(
            fmus=["fake"], ops=[op], extra=[], clocks=[], slot_names=["src.n"],
            slot_native=[NATIVE_INT], slot_init=[v], rec_names=[], rec_slots=[], rec_dtypes=[],
            t0=0.0, h=0.1, n_steps=2, record_every=1, exchange="same-step", clocked_fmus=[],
        )  # fmt: skip

    got: list = []
    with pytest.raises(CoSimulationError) as exc:
        engine_native.run_native(plan(value), [_fake_int_fmu(got)], Caller())
    assert got == []
    err = exc.value
    assert (err.instance, err.function, err.time) == ("fake", "fmi3SetInt32", 0.0)
    assert f"src.n = {value!r} is not an integer in the Int32 range" in str(err)
    for ok in (-(2.0**31), 2.0**31 - 1, 7.0, -0.0):
        got.clear()
        engine_native.run_native(plan(ok), [_fake_int_fmu(got)], Caller())
        assert got == [int(ok)] * 3, ok  # ticks 0, 1, 2
