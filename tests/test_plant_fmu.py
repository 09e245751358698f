"""The plant FMU (fmu_src/plant + robot dynamics + DOPRI5) run standalone, FMI 3.0 and FMI 2.0.

Physics and numbers: the FMU state over 10 s against the numpy reference model (A's
robotfmu.dynamics, scipy DOP853 at rtol 1e-10); the arm falling under gravity against the
back-EMF brake; amplifier saturation; eq. (1) between currents, load torques and accelerations;
bit-identical FMI 2 / FMI 3 results, source-FMU rebuilds and FMU-state rollback.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import shutil
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.model_description import read_model_description

from robotfmu import dynamics as dyn
from robotfmu.builder import build_fmus
from robotfmu.description import load_robot

# 10 s; 2 s in the sanitizer child (tests/test_sanitizers.py), which runs the same calls to
# check memory safety, while this run checks the numbers over the whole 10 s
T_END = 2.0 if os.environ.get("ROBOTFMU_TEST_SANITIZE") == "1" else 10.0
DT = 0.01
# constant test voltages [V]: the arm moves through ~1-2 rad in 10 s, well inside V_max
V_TEST = {"puma560": [2.0, -5.0, 3.0, 1.0, -1.0, 0.5], "planar2": [3.0, -2.0]}
Q0_TEST = {"puma560": "qn", "planar2": "qz"}


@pytest.fixture(scope="module")
def fmus(request, tmp_path_factory) -> dict[tuple[str, int], Path]:
    """Plant FMUs {(robot, fmi version): path}: the session's shared builds (conftest's
    ``built_fmus``), or built here if that fixture is not there."""
    robots = ("puma560", "planar2")
    try:
        cache = request.getfixturevalue("built_fmus")
    except pytest.FixtureLookupError:
        cache = None
    if cache is not None:
        return {(r, v): Path(p) for r in robots for v, p in cache.kind(r, "plant").items()}
    out = tmp_path_factory.mktemp("plant_fmus")
    built = [p for r in robots for p in build_fmus(r, which=("plant",), out_dir=out)]
    return {(p.stem.split("_plant")[0], int(p.stem[-1])): p for p in built}


@pytest.fixture(scope="module")
def reference(request):
    """``reference(robot, t_span, x0, V, **kw)`` -> ``dyn.simulate``'s (t, x), the numpy
    reference, computed once per test run (conftest's ``once_per_run``: the sanitizer child's run
    of this file reads the one the main run computed, or the other way round)."""
    try:
        once = request.getfixturevalue("once_per_run")
    except pytest.FixtureLookupError:
        once = None

    def ref(robot, t_span, x0, V, **kw):
        if once is None:
            return dyn.simulate(robot, t_span, x0, V, **kw)
        args = pickle.dumps((robot, t_span, x0, V, sorted(kw.items())))
        key = f"numpy_reference_{robot.name}_{hashlib.sha256(args).hexdigest()[:16]}"
        return once(key, lambda: dyn.simulate(robot, t_span, x0, V, **kw))

    return ref


def names(prefix: str, n: int) -> list[str]:
    return [f"{prefix}{j + 1}" for j in range(n)]


def simulate(fmu: Path, n: int, start: dict, stop_time: float = T_END, outputs=("q", "qd")):
    """fmpy.simulate_fmu with communication step DT; returns (t, {family: (N, n) array})."""
    out_names = [name for fam in outputs for name in names(fam, n)]
    res = fmpy.simulate_fmu(
        str(fmu), stop_time=stop_time, output_interval=DT, start_values=start, output=out_names
    )
    return res["time"], {f: np.column_stack([res[x] for x in names(f, n)]) for f in outputs}


def motor(robot):
    """G, Km, Kb, R per joint."""
    return robot.gear_ratio, robot.torque_constant, robot.back_emf_constant, robot.resistance


def start_values(robot, V, q0=None, **extra) -> dict:
    s = dict(zip(names("V", robot.n), [float(v) for v in V], strict=True))
    if q0 is not None:
        s |= dict(zip(names("q_start", robot.n), [float(v) for v in q0], strict=True))
    return s | extra


@pytest.fixture(scope="module")
def runs(fmus):
    """The 10 s constant-voltage runs of both FMI versions, cached for several tests."""
    cache = {}
    for (robot_name, version), path in fmus.items():
        robot = load_robot(robot_name)
        start = start_values(
            robot, V_TEST[robot_name], robot.pose(Q0_TEST[robot_name]), rtol=1e-10, atol=1e-12
        )
        cache[(robot_name, version)] = simulate(path, robot.n, start, outputs=("q", "qd", "i"))
    return cache


# -- the state over 10 s against the numpy reference ------------------------------------------
@pytest.mark.parametrize("robot_name", ["puma560", "planar2"])
def test_state_matches_numpy_reference(runs, reference, robot_name):
    robot = load_robot(robot_name)
    t, out = runs[(robot_name, 3)]
    x0 = np.concatenate([robot.pose(Q0_TEST[robot_name]), np.zeros(robot.n)])
    t_ref, x_ref = reference(
        robot, (0.0, T_END), x0, np.array(V_TEST[robot_name]), rtol=1e-10, atol=1e-10, t_eval=t
    )
    np.testing.assert_allclose(t, t_ref, rtol=0, atol=1e-12)
    assert abs(t[-1] - T_END) < 1e-9 and len(t) == round(T_END / DT) + 1
    # sane motion, not a trivial one: every joint moves
    assert np.all(np.ptp(out["q"], axis=0) > 0.05) and np.abs(out["q"]).max() < 2 * np.pi
    for version in (3, 2):
        t, out = runs[(robot_name, version)]
        np.testing.assert_allclose(out["q"], x_ref[:, : robot.n], rtol=0, atol=1e-7)
        np.testing.assert_allclose(out["qd"], x_ref[:, robot.n :], rtol=0, atol=1e-7)


@pytest.mark.parametrize("robot_name", ["puma560", "planar2"])
def test_fmi2_equals_fmi3_bit_for_bit(runs, robot_name):
    t3, o3 = runs[(robot_name, 3)]
    t2, o2 = runs[(robot_name, 2)]
    np.testing.assert_array_equal(t3, t2)
    for fam in o3:
        np.testing.assert_array_equal(o3[fam], o2[fam])


# -- a source FMU rebuilt by fmpy compile -----------------------------------------------------
def test_rebuilt_source_fmu_gives_same_results(fmus, runs, tmp_path):
    """The FMI 3 source FMU rebuilt by fmpy's CMake project (what ``fmpy compile`` runs)
    reproduces the full 10 s reference-checked run bit for bit (test_build.py covers both
    versions on a short run)."""
    version = 3
    from fmpy.build import build_platform_binary
    from fmpy.util import create_zip_archive

    if shutil.which("cmake") is None:
        pytest.skip("cmake not installed: fmpy compile needs it")
    src = fmus[("puma560", version)]
    unzip = tmp_path / "unzipped"
    with zipfile.ZipFile(src) as zf:
        zf.extractall(unzip)
    shutil.rmtree(unzip / "binaries")  # the rebuilt binary must come from sources/ alone
    (tmp_path / "build").mkdir()
    build_platform_binary(unzip, build_dir=tmp_path / "build")
    rebuilt = tmp_path / f"rebuilt_fmi{version}.fmu"
    create_zip_archive(rebuilt, unzip)
    robot = load_robot("puma560")
    start = start_values(robot, V_TEST["puma560"], robot.pose("qn"), rtol=1e-10, atol=1e-12)
    t, out = simulate(rebuilt, 6, start, outputs=("q", "qd", "i"))
    t_ref, ref = runs[("puma560", version)]
    np.testing.assert_array_equal(t, t_ref)
    for fam in ref:
        np.testing.assert_array_equal(out[fam], ref[fam])


# -- physics: falling under gravity, braked by the back-EMF -----------------------------------
def test_fall_under_gravity_braked_by_back_emf(fmus):
    """V = 0 from qz: the PUMA's upper arm (joint 2) falls; the shorted motor (i = -Kb G qd / R)
    brakes it to a creep where b qd balances gravity: qd ~ -g(q) / b with
    b = G^2 (Bm + Km Kb / R) = 297 N.m.s/rad on joint 2.  Without back-EMF and viscous friction
    the same arm swings freely, an order of magnitude faster."""
    robot = load_robot("puma560")
    b = robot.electrical_damping
    G, Km, Kb, R = motor(robot)
    # electrical part ~288 N.m.s/rad (the number the design quotes) + viscous: 297.2
    assert (G**2 * Km * Kb / R)[1] == pytest.approx(287.7, abs=0.1)
    assert b[1] == pytest.approx(297.2, abs=0.1)
    start = start_values(robot, np.zeros(6))  # q_start = qz (the table's default)
    t, out = simulate(fmus[("puma560", 3)], 6, start, stop_time=2.0, outputs=("q", "qd", "i"))
    q, qd = out["q"], out["qd"]
    assert np.all(np.isfinite(q))
    g0 = dyn.gravity_torque(robot, robot.pose("qz"))
    assert abs(g0[1]) > 30  # a real gravity load on joint 2 at qz (arm horizontal)
    # falls: joint 2 moves in the direction gravity pushes it (the sign of -g2)
    assert np.sign(q[-1, 1]) == np.sign(-g0[1]) and abs(q[-1, 1]) > 0.1
    # terminal-velocity regime after the mechanical transient (D22 / b2 ~ 15 ms): qd = -g/b
    late = t > 0.3
    pred = np.array([-dyn.gravity_torque(robot, qk) / b for qk in q[late]])
    np.testing.assert_allclose(qd[late][:, 1], pred[:, 1], rtol=0.02)
    np.testing.assert_allclose(qd[late][:, 2], pred[:, 2], rtol=0.05, atol=2e-3)
    # and exactly the numpy model's acceleration there: small against the velocity scale / tau
    for k in np.flatnonzero(late)[::50]:
        qdd = dyn.forward_dynamics(robot, q[k], qd[k], np.zeros(6))
        assert abs(qdd[1]) < 0.05 * abs(qd[k, 1]) * b[1] / 4.0
    # the motor currents are generator currents: i = -Kb G qd / R, opposing the motion
    i_pred = -Kb * G * qd / R
    np.testing.assert_allclose(out["i"], i_pred, rtol=1e-12, atol=1e-12)
    # undamped (Bm = Kb = 0): much faster
    free = start | {f"Kb{j + 1}": 0.0 for j in range(6)} | {f"Bm{j + 1}": 0.0 for j in range(6)}
    _, out_free = simulate(fmus[("puma560", 3)], 6, free, stop_time=2.0)
    assert np.abs(out_free["qd"][:, 1]).max() > 10 * np.abs(qd[:, 1]).max()
    assert np.abs(qd[:, 1]).max() < 0.5


# -- saturation at the amplifier ----------------------------------------------------------------
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_saturation_gives_exactly_the_vmax_result(fmus, sign):
    robot = load_robot("puma560")
    assert robot.voltage_limit[1] == 40.0
    fmu = fmus[("puma560", 3)]
    fam = ("q", "qd", "i")

    def run(v2: float):
        V = np.zeros(6)
        V[1] = sign * v2
        return simulate(fmu, 6, start_values(robot, V), stop_time=1.0, outputs=fam)[1]

    at_100, at_40, at_39 = run(100.0), run(40.0), run(39.0)
    for f in fam:
        np.testing.assert_array_equal(at_100[f], at_40[f])
    assert np.abs(at_40["q"][:, 1] - at_39["q"][:, 1]).max() > 1e-3  # the limit is not global
    # the saturated current at t = 0 (arm at rest): i = V_max / R
    assert at_100["i"][0, 1] == pytest.approx(sign * 40.0 / robot.resistance[1], rel=1e-14)


# -- eq. (1): currents and load torques at sampled instants ---------------------------------------
def test_currents_and_load_torques_satisfy_eq1(fmus):
    """i = (V - Kb G qd) / R, tau_l = G Km i - G^2 (Jm qdd + Bm qd), and tau_l equals the
    rigid-arm torque of eq. (2) (numpy rne) -- with qdd from the numpy model at the FMU's sampled
    state, and (looser) from finite differences of the FMU's qd."""
    robot = load_robot("puma560")
    V = np.array(V_TEST["puma560"])
    start = start_values(robot, V, robot.pose("qn"), rtol=1e-10, atol=1e-12)
    fam = ("q", "qd", "i", "tau")
    t, out = simulate(fmus[("puma560", 3)], 6, start, stop_time=2.0, outputs=fam)
    q, qd, i, tau = out["q"], out["qd"], out["i"], out["tau"]
    G, Km, Kb, R = motor(robot)
    Jm, Bm = robot.motor_inertia, robot.viscous_friction
    np.testing.assert_allclose(i, (V - Kb * G * qd) / R, rtol=1e-13, atol=1e-13)
    for k in range(5, len(t) - 5, 20):
        qdd = dyn.forward_dynamics(robot, q[k], qd[k], V)
        eq1 = G * Km * i[k] - G**2 * (Jm * qdd + Bm * qd[k])
        np.testing.assert_allclose(tau[k], eq1, rtol=1e-10, atol=1e-10)
        rigid = dyn.rne(robot, q[k], qd[k], qdd)
        np.testing.assert_allclose(tau[k], rigid, rtol=1e-9, atol=1e-9)
        qdd_fd = (qd[k + 1] - qd[k - 1]) / (2 * DT)
        eq1_fd = G * Km * i[k] - G**2 * (Jm * qdd_fd + Bm * qd[k])
        np.testing.assert_allclose(tau[k], eq1_fd, rtol=0, atol=1e-2 * np.abs(tau).max())


