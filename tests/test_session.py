"""Sessions (CoSimulation.session): many runs on FMUs loaded and instantiated once.

Every run of a session must equal a fresh CoSimulation.run with the same settings bit for bit:
after other runs, after a run that failed, with its own start values, step size, stop time, and
a clock interval that follows a parameter. Part 1 on the Python stand-ins of master_fakes.py
(call sequences, reset failures), part 2 on the project's FMUs.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest
from cosim_helpers import assert_same_run, paper_pair, quiet_run
from master_fakes import FakeBase, install_fakes

from robotfmu.master import ConfigurationError, CoSimulation, CoSimulationError, cosimulate


@pytest.fixture
def fakes(tmp_path, monkeypatch):
    return install_fakes(monkeypatch, tmp_path, interval=0.02)


def _fake_sim(fakes, h=0.01, stop=0.1, gain=2.0):
    sim = CoSimulation(step_size=h, stop_time=stop)
    sim.add_fmu("plant", fakes["integrator"], start_values={"x0": 1.0, "w": 0.0})
    sim.add_fmu("ctrl", fakes["sampler"], start_values={"gain": gain})
    sim.connect({"plant.x": "ctrl.e", "ctrl.v": "plant.u"})
    return sim


def _zoh(gain, h=0.01, n=11, every=2, x=1.0):
    """x_{k+1} = x_k + h v_k, v = -gain x at every `every`-th tick (held)."""
    xs, v = [], 0.0
    for k in range(n):
        if k % every == 0:
            v = -gain * x
        xs.append(x)
        x = x + h * v
    return np.array(xs)


def test_session_instantiates_once_and_resets_between_runs(fakes):
    fresh = _fake_sim(fakes).run(strict=True)
    sim = _fake_sim(fakes)
    FakeBase.created.clear()
    FakeBase.calls.clear()
    with sim.session() as s:
        assert sim.active_instances == ["plant", "ctrl"]
        r1 = s.run(strict=True)
        r2 = s.run(start_values={"ctrl": {"gain": 3.0}}, strict=True)
        r3 = s.run(strict=True)  # the overlay of run 2 is gone: base start values again
    assert len(FakeBase.created) == 2  # loaded and instantiated once
    seq = [f for n, f in FakeBase.calls if n == "ctrl"]
    assert seq.count("instantiate") == 1 and seq.count("reset") == 2
    assert seq.count("terminate") == 3 and seq[-1] == "freeInstance"
    assert seq.index("terminate") < seq.index("reset")  # each run ends like a fresh one
    assert_same_run(r1, fresh, "first run")
    assert_same_run(r3, fresh, "third run")
    np.testing.assert_allclose(r2["plant.x"], _zoh(3.0), rtol=0, atol=1e-15)
    np.testing.assert_allclose(r1["plant.x"], _zoh(2.0), rtol=0, atol=1e-15)
    assert all(f.freed for f in FakeBase.created) and sim.active_instances == []
    with pytest.raises(ConfigurationError, match="session is not open"):
        s.run()


def test_each_run_records_its_own_names_after_other_lists(fakes):
    """The recorded names' lookups are remembered per list: runs recording other lists in
    between do not change what a list records, and a bad name is still refused."""
    sim = _fake_sim(fakes)
    with sim.session() as s:
        a = s.run(record=["plant.x"], strict=True)
        b = s.run(record=["ctrl.v", "plant.x"], strict=True)
        c = s.run(record=["plant.x"], strict=True)
        with pytest.raises(ConfigurationError, match="nope"):
            s.run(record=["plant.nope"], strict=True)
        d = s.run(record=("ctrl.v", "plant.x"), strict=True)
    assert a.names == c.names == ["plant.x"] and b.names == d.names == ["ctrl.v", "plant.x"]
    assert_same_run(a, c, "the first list again")
    assert_same_run(b, d, "the second list again")
    np.testing.assert_array_equal(b["plant.x"], a["plant.x"])
    np.testing.assert_allclose(a["plant.x"], _zoh(2.0), rtol=0, atol=1e-15)


def test_failed_reset_frees_and_instantiates_again(fakes):
    fresh = _fake_sim(fakes).run(strict=True)
    sim = _fake_sim(fakes)
    FakeBase.created.clear()
    FakeBase.reset_fails.add("ctrl")
    with sim.session() as s:
        s.run(strict=True)
        r = s.run(strict=True)
    assert [f.name for f in FakeBase.created] == ["plant", "ctrl", "ctrl"]
    assert FakeBase.created[1].freed and FakeBase.created[2].freed
    assert_same_run(r, fresh)


def test_failed_run_raises_the_usual_error_and_session_goes_on(fakes):
    bad = _fake_sim(fakes, gain=math.nan)
    with pytest.raises(CoSimulationError) as fresh_err:
        bad.run(strict=True)
    fresh = _fake_sim(fakes).run(strict=True)
    sim = _fake_sim(fakes)
    with sim.session() as s:
        with pytest.raises(CoSimulationError) as err:
            s.run(start_values={"ctrl": {"gain": math.nan}}, strict=True)
        r = s.run(strict=True)
    e, f = err.value, fresh_err.value
    assert (str(e), e.instance, e.function, e.time, e.status, e.log) == (
        str(f),
        f.instance,
        f.function,
        f.time,
        f.status,
        f.log,
    )
    assert e.function == "fmi3SetFloat64" and "gain = nan is not finite" in str(e)
    assert_same_run(r, fresh)


def test_per_run_start_values_are_checked_like_add_fmu(fakes):
    sim = _fake_sim(fakes)
    cases = [
        ({"gian": 1.0}, "unknown variable 'gian'.*closest names: gain"),
        ({"count": 1.5}, r"start value count \(Int32\) = 1.5: expected an integer"),
        ({"gain": "fast"}, r"start value gain \(Float64\) = 'fast': expected a number"),
    ]
    with sim.session() as s:
        for values, message in cases:
            with pytest.raises(ConfigurationError, match=message) as at_add:
                CoSimulation(step_size=0.01, stop_time=0.1).add_fmu(
                    "ctrl", fakes["sampler"], values
                )
            with pytest.raises(ConfigurationError, match=message) as at_run:
                s.run(start_values={"ctrl": values})
            assert str(at_run.value) == str(at_add.value).replace(
                f"({fakes['sampler']})", f"({fakes['sampler']})"
            )
            s.run(strict=True)  # still usable
    with sim.session() as s:
        with pytest.raises(ConfigurationError, match="unknown FMU instance 'ctl'.*ctrl"):
            s.run(start_values={"ctl": {"gain": 1.0}})
        with pytest.raises(ConfigurationError, match="must be a mapping"):
            s.run(start_values={"ctrl": 1.0})
        with pytest.raises(ConfigurationError, match="step_size = 0.0 s: must be > 0"):
            s.run(step_size=0)
        with pytest.raises(ConfigurationError, match=r"ctrl.tick interval 0.02 s is not an"):
            s.run(step_size=0.015, stop_time=0.15)


def test_per_run_step_size_and_stop_time(fakes):
    sim = _fake_sim(fakes)
    with sim.session() as s:
        r = s.run(step_size=0.02, stop_time=0.2, strict=True)
        r_base = s.run(strict=True)
    assert_same_run(r, _fake_sim(fakes, h=0.02, stop=0.2).run(strict=True))
    assert_same_run(r_base, _fake_sim(fakes).run(strict=True))
    assert r.clock_ticks == {"ctrl.tick": 11} and r_base.clock_ticks == {"ctrl.tick": 6}
    np.testing.assert_allclose(r["plant.x"], _zoh(2.0, h=0.02, every=1), rtol=0, atol=1e-15)


# ------------------------------------------------------------------------------------------
# the project's FMUs
# ------------------------------------------------------------------------------------------


def _need(fmus, *keys):
    for k in keys:
        if k not in fmus:
            pytest.skip(f"{k[0]} FMU (FMI {k[1]}) not built yet")
    return [fmus[k] for k in keys]


@pytest.mark.parametrize("version", [3, 2])
def test_session_runs_equal_fresh_runs_paper_pair(built_fmus, version):
    """Run after run, each equals a fresh CoSimulation.run bit for bit; one of them fails at
    initialization (a NaN start value), one has its own step size and stop time, one a clock
    interval that follows the controller's parameter Ts (FMI 3: asked of the FMU)."""
    plant, ctrl = _need(built_fmus("puma560"), ("plant", version), ("controller", version))
    base_p, base_c = {"q_start2": 0.05}, {"delay": 1}
    runs = [
        ({}, {}),
        ({"controller": {"Kp": 800.0, "method": 0, "delay": 0}, "plant": {"q_start3": 0.1}}, {}),
        ({"plant": {"V_max2": math.nan}}, {}),
        ({}, {"step_size": 0.005, "stop_time": 0.1}),
        ({"controller": {"Ts": 0.02}}, {}),
        ({}, {}),
    ]
    record = ["plant.q2", "plant.qd3", "plant.i2", "controller.V2", "controller.e3"]
    sim = paper_pair(plant, ctrl, plant_values=base_p, **base_c)
    with sim.session() as s:
        for i, (sv, kw) in enumerate(runs):
            fresh_sim = paper_pair(
                plant,
                ctrl,
                h=kw.get("step_size", 0.01),
                stop=kw.get("stop_time", 0.3),
                plant_values=base_p | sv.get("plant", {}),
                **(base_c | sv.get("controller", {})),
            )
            if i == 2:
                with pytest.raises(CoSimulationError) as fresh_err:
                    quiet_run(fresh_sim.run, record=record)
                with pytest.raises(CoSimulationError) as err:
                    quiet_run(s.run, start_values=sv, record=record, **kw)
                assert str(err.value) == str(fresh_err.value)
                assert "V_max2" in str(err.value)
                continue
            fresh = quiet_run(fresh_sim.run, record=record)
            got = quiet_run(s.run, start_values=sv, record=record, **kw)
            assert_same_run(got, fresh, f"run {i}")
            assert np.ptp(got["plant.q2"]) > 1e-4  # the arm moves: not a trivial comparison
    assert got.n_ticks == 31
    if version == 3:
        assert fresh.clock_ticks == {"controller.sample": 31}
    assert sim.active_instances == []


