"""Co-simulation master: evaluation order, loops, tick counting, results, errors.

Part 1 needs no FMU binary: the scheduler is pure Python, and the run loop is exercised with
Python stand-ins for the shared libraries (tests/master_fakes.py; real modelDescription.xml).
Part 2 runs the project's FMUs (skipped until they build).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from master_fakes import FakeBase, fake_factory, install_fakes, write_fakes

from robotfmu.master import (
    AlgebraicLoopError,
    ConfigurationError,
    CoSimulation,
    CoSimulationError,
    CoSimulationWarning,
    FMUInterface,
    Result,
    build_schedule,
    cosimulate,
)
from robotfmu.master import fmi_calls as fmi_calls_module
from robotfmu.master.graph import (
    tick_due,
    ticks_per_interval,
    unconnected_inputs,
    unknown_name_message,
)

# ------------------------------------------------------------------------------------------
# pure Python: graph ordering, loops, names, tick arithmetic
# ------------------------------------------------------------------------------------------


def _plant_controller(plant_feedthrough: bool = True):
    n = 2
    plant = FMUInterface(
        "plant",
        inputs=[f"V{j}" for j in range(1, n + 1)],
        outputs=[f"q{j}" for j in range(1, n + 1)] + [f"i{j}" for j in range(1, n + 1)],
    )
    for j in range(1, n + 1):
        plant.dependencies[f"q{j}"] = []
        plant.dependencies[f"i{j}"] = [f"V{j}"] if plant_feedthrough else []
    ctrl = FMUInterface(
        "controller",
        inputs=[f"q{j}" for j in range(1, n + 1)],
        outputs=[f"V{j}" for j in range(1, n + 1)],
        clocks=["sample"],
    )
    for j in range(1, n + 1):
        ctrl.clock_of[f"q{j}"] = ctrl.clock_of[f"V{j}"] = "sample"
        ctrl.dependencies[f"V{j}"] = [f"q{j}"]
    conns = [("plant", f"q{j}", "controller", f"q{j}") for j in range(1, n + 1)]
    conns += [("controller", f"V{j}", "plant", f"V{j}") for j in range(1, n + 1)]
    return {"plant": plant, "controller": ctrl}, conns


def test_schedule_plant_outputs_before_tick_before_plant_inputs():
    itfs, conns = _plant_controller()
    acts = build_schedule(itfs, conns)
    steps = [(a.kind, a.fmu, a.names) for a in acts]
    i_get_q = steps.index(("get", "plant", ("q1", "q2")))
    i_tick = steps.index(("tick", "controller", ("sample",)))
    i_get_v = steps.index(("get", "controller", ("V1", "V2")))
    i_set_v = steps.index(("set", "plant", ("V1", "V2")))
    i_get_i = steps.index(("get", "plant", ("i1", "i2")))  # feedthrough i <- V: after set V
    assert i_get_q < i_tick < i_get_v < i_set_v < i_get_i
    # every output read once, every connected non-clocked input written once
    gets = [n for k, _, ns in steps if k == "get" for n in ns]
    assert sorted(gets) == ["V1", "V2", "i1", "i2", "q1", "q2"]
    assert len(acts) == 5  # batched: one call per FMU and stage


def test_algebraic_loop_two_controllers_reports_names():
    _, _ = _plant_controller()
    a = FMUInterface("c1", inputs=["q1"], outputs=["V1"], clocks=["sample"])
    b = FMUInterface("c2", inputs=["q1"], outputs=["V1"], clocks=["sample"])
    for f in (a, b):
        f.clock_of.update(q1="sample", V1="sample")
        f.dependencies["V1"] = ["q1"]
    conns = [("c1", "V1", "c2", "q1"), ("c2", "V1", "c1", "q1")]
    with pytest.raises(AlgebraicLoopError) as exc:
        build_schedule({"c1": a, "c2": b}, conns)
    msg = str(exc.value)
    assert "algebraic loop" in msg
    for name in ("c1.V1", "c2.V1", "c1.sample (clock tick)", "c2.sample (clock tick)"):
        assert name in exc.value.cycle and name in msg
    assert exc.value.cycle[0] == exc.value.cycle[-1]


def test_algebraic_loop_from_plant_feedthrough():
    # unclocked controller whose V depends on the plant current i, which depends on V
    plant = FMUInterface("plant", inputs=["V1"], outputs=["q1", "i1"])
    plant.dependencies.update(q1=[], i1=["V1"])
    ctrl = FMUInterface("ctrl", inputs=["i1"], outputs=["V1"])
    ctrl.dependencies["V1"] = ["i1"]
    conns = [("plant", "i1", "ctrl", "i1"), ("ctrl", "V1", "plant", "V1")]
    with pytest.raises(AlgebraicLoopError, match=r"plant\.i1.*ctrl\.V1|ctrl\.V1.*plant\.i1"):
        build_schedule({"plant": plant, "ctrl": ctrl}, conns)
    # the same wiring through the state q (no feedthrough) is not a loop
    ctrl2 = FMUInterface("ctrl", inputs=["q1"], outputs=["V1"])
    ctrl2.dependencies["V1"] = ["q1"]
    acts = build_schedule(
        {"plant": plant, "ctrl": ctrl2},
        [("plant", "q1", "ctrl", "q1"), ("ctrl", "V1", "plant", "V1")],
    )
    assert [a.kind for a in acts][:1] == ["get"]


def test_undeclared_dependencies_mean_all_inputs():
    f = FMUInterface("f", inputs=["a", "b"], outputs=["y"])  # no ModelStructure entry
    g = FMUInterface("g", inputs=["y"], outputs=["z"])
    assert f.output_depends_on("y") == ["a", "b"]
    with pytest.raises(AlgebraicLoopError):
        build_schedule({"f": f, "g": g}, [("f", "y", "g", "y"), ("g", "z", "f", "b")])
    g.dependencies["z"] = []  # declared: z does not depend on y -> no loop
    build_schedule({"f": f, "g": g}, [("f", "y", "g", "y"), ("g", "z", "f", "b")])


def test_unconnected_inputs():
    itfs, conns = _plant_controller()
    assert unconnected_inputs(itfs, conns) == []
    assert unconnected_inputs(itfs, conns[1:]) == ["controller.q1"]
    assert unconnected_inputs(itfs, conns[1:], {"controller": ["q1"]}) == []


def test_tick_arithmetic_is_integer():
    assert ticks_per_interval(0.01, 0.001) == 10  # 9.999999999999998 in floats
    assert ticks_per_interval(0.01, 0.01) == 1
    assert ticks_per_interval(10.0, 0.01) == 1000
    with pytest.raises(ConfigurationError, match="not an integer multiple.*0.01"):
        ticks_per_interval(0.015, 0.01)
    with pytest.raises(ConfigurationError, match="not an integer multiple"):
        ticks_per_interval(0.005, 0.01)  # faster than the communication step
    assert sum(tick_due(k, 3) for k in range(1001)) == 334  # k = 0, 3, ..., 999
    assert [k for k in range(10) if tick_due(k, 4, 1)] == [1, 5, 9]
    # why integers: summing 0.01 a thousand times misses 10.0
    t = 0.0
    for _ in range(1000):
        t += 0.01
    assert t != 10.0 and 0.0 + 1000 * 0.01 == 10.0
    assert CoSimulation(step_size=0.01, stop_time=10.0).n_ticks == 1001
    assert CoSimulation(step_size=0.001, stop_time=0.3).n_ticks == 301
    with pytest.raises(ConfigurationError, match="simulated time span"):
        CoSimulation(step_size=0.01, stop_time=10.005)


def test_unknown_name_message_lists_closest():
    msg = unknown_name_message("output", "q_1", ["q1", "q2", "qd1", "tau1"], where="FMU 'plant'")
    assert msg.startswith("unknown output 'q_1' in FMU 'plant'; closest names: q1")
    assert "tau1" not in msg


def test_result_csv_structured(tmp_path):
    t = np.arange(5) * 0.01
    r = Result(
        time=t,
        values={"plant.q1": np.sin(t), "ctrl.n": np.arange(5, dtype=np.int64)},
        step_size=0.01,
        start_time=0.0,
        stop_time=0.04,
        n_ticks=5,
    )
    assert r["time"] is t and len(r) == 5 and "plant.q1" in r
    with pytest.raises(KeyError, match="closest names: plant.q1"):
        r["plant.q2"]
    s = r.to_structured()
    assert s.dtype.names == ("time", "plant.q1", "ctrl.n")
    np.testing.assert_array_equal(s["plant.q1"], np.sin(t))
    r.to_csv(tmp_path / "r.csv")
    back = Result.from_csv(tmp_path / "r.csv")
    np.testing.assert_array_equal(back["plant.q1"], np.sin(t))  # %.17g round-trips exactly
    np.testing.assert_array_equal(back.time, t)
    from fmpy.util import write_csv

    write_csv(tmp_path / "fmpy.csv", s)  # fmpy accepts the structured form
    assert (tmp_path / "fmpy.csv").read_text().splitlines()[0] == '"time","plant.q1","ctrl.n"'


# ------------------------------------------------------------------------------------------
# the run loop on Python stand-ins (real XML, fake binaries)
# ------------------------------------------------------------------------------------------


@pytest.fixture
def fakes(tmp_path, monkeypatch):
    return install_fakes(monkeypatch, tmp_path, interval=0.02)


def _loop(fakes, h=0.01, stop=0.1, gain=2.0, x0=1.0, plant="integrator", w=None, **kw):
    sim = CoSimulation(step_size=h, stop_time=stop)
    sim.add_fmu("plant", fakes[plant], start_values={"x0": x0} | ({} if w is None else {"w": w}))
    sim.add_fmu("ctrl", fakes["sampler"], start_values={"gain": gain}, **kw)
    sim.connect("plant.x", "ctrl.e")
    sim.connect("ctrl.v", "plant.u")
    return sim


@pytest.mark.parametrize("plant", ["integrator", "integrator2"])
def test_clocked_loop_exact_zoh(fakes, plant):
    """Clock interval 2 T_s: v = -g x_k at even k, held; x_{k+1} = x_k + T_s v_k exactly."""
    sim = _loop(fakes, plant=plant)
    with pytest.warns(CoSimulationWarning, match="plant.w"):
        res = sim.run()
    h, g = 0.01, 2.0
    x, v, xs, vs = 1.0, 0.0, [], []
    for k in range(11):
        if k % 2 == 0:
            v = -g * x
        xs.append(x)
        vs.append(v)
        x = x + h * v
    np.testing.assert_allclose(res["plant.x"], xs, rtol=0, atol=1e-15)
    np.testing.assert_allclose(res["ctrl.v"], vs, rtol=0, atol=1e-15)
    # y = 2u is read after u is set in the same tick (feedthrough ordering)
    np.testing.assert_allclose(res["plant.y"], 2 * np.array(vs), rtol=0, atol=1e-15)
    assert res.n_ticks == 11 and len(res) == 11
    np.testing.assert_array_equal(res.time, np.arange(11) * 0.01)
    assert res.clock_ticks == {"ctrl.tick": 6}
    assert res["ctrl.count"][-1] == 6
    assert all(f.freed for f in FakeBase.created) and sim.active_instances == []


def test_clock_call_sequence(fakes):
    sim = _loop(fakes, stop=0.03)
    with pytest.warns(CoSimulationWarning):
        sim.run()
    seq = [f for n, f in FakeBase.calls if n == "ctrl"]
    i0 = seq.index("exitInitializationMode") + 1
    assert seq[i0 - 1 : i0 + 1] == ["exitInitializationMode", "getIntervalDecimal"]
    # k = 0: already in Event Mode -> no enterEventMode before the first setClock
    tick = ["setClock", "set", "get", "get", "updateDiscreteStates", "enterStepMode"]
    # (set clocked input e; get clocked output v and count, which depends on the clock)
    assert seq[i0 + 1 : i0 + 7] == tick
    # k = 1: no tick; k = 2: tick; k = 3: no tick
    rest = seq[i0 + 7 :]
    assert rest == ["doStep", "get", "doStep", "enterEventMode", *tick, "doStep", "get"] + [
        "terminate",
        "freeInstance",
    ]


def test_clock_interval_override_and_errors(fakes):
    sim = _loop(fakes, clock_intervals={"tick": 0.03})
    with pytest.warns(CoSimulationWarning):
        res = sim.run()
    assert res.clock_ticks["ctrl.tick"] == 4  # k = 0, 3, 6, 9
    assert [f.interval for f in FakeBase.created if f.name == "ctrl"] == [0.03]
    with pytest.raises(ConfigurationError, match=r"ctrl.tick interval 0.02 s is not an integer"):
        _loop(fakes, h=0.008, stop=0.08, w=0.0).run()  # checked after initialization
    with pytest.raises(ConfigurationError, match="unknown input clock 'tik'.*closest names: tick"):
        _loop(fakes, clock_intervals={"tik": 0.03})


def test_clock_shift(tmp_path, monkeypatch):
    """shiftDecimal = T_s: ticks at k = 1, 3, 5, ...; v holds its start (0) until then."""
    monkeypatch.setattr(fmi_calls_module, "FMU3Slave", fake_factory)
    paths = write_fakes(tmp_path, interval=0.02, shift=0.01)
    res = _loop(paths, w=0.0).run(strict=True)
    assert res.clock_ticks == {"ctrl.tick": 5}
    assert res["ctrl.v"][0] == 0.0 and res["ctrl.v"][1] == -2.0 and res["ctrl.v"][2] == -2.0
    np.testing.assert_array_equal(res["plant.x"][:2], [1.0, 1.0])  # u = 0 over [0, T_s]


def test_fmu_requests_termination(fakes):
    """fmi3DoStep's terminateSimulation: the run ends at the last completed exchange."""
    sim = CoSimulation(step_size=0.01, stop_time=0.1)
    sim.add_fmu("plant", fakes["integrator"], start_values={"x0": 1.0, "w": 0.0, "x_stop": 0.95})
    sim.add_fmu("ctrl", fakes["sampler"], start_values={"gain": 2.0})
    sim.connect({"plant.x": "ctrl.e", "ctrl.v": "plant.u"})
    with pytest.warns(
        CoSimulationWarning, match=r"stopped early by plant \(fmi3DoStep at t = 0.02"
    ):
        res = sim.run(strict=True)
    np.testing.assert_allclose(res["plant.x"], [1.0, 0.98, 0.96], rtol=0, atol=1e-15)
    assert res.n_ticks == 3 and res.terminated_by.startswith("plant")
    assert all(f.freed and f.terminated for f in FakeBase.created)