# -- encoder quantization -----------------------------------------------------------------------
def test_encoder_quantization(fmus):
    robot = load_robot("puma560")
    N = 1000
    start = start_values(robot, V_TEST["puma560"], robot.pose("qn"), enc_counts=N)
    _, out = simulate(fmus[("puma560", 3)], 6, start, stop_time=1.0, outputs=("q", "q_enc"))
    q, q_enc = out["q"], out["q_enc"]
    G = robot.gear_ratio
    expected = np.round(G * q * N / (2 * np.pi)) * 2 * np.pi / (G * N)
    np.testing.assert_allclose(q_enc, expected, rtol=1e-15, atol=1e-15)
    step = 2 * np.pi / (np.abs(G) * N)  # one motor count at the link [rad]
    assert np.all(np.abs(q_enc - q) <= 0.5 * step * (1 + 1e-12))
    assert np.any(q_enc != q)
    ideal = simulate(fmus[("puma560", 3)], 6, start | {"enc_counts": 0}, 1.0, ("q", "q_enc"))[1]
    np.testing.assert_array_equal(ideal["q_enc"], ideal["q"])


# -- low-level: direct feedthrough, FMU state rollback, bad parameters ----------------------------
class Plant:
    """The plant FMU through fmpy's low-level API (FMI 2 or 3), with its log captured."""

    def __init__(self, path: Path, unzip: Path, start: dict | None = None):
        self.md = read_model_description(str(path))
        self.version = int(self.md.fmiVersion[0])
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.log: list[str] = []
        if not unzip.exists():
            fmpy.extract(str(path), str(unzip))
        ident = self.md.coSimulation.modelIdentifier
        if self.version == 3:
            from fmpy.fmi3 import FMU3Slave

            self.fmu = FMU3Slave(guid=self.md.guid, unzipDirectory=str(unzip),
                                 modelIdentifier=ident, instanceName="plant")  # fmt: skip
            self.fmu.instantiate(logMessage=self._log3)
            self.fmu.enterInitializationMode(startTime=0.0)
        else:
            from fmpy import calloc, free
            from fmpy.fmi2 import (
                FMU2Slave,
                fmi2CallbackAllocateMemoryTYPE,
                fmi2CallbackFreeMemoryTYPE,
                fmi2CallbackFunctions,
                fmi2CallbackLoggerTYPE,
            )

            self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=str(unzip),
                                 modelIdentifier=ident, instanceName="plant")  # fmt: skip
            cb = fmi2CallbackFunctions()
            cb.logger = fmi2CallbackLoggerTYPE(self._log2)
            cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            self._cb = cb
            self.fmu.instantiate(callbacks=cb)
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()
        for name, value in (start or {}).items():
            self.set(name, value)

    def _log3(self, env, status, category, message):
        self.log.append(message.decode())

    def _log2(self, env, name, status, category, message):
        self.log.append(message.decode())

    def set(self, name: str, value: float) -> None:
        if name == "enc_counts":
            setter = self.fmu.setInt32 if self.version == 3 else self.fmu.setInteger
        else:
            setter = self.fmu.setFloat64 if self.version == 3 else self.fmu.setReal
        setter([self.vr[name]], [value])

    def get(self, names_: list[str]) -> np.ndarray:
        getter = self.fmu.getFloat64 if self.version == 3 else self.fmu.getReal
        return np.array(getter([self.vr[n] for n in names_]))

    def initialize(self) -> None:
        self.fmu.exitInitializationMode()

    def step(self, t: float, h: float) -> None:
        self.fmu.doStep(t, h)

    def close(self) -> None:
        try:
            self.fmu.terminate()
        except Exception:  # noqa: BLE001 -- an instance in Error mode cannot terminate
            pass
        self.fmu.freeInstance()