def test_clock_interval_follows_parameter_per_run(clocked_test_fmu_paths):
    """The clocked test model's T_s per run: the master asks the FMU (fmi3GetIntervalDecimal)
    after each initialization and ticks at the new interval."""
    path = clocked_test_fmu_paths[3]
    sim = CoSimulation(step_size=0.01, stop_time=0.1)
    sim.add_fmu("a", path, start_values={"T_s": 0.03, "u": 2.0})
    with sim.session() as s:
        got = {ts: s.run(start_values={"a": {"T_s": ts}}, strict=True) for ts in (0.02, 0.05, 0.03)}
        with pytest.raises(ConfigurationError, match=r"a\.sample interval 0\.015 s is not an"):
            s.run(start_values={"a": {"T_s": 0.015}})
        again = s.run(strict=True)
    for ts, r in got.items():
        fresh = CoSimulation(step_size=0.01, stop_time=0.1)
        fresh.add_fmu("a", path, start_values={"T_s": ts, "u": 2.0})
        assert_same_run(r, fresh.run(strict=True), f"T_s = {ts}")
        assert r.clock_intervals == {"a.sample": ts}
        assert r.clock_ticks == {"a.sample": len(range(0, 11, round(ts / 0.01)))}
    assert_same_run(again, got[0.03])
    np.testing.assert_array_equal(got[0.05]["a.y"], [2] * 5 + [4] * 5 + [6])