def test_missing_names_list_closest(fakes):
    sim = CoSimulation(step_size=0.01, stop_time=0.1)
    sim.add_fmu("plant", fakes["integrator"])
    sim.add_fmu("ctrl", fakes["sampler"])
    with pytest.raises(ConfigurationError, match="unknown output 'xx' in FMU 'plant'.*x"):
        sim.connect("plant.xx", "ctrl.e")
    with pytest.raises(
        ConfigurationError, match="unknown FMU instance 'plnt'.*closest names: plant"
    ):
        sim.connect("plnt.x", "ctrl.e")
    with pytest.raises(ConfigurationError, match="causality is 'parameter'"):
        sim.connect("plant.x", "ctrl.gain")
    with pytest.raises(ConfigurationError, match="closest names: gain"):
        sim.add_fmu("c2", fakes["sampler"], start_values={"gian": 1.0})
    with pytest.raises(ConfigurationError, match="'instance.variable'"):
        sim.connect("x", "ctrl.e")
    sim.connect("plant.x", "ctrl.e")
    with pytest.raises(ConfigurationError, match="already connected"):
        sim.connect("plant.y", "ctrl.e")
    with pytest.raises(ConfigurationError, match="unknown variable 'xq'.*closest names: x, x0"):
        sim.run(record=["plant.xq"])