@pytest.mark.parametrize("version", [3, 2])
def test_outputs_follow_a_new_input_at_once(fmus, tmp_path, version):
    """i and tau depend directly on V: set V at t, get i(t) = (V - Kb G qd(t)) / R right away."""
    robot = load_robot("puma560")
    p = Plant(fmus[("puma560", version)], tmp_path / "u")
    p.initialize()
    for k in range(10):
        p.step(k * DT, DT)
    qd = p.get(names("qd", 6))
    i_before = p.get(names("i", 6))
    V = np.array([5.0, -7.0, 3.0, 2.0, -2.0, 1.0])
    for j in range(6):
        p.set(f"V{j + 1}", V[j])
    np.testing.assert_array_equal(p.get(names("qd", 6)), qd)  # the state did not move
    i = p.get(names("i", 6))
    G, Kb, R = robot.gear_ratio, robot.back_emf_constant, robot.resistance
    np.testing.assert_allclose(i, (V - Kb * G * qd) / R, rtol=1e-14, atol=1e-14)
    assert np.all(i != i_before)
    p.close()


@pytest.mark.parametrize("version", [3, 2])
def test_state_rollback_reproduces_the_run_bit_for_bit(fmus, tmp_path, version):
    """Get the FMU state mid-run (integrator step-size memory included), run on with changing
    inputs, restore, run the same again: identical bits; likewise through serialization."""
    p = Plant(fmus[("puma560", version)], tmp_path / "s", {"rtol": 1e-9})
    p.initialize()
    out_names = names("q", 6) + names("qd", 6) + names("i", 6) + names("tau", 6)
    rng = np.random.default_rng(7)
    V_seq = rng.uniform(-20, 20, (60, 6))

    def run(k0: int, k1: int) -> np.ndarray:
        rows = []
        for k in range(k0, k1):
            for j in range(6):
                p.set(f"V{j + 1}", V_seq[k, j])
            p.step(k * DT, DT)
            rows.append(p.get(out_names))
        return np.array(rows)

    run(0, 20)
    state = p.fmu.getFMUState()
    blob = p.fmu.serializeFMUState(state)
    first = run(20, 60)
    p.fmu.setFMUState(state)
    again = run(20, 60)
    np.testing.assert_array_equal(again, first)
    restored = p.fmu.deserializeFMUState(blob)
    p.fmu.setFMUState(restored)
    third = run(20, 60)
    np.testing.assert_array_equal(third, first)
    p.fmu.freeFMUState(state)
    p.fmu.freeFMUState(restored)
    p.close()