@pytest.mark.parametrize("version", [2, 3])
def test_step_need_not_divide_the_xml_interval_of_a_parameter_clock(
    clocked_test_fmu_paths, version
):
    """The XML's interval (T_s = 0.01) is only a default when the clock follows a parameter:
    a step of 0.015 s with T_s = 0.03 s runs (it was refused before loading, which made every
    run of a study with a ts factor such as 0.003 an error row); the FMU's own interval is
    checked after initialization."""
    path = clocked_test_fmu_paths[version]
    sim = CoSimulation(step_size=0.015, stop_time=0.15)
    sim.add_fmu("a", path, start_values={"T_s": 0.03, "u": 2.0})
    r = sim.run(strict=True)
    if version == 3:
        assert r.clock_intervals == {"a.sample": 0.03}
        assert r.clock_ticks == {"a.sample": 6}  # k = 0, 2, ..., 10
    if version == 2:  # no clocks: the FMU samples itself
        return
    with (
        sim.session() as s,
        pytest.raises(ConfigurationError, match=r"a\.sample interval 0\.01 s is not"),
    ):
        s.run(start_values={"a": {"T_s": 0.01}})  # the FMU's interval, checked after init
    fixed = CoSimulation(step_size=0.015, stop_time=0.15)
    fixed.add_fmu(
        "a", path, {"u": 1.0}, clock_intervals={"sample": 0.03}, query_clock_intervals=False
    )
    assert fixed.run(strict=True).clock_ticks == {"a.sample": 6}
    fixed = CoSimulation(step_size=0.015, stop_time=0.15)
    fixed.add_fmu("a", path, clock_intervals={"sample": 0.01})
    with pytest.raises(ConfigurationError, match="not an integer multiple"):
        fixed.run()  # an interval the user gives is final: refused before loading