def test_connect_by_name_and_cosimulate(fakes):
    sim = CoSimulation(step_size=0.01, stop_time=0.1)
    sim.add_fmu("plant", fakes["integrator"], start_values={"x0": 1.0})
    sim.add_fmu("ctrl", fakes["sampler"], start_values={"gain": 2.0})
    assert sim.connect_by_name("plant", "ctrl", name_map={"x": "e"}) == [("plant.x", "ctrl.e")]
    assert sim.connect_by_name("ctrl", "plant", name_map={"v": "u"}) == [("ctrl.v", "plant.u")]
    with pytest.raises(ConfigurationError, match="no output of 'plant' matches"):
        sim.connect_by_name("plant", "plant")
    with pytest.raises(ConfigurationError, match="plant.w"):
        sim.run(strict=True)
    res = cosimulate(
        {"plant": fakes["integrator"], "ctrl": fakes["sampler"]},
        {"plant.x": "ctrl.e", "ctrl.v": ["plant.u"]},
        step_size=0.01,
        stop_time=0.1,
        start_values={"plant": {"x0": 1.0, "w": 0.0}, "ctrl": {"gain": 2.0}},
        record=["plant.x", "ctrl.gain", "plant.u"],
        strict=True,
    )
    assert res.names == ["plant.x", "ctrl.gain", "plant.u"]
    assert np.all(res["ctrl.gain"] == 2.0)
    np.testing.assert_allclose(res["plant.u"][:3], [-2.0, -2.0, -2.0 * 0.96])