@pytest.mark.parametrize(
    ("robot_name", "start", "message"),
    [
        # D(q_start) singular: no mass, no inertia, no motor inertia anywhere
        (
            "planar2",
            {"m1": 0.0, "m2": 0.0, "Jm1": 0.0, "Jm2": 0.0, "Izz1": 0.0, "Izz2": 0.0,
             "Ixx1": 0.0, "Iyy1": 0.0, "Ixx2": 0.0, "Iyy2": 0.0},
            "mass matrix D(q) at q_start is not positive definite",
        ),
        # a non-physical inertia tensor: |Ixy| > sqrt(Ixx Iyy)
        ("planar2", {"Ixy2": 0.5}, "link 2 inertia (Ixx2 = 0.001, Iyy2 = 0.001"),
        # a joint axis that is no direction (the FMU normalizes any other)
        ("planar2", {"ax2": 0.0, "ay2": 0.0, "az2": 0.0},
         "ax2 = 0, ay2 = 0, az2 = 0: the axis of joint 2 must be a nonzero vector"),
    ],
)  # fmt: skip
def test_inconsistent_parameters_are_refused_at_initialization(
    fmus, tmp_path, robot_name, start, message
):
    p = Plant(fmus[(robot_name, 3)], tmp_path / "b", start)
    with pytest.raises(fmpy.fmi1.FMICallException):
        p.initialize()
    assert any(message in m for m in p.log), p.log
    p.close()