def test_fmu_error_mid_run_then_a_good_run(clocked_test_fmu_paths):
    """src.y = 6.5 (k + 1) reaches 13 at k = 1, which dst refuses; the next run (u = 1) is the
    fresh run's, bit for bit, on the same instances."""
    path = clocked_test_fmu_paths[3]
    fmus, conns = {"src": path, "dst": path}, [("src.y", "dst.u")]

    def fresh(u):
        return cosimulate(fmus, conns, 0.01, 0.1, start_values={"src": {"u": u}}, strict=True)

    with pytest.raises(CoSimulationError) as fresh_err:
        fresh(6.5)
    ok = fresh(1.0)
    sim = CoSimulation(step_size=0.01, stop_time=0.1)
    sim.add_fmu("src", path)
    sim.add_fmu("dst", path)
    sim.connect("src.y", "dst.u")
    with sim.session() as s:
        dirs = [i.unzip_dir for i in s._insts.values()]
        with pytest.raises(CoSimulationError) as err:
            s.run(start_values={"src": {"u": 6.5}}, strict=True)
        r = s.run(start_values={"src": {"u": 1.0}}, strict=True)
    e, f = err.value, fresh_err.value
    assert (str(e), e.instance, e.function, e.time, e.log) == (
        str(f),
        f.instance,
        f.function,
        f.time,
        f.log,
    )
    assert e.instance == "dst" and "tick k = 1" in str(e)
    assert_same_run(r, ok)
    # unzipped once: into the unzip cache (kept there) or a temporary folder (removed)
    from robotfmu.master import cachedir

    cached = Path(dirs[0]).parent == cachedir.cache_dir() / "fmus"
    assert len(set(dirs)) == 1 and (cached or not os.path.exists(dirs[0]))