def test_fmu_error_names_instance_function_time_log(fakes):
    sim = _loop(fakes, gain=math.nan, w=0.0)
    with pytest.raises(CoSimulationError) as exc:
        sim.run(strict=False)
    e = exc.value
    assert e.instance == "ctrl" and e.function == "fmi3SetFloat64" and e.time == 0.0
    assert "gain = nan is not finite" in str(e) and "FMU instance 'ctrl'" in str(e)
    assert "status 3 (ERROR)" in str(e) and e.log == [
        "[ERROR] logStatusError gain = nan is not finite"
    ]
    assert all(f.freed for f in FakeBase.created) and sim.active_instances == []
    # a failing doStep: time of the step that failed; the failed FMU is not terminated
    FakeBase.created.clear()
    with pytest.raises(CoSimulationError) as exc:
        cosimulate(
            {"plant": fakes["integrator2"]},
            [],
            step_size=0.01,
            stop_time=1.0,
            start_values={"plant": {"x_max": 0.0305, "u": 1.0, "w": 0.0}},
        )
    e = exc.value
    assert e.instance == "plant" and e.function == "fmi2DoStep"
    assert e.time == pytest.approx(0.03) and "tick k = 3" in str(e)
    assert all(f.freed for f in FakeBase.created)
    assert not any(f.terminated for f in FakeBase.created)