@pytest.mark.parametrize(("name", "value"), [("R2", -2.1), ("G1", 0.0), ("rtol", 0.0)])
def test_bad_parameter_values_are_refused_with_a_message(fmus, tmp_path, name, value):
    p = Plant(fmus[("puma560", 3)], tmp_path / "v")
    with pytest.raises(fmpy.fmi1.FMICallException):
        p.set(name, value)
    assert any(name in m and f"{value:g}" in m for m in p.log), p.log
    p.close()


# -- Coulomb friction, tunable voltage limit, integrator failure ---------------------------------
def test_coulomb_friction_matches_numpy(fmus, reference):
    """coulomb_friction = true: motor-side Tc+ / Tc- (times G at the link) as in the numpy model.
    Voltages strong enough that no joint sticks: the numpy reference has no stick band (a
    sticking joint chatters there), the FMU's does (test_coulomb_stick_slip)."""
    robot = load_robot("puma560")
    V = np.array([10.0, -10.0, 10.0, 5.0, -5.0, 5.0])
    q0 = robot.pose("qn")
    start = start_values(robot, V, q0, rtol=1e-10, atol=1e-12, coulomb_friction=True)
    t, out = simulate(fmus[("puma560", 3)], 6, start, stop_time=1.0)
    x0 = np.concatenate([q0, np.zeros(6)])
    _, x_ref = reference(robot, (0, 1.0), x0, V, rtol=1e-10, atol=1e-10, t_eval=t, coulomb=True)
    np.testing.assert_allclose(out["q"], x_ref[:, :6], rtol=0, atol=1e-7)
    np.testing.assert_allclose(out["qd"], x_ref[:, 6:], rtol=0, atol=1e-7)
    _, x_free = reference(robot, (0, 1.0), x0, V, rtol=1e-8, atol=1e-8, t_eval=t)
    assert np.abs(x_free[:, :6] - out["q"]).max() > 0.1  # the friction is really in there