def test_two_open_sessions_keep_their_fmi2_logs_apart(built_fmus):
    """fmpy's FMI 2 logger proxy is process-wide: each session's messages still reach its own
    instances (routed by componentEnvironment), also with the same instance names."""
    (plant,) = _need(built_fmus("puma560"), ("plant", 2))
    sims = []
    for _ in range(2):
        sim = CoSimulation(step_size=0.01, stop_time=0.02)
        sim.add_fmu("plant", plant, start_values={f"V{j}": 0.0 for j in range(1, 7)})
        sims.append(sim)
    with sims[0].session() as a, sims[1].session() as b:
        with pytest.raises(CoSimulationError) as err:
            a.run(start_values={"plant": {"V_max2": math.nan}}, strict=True)
        r = b.run(strict=True)
        with pytest.raises(CoSimulationError) as err_b:
            b.run(start_values={"plant": {"V_max3": math.nan}}, strict=True)
    assert err.value.log == [
        "[ERROR] logStatusError fmi2SetReal: V_max2 = nan is not a finite number (t = 0)"
    ]
    assert r.logs == {"plant": []}
    assert len(err_b.value.log) == 1 and "V_max3 = nan" in err_b.value.log[0]


def test_unzipped_folders_are_shared_when_nothing_collides(tmp_path, monkeypatch):
    """Without the unzip cache (tests/test_fmu_cache.py tests it): FMUs without resources/ and
    with distinct binaries share one temporary folder (fewer folders to create and remove); a
    colliding binary or resources/ get a folder of their own; only binaries/ (and resources/)
    are unzipped; cleanup removes all."""
    import zipfile

    from robotfmu.master.fmi_calls import Unzipped

    monkeypatch.setenv("ROBOTFMU_FMU_CACHE", "0")

    def fmu(name, members):
        path = tmp_path / f"{name}.fmu"
        with zipfile.ZipFile(path, "w") as z:
            for m in members:
                z.writestr(m, m)
        return str(path)

    a = fmu("a", ["modelDescription.xml", "binaries/linux64/a.so", "sources/a.c"])
    b = fmu("b", ["modelDescription.xml", "binaries/x86_64-linux/b.so"])
    a2 = fmu("a2", ["modelDescription.xml", "binaries/linux64/a.so"])  # same binary name as a
    r = fmu("r", ["modelDescription.xml", "binaries/linux64/r.so", "resources/table.csv"])
    u = Unzipped()
    fa, fb, fa2, fr = (u.folder(p, n) for p, n in ((a, "a"), (b, "b"), (a2, "a2"), (r, "r")))
    assert fa == fb and len({fa, fa2, fr}) == 3 and u.folder(a, "again") == fa
    assert sorted(str(p.relative_to(fa)) for p in Path(fa).rglob("*") if p.is_file()) == [
        "binaries/linux64/a.so",
        "binaries/x86_64-linux/b.so",
    ]
    assert (Path(fr) / "resources" / "table.csv").read_text() == "resources/table.csv"
    assert not (Path(fa2) / "sources").exists()
    assert u.folder(str(tmp_path), "dir") == str(tmp_path)  # an extracted FMU: as it is
    u.cleanup()
    assert not any(os.path.exists(f) for f in (fa, fa2, fr)) and tmp_path.exists()


def test_per_run_start_values_by_name(built_fmus):
    """A session run takes the controller's switches by their value names, as add_fmu does
    (method 'tustin' is 0), and refuses an unknown name with the choices."""
    fmus = built_fmus("puma560")
    plant, ctrl = _need(fmus, ("plant", 3), ("controller", 3))
    sim = paper_pair(plant, ctrl, stop=0.2)
    with sim.session() as s:
        named = quiet_run(s.run, start_values={"controller": {"method": "tustin"}})
        with pytest.raises(ConfigurationError, match="method = 'tustn'.*'tustin'"):
            s.run(start_values={"controller": {"method": "tustn"}})
    fresh = quiet_run(paper_pair(plant, ctrl, stop=0.2, method=0).run)
    assert_same_run(named, fresh)
    assert not np.array_equal(named["controller.V2"], quiet_run(sim.run)["controller.V2"])