def test_step_callback_counts_and_stops(fakes):
    seen = []
    sim = _loop(fakes, stop=1.0)
    with pytest.warns(CoSimulationWarning):
        res = sim.run(step_callback=lambda k, t: seen.append((k, t)), record_every=10)
    assert [k for k, _ in seen] == list(range(101))
    assert all(t == k * 0.01 for k, t in seen)
    assert res.n_ticks == 101 and len(res) == 11
    sim = _loop(fakes, stop=1.0, w=0.0)
    with pytest.warns(CoSimulationWarning, match="stopped early by step_callback"):
        res = sim.run(step_callback=lambda k, t: k < 4)
    assert res.n_ticks == 5 and res.terminated_by.startswith("step_callback")


def test_algebraic_loop_from_xml(fakes):
    sim = CoSimulation(step_size=0.01, stop_time=0.1)
    sim.add_fmu("a", fakes["sampler"])
    sim.add_fmu("b", fakes["sampler"])
    sim.connect("a.v", "b.e")
    sim.connect("b.v", "a.e")
    with pytest.raises(AlgebraicLoopError, match=r"a\.v.*b\.v|b\.v.*a\.v"):
        sim.run()
    sim = CoSimulation(step_size=0.01, stop_time=0.1)
    sim.add_fmu("p", fakes["integrator2"])
    sim.add_fmu("q", fakes["integrator2"])
    sim.connect([("p.y", "q.u"), ("q.y", "p.u")])  # y depends on u (ModelStructure)
    with pytest.raises(AlgebraicLoopError) as exc:
        sim.schedule()
    assert set(exc.value.cycle) == {"p.y", "q.u", "q.y", "p.u"}


def test_fmi_call_logger_and_profile(fakes):
    sim = _loop(fakes, stop=0.02, w=0.0)
    res = sim.run(fmi_call_logger=True, strict=True)
    # the fakes do not call the logger themselves; real FMUs do (see part 2)
    assert res.fmi_calls == []
    res = sim.run(profile=True)
    t = res.timing
    assert set(t) == {"loop_total", "fmu_total", "master_overhead", "fmu:plant", "fmu:ctrl"}
    assert t["fmu_total"] == pytest.approx(t["fmu:plant"] + t["fmu:ctrl"])
    assert 0 < t["master_overhead"] < t["loop_total"]
    assert repr(res) == "Result(3 samples, 0..0.02 s, T_s = 0.01 s, 4 variables, n_ticks = 3)"


# ------------------------------------------------------------------------------------------
# part 2: the project's FMUs (built once per session; skipped if the builder cannot build them)
# ------------------------------------------------------------------------------------------

T_S = 0.01


@pytest.fixture(scope="session")
def project_fmus(built_fmus) -> dict[tuple[str, int], str]:
    """{("plant", 2): path, ("plant", 3): ..., ("controller", 2|3): ...} for puma560."""
    return built_fmus("puma560")


def _need(fmus, *keys):
    for k in keys:
        if k not in fmus:
            pytest.skip(f"{k[0]} FMU (FMI {k[1]}) not built yet")
    return [fmus[k] for k in keys]


CONST_V = {f"V{j}": 0.4 * j - 1.0 for j in range(1, 7)}


@pytest.mark.parametrize("version", [2, 3])
def test_plant_alone_equals_simulate_fmu(project_fmus, version):
    """Constant inputs: the master's run is fmpy.simulate_fmu's at the same output interval.

    (Not bit-identical: fmpy steps by t_{k+1} - t_k, the master by T_s; the difference in the
    plant's adaptive integration is ~1e-14.)
    """
    from fmpy import simulate_fmu

    (plant,) = _need(project_fmus, ("plant", version))
    stop = 0.5
    sim = CoSimulation(step_size=T_S, stop_time=stop)
    sim.add_fmu("plant", plant, start_values=CONST_V)
    ticks = []
    res = sim.run(strict=True, step_callback=lambda k, t: ticks.append((k, t)))
    ref = simulate_fmu(plant, stop_time=stop, output_interval=T_S, start_values=CONST_V)
    names = [n for n in ref.dtype.names if n != "time"]
    assert sorted(f"plant.{n}" for n in names) == sorted(res.names)
    np.testing.assert_array_equal(res.time, ref["time"])
    for n in names:
        np.testing.assert_allclose(res[f"plant.{n}"], ref[n], rtol=1e-12, atol=1e-12, err_msg=n)
    # N = stop / T_s + 1 exchanges, counted by integer; t_k = k T_s exactly
    assert res.n_ticks == len(res) == 51 == len(ticks)
    assert ticks == [(k, k * T_S) for k in range(51)]
    assert abs(res["plant.q2"][-1]) > 1e-3  # the arm moved: the comparison is not trivial