@pytest.mark.parametrize("version", [3, 2])
def test_voltage_limit_is_tunable_during_the_run(fmus, tmp_path, version):
    """V_max is tunable: lowered to 10 V mid-run, a 40 V command then acts exactly as 10 V."""
    results = []
    for v2 in (40.0, 10.0):
        p = Plant(fmus[("puma560", version)], tmp_path / f"t{v2:g}")
        p.initialize()
        p.set("V2", 25.0)
        for k in range(10):
            p.step(k * DT, DT)
        p.set("V_max2", 10.0)
        p.set("V2", v2)
        rows = []
        for k in range(10, 30):
            p.step(k * DT, DT)
            rows.append(p.get(names("q", 6) + names("qd", 6) + names("i", 6)))
        results.append(np.array(rows))
        p.close()
    np.testing.assert_array_equal(results[0], results[1])
    robot = load_robot("puma560")
    G, Km, Kb, R = motor(robot)
    i2, qd2 = results[0][-1, 13], results[0][-1, 7]
    assert i2 == pytest.approx((10.0 - Kb[1] * G[1] * qd2) / R[1], rel=1e-12)


def test_integrator_failure_is_an_error_with_time_and_reason(fmus, tmp_path):
    """A (nearly) massless planar2 arm with its strong back-EMF damping is so stiff that the
    explicit integrator would need ~1e9 steps per communication step: doStep fails with an
    error naming the time and the reason, the instance goes to Error mode, nothing crashes."""
    tiny = {f"{f}{j}": 1e-12 for f in ("Jm", "Ixx", "Iyy", "Izz") for j in (1, 2)}
    p = Plant(fmus[("planar2", 3)], tmp_path / "f", tiny | {"m1": 1e-9, "m2": 1e-9})
    p.initialize()
    with pytest.raises(fmpy.fmi1.FMICallException):
        p.step(0.0, DT)
    msg = " ".join(p.log)
    assert "doStep [0, 0.01]: integration failed at t = " in msg
    assert "too many internal steps" in msg and "h_max = 0.01" in msg
    with pytest.raises(fmpy.fmi1.FMICallException):  # Error mode: no further stepping
        p.step(0.0, DT)
    p.close()