def test_plant_names_errors_and_freeing(project_fmus):
    (plant,) = _need(project_fmus, ("plant", 3))
    sim = CoSimulation(step_size=T_S, stop_time=0.1)
    with pytest.raises(ConfigurationError, match=r"unknown variable 'Kmm2'.*closest names: Km2"):
        sim.add_fmu("plant", plant, start_values={"Kmm2": 0.2})
    sim.add_fmu("plant", plant)
    with pytest.raises(ConfigurationError, match=r"unknown output 'q_1' in FMU 'plant'.*q1"):
        sim.connect("plant.q_1", "plant.V1")
    res = cosimulate({"plant": plant}, [], T_S, 0.02, {"plant": CONST_V}, record=["plant.q1"])
    with pytest.raises(KeyError, match=r"closest names: plant\.q1"):
        res["plant.q11"]


@pytest.mark.parametrize("version", [2, 3])
def test_plant_error_raises_and_frees(project_fmus, version):
    (plant,) = _need(project_fmus, ("plant", version))
    sim = CoSimulation(step_size=T_S, stop_time=0.1)
    sim.add_fmu("plant", plant, start_values=CONST_V | {"V1": math.nan})
    with pytest.raises(CoSimulationError) as exc:
        sim.run()
    e = exc.value
    fn = "fmi2SetReal" if version == 2 else "fmi3SetFloat64"
    assert (e.instance, e.function, e.time) == ("plant", fn, 0.0)
    assert any("V1 = nan" in line for line in e.log), e.log
    assert "FMU instance 'plant'" in str(e) and fn in str(e) and "V1 = nan" in str(e)
    assert sim.active_instances == []
    # freed: the same FMU runs again in this process, and the FMI call log ends with the free
    sim = CoSimulation(step_size=T_S, stop_time=0.05)
    sim.add_fmu("plant", plant, start_values=CONST_V)
    res = sim.run(fmi_call_logger=True)
    do_steps = [c for c in res.fmi_calls if f"fmi{version}DoStep(" in c]
    assert len(do_steps) == 5 and res.n_ticks == 6
    assert "FreeInstance" in res.fmi_calls[-1]


def _pair(project_fmus, vp: int, vc: int, h: float = T_S, stop: float = 1.0, **run):
    plant, ctrl = _need(project_fmus, ("plant", vp), ("controller", vc))
    sim = CoSimulation(step_size=h, stop_time=stop)
    sim.add_fmu("plant", plant)
    sim.add_fmu("controller", ctrl)
    sim.connect_by_name("plant", "controller")
    sim.connect_by_name("controller", "plant")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CoSimulationWarning)  # external-reference inputs
        return sim.run(**run)


def test_pair_fmi2_equals_fmi3(project_fmus):
    """FMI 2 pair == FMI 3 pair == mixed pair to 1e-12. The tracking bound at the end is of a
    loop whose plant and controller share the C model (a bug in it cancels there)."""
    r3 = _pair(project_fmus, 3, 3)
    r2 = _pair(project_fmus, 2, 2)
    rx = _pair(project_fmus, 3, 2)  # mixed versions in one run
    assert r3.clock_ticks == {"controller.sample": 101} and r2.clock_ticks == {}
    assert r3.n_ticks == r2.n_ticks == 101
    for n in r3.names:
        np.testing.assert_allclose(r2[n], r3[n], rtol=0, atol=1e-12, err_msg=n)
        np.testing.assert_allclose(rx[n], r3[n], rtol=0, atol=1e-12, err_msg=n)
    e = np.array([r3[f"controller.e{j}"] for j in range(1, 7)])
    assert 0 < np.abs(e).max() < 0.008  # the default controller tracks (issue 5 bound)