def test_coulomb_stick_slip(fmus):
    """A joint whose motor torque stays below breakaway sticks (exactly, for as long as it
    stays below), instead of the friction chattering at every integrator step.  PUMA in the
    ready pose, only joint 1 driven (no gravity about its axis): breakaway at Km V / R = Tc+,
    V* = 0.395 * 2.1 / 0.228 = 3.638 V.  Just above it, joint 1 creeps at the velocity where
    the damping b1 = G^2 (Bm + Km Kb / R) absorbs the excess torque."""
    robot = load_robot("puma560")
    qr = robot.pose("qr")
    G, Km, Kb, R = motor(robot)
    tc = robot.coulomb_friction_pos[0]
    assert tc * R[0] / Km[0] == pytest.approx(3.638, abs=1e-3)
    fam = ("q", "qd", "i", "tau")

    def run(V1: float):
        start = start_values(robot, [V1, 0, 0, 0, 0, 0], qr, coulomb_friction=True)
        return simulate(fmus[("puma560", 3)], 6, start, stop_time=1.0, outputs=fam)[1]

    held = run(3.60)
    np.testing.assert_array_equal(held["q"], np.tile(qr, (len(held["q"]), 1)))  # nothing moves
    np.testing.assert_array_equal(held["qd"], 0.0)
    # stuck joint: no load torque reaches the (static, gravity-free) link 1
    assert np.abs(held["tau"][:, 0]).max() < 1e-12
    slips = run(3.68)
    excess = G[0] * (Km[0] * 3.68 / R[0] - tc)  # link-side torque beyond breakaway [N.m]
    b1 = robot.electrical_damping[0]
    assert slips["qd"][-1, 0] == pytest.approx(excess / b1, rel=1e-3)
    assert slips["qd"][-1, 0] < 0  # G1 < 0: a positive voltage turns joint 1 negative
    # the FMU survives the stick-slip run that would chatter without the stick band
    V = np.array(V_TEST["puma560"])
    start = start_values(robot, V, robot.pose("qn"), coulomb_friction=True)
    _, out = simulate(fmus[("puma560", 3)], 6, start, stop_time=2.0)
    assert out["q"][-1, 0] == robot.pose("qn")[0]  # joint 1 (2 V < 3.638 V) never moved
    assert abs(out["q"][-1, 1] - robot.pose("qn")[1]) > 0.1  # joint 2 (gravity) did


def test_modified_dh_robot_matches_numpy(request, tmp_path_factory, reference):
    """puma560_akb (written in modified DH, converted into placements + axes when loaded), 1 s."""
    try:
        path = Path(request.getfixturevalue("built_fmus").kind("puma560_akb", "plant", (3,))[3])
    except pytest.FixtureLookupError:
        out = tmp_path_factory.mktemp("akb")
        path = build_fmus("puma560_akb", fmi_versions=("3.0",), which=("plant",), out_dir=out)[0]
    robot = load_robot("puma560_akb")
    V = np.array(V_TEST["puma560"])
    q0 = robot.pose("qn")
    t, out = simulate(path, 6, start_values(robot, V, q0, rtol=1e-10, atol=1e-12), 1.0)
    x0 = np.concatenate([q0, np.zeros(6)])
    _, x_ref = reference(robot, (0, 1.0), x0, V, rtol=1e-10, atol=1e-10, t_eval=t)
    np.testing.assert_allclose(out["q"], x_ref[:, :6], rtol=0, atol=1e-7)
    np.testing.assert_allclose(out["qd"], x_ref[:, 6:], rtol=0, atol=1e-7)
    assert np.ptp(out["q"][:, 1]) > 0.01


def _reevaluating_build(fmu: Path, folder: Path, version: int) -> Path:
    """The same FMU rebuilt from its own sources/ with -DPLANT_REEVALUATE_DYNAMICS=1: the plant
    evaluates the forward dynamics anew for every output computation (no reuse of the
    integrator's stages). Returned as an extracted FMU directory."""
    from robotfmu.builder.compile import compile_sources, model_identifier

    with zipfile.ZipFile(fmu) as z:
        z.extractall(folder)
    ident = model_identifier("puma560", "plant")
    platform = "x86_64-linux" if version == 3 else "linux64"
    compile_sources(
        folder / "sources",
        folder / "binaries" / platform / f"{ident}.so",
        extra_cflags=("-DPLANT_REEVALUATE_DYNAMICS=1",),
    )
    return folder