def test_clock_ticks_every_second_step(project_fmus):
    """T_s = 5 ms, controller clock 10 ms: ticks at even k only, outputs held in between."""
    r = _pair(project_fmus, 3, 3, h=0.005, stop=0.5)
    assert r.n_ticks == 101 and r.clock_ticks == {"controller.sample": 51}
    v = np.array([r[f"controller.V{j}"] for j in range(1, 7)])
    np.testing.assert_array_equal(v[:, 1::2], v[:, 0:-1:2])  # held over the odd ticks
    assert np.all(np.any(v[:, 2::2] != v[:, 0:-2:2], axis=0))  # and change at every tick
    # the plant sees the same ZOH voltages as with T_s = 10 ms: same trajectory
    r10 = _pair(project_fmus, 3, 3, h=0.01, stop=0.5)
    np.testing.assert_allclose(r["plant.q2"][::2], r10["plant.q2"], rtol=0, atol=1e-7)


def test_two_controllers_form_an_algebraic_loop(project_fmus):
    (ctrl,) = _need(project_fmus, ("controller", 3))
    sim = CoSimulation(step_size=T_S, stop_time=0.1)
    sim.add_fmu("c1", ctrl)
    sim.add_fmu("c2", ctrl)
    sim.connect_by_name("c1", "c2", name_map={f"V{j}": f"q{j}" for j in range(1, 7)})
    sim.connect_by_name("c2", "c1", name_map={f"V{j}": f"q{j}" for j in range(1, 7)})
    with pytest.raises(AlgebraicLoopError, match=r"c1\.sample \(clock tick\)") as exc:
        sim.run()
    assert {"c1.sample (clock tick)", "c2.sample (clock tick)"} <= set(exc.value.cycle)


# the builder's tiny clocked test model (tests/fmu_models/clocked): y_k = u_k + sum_{i<k} u_i at
# each tick; x integrates the held u; refuses u = 13 with an error message


@pytest.mark.parametrize("version", [2, 3])
def test_clocked_test_model_interval_from_fmu(clocked_test_fmu_paths, version):
    """T_s parameter 0.03 s, master step 0.01 s: the master asks the FMU (fmi3GetIntervalDecimal)
    and ticks at k = 0, 3, 6, 9; the FMI 2 build samples itself at the same instants."""
    sim = CoSimulation(step_size=0.01, stop_time=0.1)
    sim.add_fmu("a", clocked_test_fmu_paths[version], start_values={"T_s": 0.03, "u": 2.0})
    r = sim.run(strict=True)
    np.testing.assert_array_equal(r["a.y"], [2, 2, 2, 4, 4, 4, 6, 6, 6, 8, 8])
    np.testing.assert_allclose(r["a.x"], 2.0 * r.time, rtol=0, atol=1e-15)
    if version == 3:
        assert r.clock_ticks == {"a.sample": 4} and r.clock_intervals == {"a.sample": 0.03}
    sim = CoSimulation(step_size=0.01, stop_time=0.1)
    sim.add_fmu("a", clocked_test_fmu_paths[version], start_values={"T_s": 0.015, "u": 0.0})
    if version == 3:
        with pytest.raises(ConfigurationError, match=r"a\.sample interval 0\.015 s is not an"):
            sim.run(strict=False)
        assert sim.active_instances == []


@pytest.mark.parametrize("version", [2, 3])
def test_fmu_error_at_a_later_tick(clocked_test_fmu_paths, version):
    """src.y = 6.5 (k + 1) reaches 13 at k = 1; the receiving FMU refuses it."""
    path = clocked_test_fmu_paths[version]
    with pytest.raises(CoSimulationError) as exc:
        cosimulate(
            {"src": path, "dst": path},
            [("src.y", "dst.u")],
            step_size=0.01,
            stop_time=0.1,
            start_values={"src": {"u": 6.5}},
            strict=True,
        )
    e = exc.value
    fn = "fmi2SetReal" if version == 2 else "fmi3SetFloat64"
    assert (e.instance, e.function, e.time) == ("dst", fn, 0.01)
    assert any("u = 13: unlucky input refused by the model" in line for line in e.log)
    assert "tick k = 1" in str(e) and "unlucky input refused" in str(e)


def test_swapped_controller_by_name_map(project_fmus, clocked_test_fmu_paths):
    """Any FMU with other names replaces the controller through name maps, no code change:
    the clocked test model closes the loop on joint 2 (V2 = y, u = q2)."""
    (plant,) = _need(project_fmus, ("plant", 3))
    sim = CoSimulation(step_size=T_S, stop_time=0.2)
    sim.add_fmu("plant", plant, start_values={f"V{j}": 0.0 for j in (1, 3, 4, 5, 6)})
    sim.add_fmu("other", clocked_test_fmu_paths[3], start_values={"T_s": T_S})
    assert sim.connect_by_name("plant", "other", name_map={"q2": "u"}) == [("plant.q2", "other.u")]
    assert sim.connect_by_name("other", "plant", name_map={"y": "V2"}) == [("other.y", "plant.V2")]
    r = sim.run(record=["plant.q2", "plant.V2", "other.u", "other.y"], strict=True)
    q2 = r["plant.q2"]
    np.testing.assert_array_equal(r["other.u"], q2)  # u_k = q2(t_k), same tick
    np.testing.assert_array_equal(r["other.y"], np.cumsum(q2))  # y_k = u_k + sum_{i<k} u_i
    np.testing.assert_array_equal(r["plant.V2"], r["other.y"])  # passed on before doStep
    assert np.ptp(q2) > 1e-3 and r.clock_ticks == {"other.sample": 21}


@pytest.fixture(scope="module")
def monolithic_half_second():
    """robotfmu.sampled's run of the default loop over 0.5 s at rtol 1e-8, with its dense output
    at T_s / 4 (the samples between the ticks)."""
    from robotfmu.control import ControllerConfig
    from robotfmu.description import load_robot
    from robotfmu.sampled import simulate_sampled

    return simulate_sampled(
        load_robot("puma560"),
        ControllerConfig(),
        T_S,
        0.5,
        rtol=1e-8,
        atol=1e-10,
        dense=True,
        dense_per_tick=4,
    )


def _closed_loop(project_fmus, version: int, h: float, stop: float = 0.5):
    """Plant FMU (FMI 3, rtol 1e-8) + controller FMU (FMI ``version``, T_s = 0.01) through the
    master at communication step ``h``: (time, q, V)."""
    plant, ctrl = _need(project_fmus, ("plant", 3), ("controller", version))
    sim = CoSimulation(step_size=h, stop_time=stop)
    sim.add_fmu("plant", plant, start_values={"rtol": 1e-8, "atol": 1e-10})
    sim.add_fmu("controller", ctrl)
    sim.connect_by_name("plant", "controller")
    sim.connect_by_name("controller", "plant")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CoSimulationWarning)
        r = sim.run()
    q = np.column_stack([r[f"plant.q{j}"] for j in range(1, 7)])
    v = np.column_stack([r[f"controller.V{j}"] for j in range(1, 7)])
    return r, q, v


def test_cosimulation_equals_monolithic_sampled_data(project_fmus, monolithic_half_second):
    """Issue 5, check 1: plant FMU + controller FMU through the master == robotfmu.sampled's
    monolithic sampled-data run (numpy model, scipy DOP853, same ZOH): the exchange adds no error.
    A reference for the dynamics (numpy, not C) and the exchange; for C(z) a consistency check
    (both sides from PD_FORMULAS).
    Both integrators at rtol 1e-8 (measured: 7.5e-11 rad over 1 s; 6.8e-13 rad with both at
    rtol 1e-10, which takes 4x longer); the issue's bound is 1e-6 rad."""
    ref = monolithic_half_second
    r, q, v = _closed_loop(project_fmus, 3, T_S)
    assert q.shape == ref.q.shape == (51, 6)
    np.testing.assert_allclose(r.time, ref.t, rtol=0, atol=1e-15)
    assert np.abs(q - ref.q).max() < 1e-8  # rad
    assert np.abs(v - ref.V).max() < 1e-6  # V
    assert np.abs(ref.q - ref.q[0]).max() > 0.05  # the arm moves


@pytest.mark.parametrize("version", [3, 2])
def test_master_step_of_a_quarter_sample_equals_monolithic(
    project_fmus, monolithic_half_second, version
):
    """The PUMA pair with the master's step h = T_s / 4 (controller clock T_s = 0.01 s: FMI 3
    ticked every 4th step, FMI 2 sampling itself): the controller's V is held between its ticks
    and the plant is stepped 4 times per tick, so every sample -- at the ticks and between them
    -- equals the monolithic run's dense output at T_s / 4 (issue 14, item 6)."""
    ref = monolithic_half_second
    r, q, v = _closed_loop(project_fmus, version, T_S / 4)
    assert q.shape == ref.q_dense.shape == (201, 6)
    np.testing.assert_allclose(r.time, ref.t_dense, rtol=0, atol=1e-12)
    if version == 3:
        assert r.clock_ticks == {"controller.sample": 51}
    dq = float(np.abs(q - ref.q_dense).max())
    assert dq < 1e-8, dq  # rad, at every quarter step
    np.testing.assert_array_equal(v[1::4], v[0:-1:4])  # V held over the quarter steps
    np.testing.assert_array_equal(v[3::4], v[0:-1:4])
    assert np.abs(v[::4] - ref.V).max() < 1e-6  # V at the ticks
    assert np.abs(q[1::4] - q[0:-1:4]).max() > 1e-4  # the plant moves between the ticks