@pytest.mark.parametrize("version", [3, 2])
def test_dynamics_reuse_changes_no_bit(built_fmus, tmp_path, version):
    """Issue 10's cut of the plant's per-step path: the outputs after doStep take q'' from the
    integrator's last stage, and the outputs recomputed after V is set seed the next doStep's
    first stage. Closed loop with the controller FMU (2 s, the move), same-step (both reuses)
    and Jacobi (V set after the reads), Coulomb friction on and off: every output of both FMUs
    equals the build that re-evaluates the dynamics, bit for bit."""
    import warnings

    from robotfmu.master import CoSimulation, CoSimulationWarning

    fmus = built_fmus("puma560")
    ref = _reevaluating_build(fmus[("plant", version)], tmp_path / "ref", version)
    results = {}
    for label, plant in (("reuse", fmus[("plant", version)]), ("reevaluate", ref)):
        sim = CoSimulation(step_size=DT, stop_time=2.0)
        sim.add_fmu("plant", str(plant))
        sim.add_fmu("controller", fmus[("controller", version)])
        sim.connect_by_name("plant", "controller")
        sim.connect_by_name("controller", "plant")
        with warnings.catch_warnings(), sim.session() as s:
            warnings.simplefilter("ignore", CoSimulationWarning)
            results[label] = [
                s.run(start_values={"plant": pv}, exchange=ex)
                for pv in ({}, {"coulomb_friction": True})
                for ex in ("same-step", "jacobi")
            ]
    for a, b in zip(results["reuse"], results["reevaluate"], strict=True):
        assert a.names == b.names and a.engine == b.engine
        for n in a.names:
            assert a[n].tobytes() == b[n].tobytes(), n
    friction = results["reuse"][2]
    assert np.ptp(friction["plant.tau2"]) > 1.0 and np.ptp(friction["plant.q2"]) > 0.5
    assert not np.array_equal(friction["plant.tau2"], results["reuse"][0]["plant.tau2"])


# -- issue 19: a non-unit joint axis given to the FMU --------------------------------------------
@pytest.mark.parametrize("version", [3, 2])
def test_non_unit_axis_parameters_are_normalized(fmus, reference, version):
    """The FMU's axis parameters ax/ay/az of every joint set to random directions: the run
    matches the numpy reference of the robot with those unit axes (1 s, 1e-7), and the same
    directions given with lengths 0.01 .. 40 give the same run (the FMU normalizes; used as
    given, the lengths would scale every joint's kinematics)."""
    robot = load_robot("puma560")
    rng = np.random.default_rng(190)
    axes = rng.normal(size=(6, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    lengths = [0.01, 2.5, 40.0, 0.3, 7.0, 1.0 + 2**-20]
    V = np.array(V_TEST["puma560"])
    q0 = robot.pose("qn")

    def run(scale):
        extra = {
            f"a{c}{j + 1}": float(scale[j] * axes[j][k])
            for j in range(6)
            for k, c in enumerate("xyz")
        }
        start = start_values(robot, V, q0, rtol=1e-10, atol=1e-12, **extra)
        return simulate(fmus[("puma560", version)], 6, start, 1.0)

    t, unit = run([1.0] * 6)
    _, scaled = run(lengths)
    ref_robot = robot.replace(joint_axis=axes)
    x0 = np.concatenate([q0, np.zeros(6)])
    _, x_ref = reference(ref_robot, (0, 1.0), x0, V, rtol=1e-10, atol=1e-10, t_eval=t)
    np.testing.assert_allclose(unit["q"], x_ref[:, :6], rtol=0, atol=1e-7)
    np.testing.assert_allclose(unit["qd"], x_ref[:, 6:], rtol=0, atol=1e-7)
    for fam in ("q", "qd"):
        np.testing.assert_allclose(scaled[fam], unit[fam], rtol=0, atol=1e-9)
    assert np.all(np.ptp(unit["q"], axis=0) > 1e-3)  # every joint moved
