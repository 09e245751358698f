"""Any serial arm from its URDF (robotfmu.urdf, robotfmu import-urdf) against Pinocchio loading
the same URDF: M(q), g(q), inverse and forward dynamics at 100 random states, numpy model and C
dynamics, to 1e-12 relative; small URDFs written here (rotated axes, non-zero rpy, fixed joints
to merge, a continuous joint) and the two shipped arms (their URDFs ship in
robotfmu/robots/urdf). Bad URDFs: one clear error each, naming the element."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from _robot_clib import build_clib, params_from_description
from urdf_samples import MOTORS, _inertial, _joint, _write, twisty_urdf

from robotfmu import dynamics as dy
from robotfmu.description import RobotDescriptionError, from_dict, load_robot
from robotfmu.description_toml import dump_description, general_table
from robotfmu.urdf import UrdfError, import_urdf, write_urdf

pin = pytest.importorskip("pinocchio")

URDF_DIR = Path(__file__).resolve().parents[1] / "src" / "robotfmu" / "robots" / "urdf"


def _robot(path, motors=None, **kw):
    table, _ = import_urdf(path, motors or MOTORS, **kw)
    return from_dict(table, origin=str(path))


def _pin_model(path, lock=()):
    model = pin.buildModelFromUrdf(str(path))
    if lock:
        ids = [model.getJointId(n) for n in lock]
        model = pin.buildReducedModel(model, ids, pin.neutral(model))
    return model


def _pin_q(model, q):
    """Pinocchio's configuration of joint angles q (a continuous joint is [cos q, sin q])."""
    out, k = [], 0
    for jm in model.joints[1:]:
        if jm.nq == 2:
            out += [np.cos(q[k]), np.sin(q[k])]
        else:
            out.append(q[k])
        k += 1
    return np.array(out)


@pytest.fixture(scope="module")
def clib(tmp_path_factory):
    return build_clib(tmp_path_factory.mktemp("c_urdf"))


def _compare(robot, model, clib, tip_frame=None, count=100, seed=0):
    """Largest relative errors of (M, g, rnea, aba, tool pose) over ``count`` random states,
    numpy and C, against Pinocchio (armature = G^2 Jm; aba torque = u - b qd)."""
    assert [model.names[i] for i in range(1, model.njoints)] == list(robot.joint_names)
    model.armature = robot.reflected_motor_inertia
    data = model.createData()
    p = params_from_description(robot)
    rng = np.random.default_rng(seed)
    lo, hi = robot.sampling_limits()
    err = dict.fromkeys(("M", "g", "rnea", "aba", "C M", "C rnea", "C aba", "fk"), 0.0)

    def rel(key, a, ref):
        err[key] = max(err[key], float(np.abs(a - ref).max() / np.abs(ref).max()))

    for _ in range(count):
        q = rng.uniform(lo, hi)
        qd, qdd = rng.uniform(-2, 2, robot.n), rng.uniform(-5, 5, robot.n)
        V = rng.uniform(-20, 20, robot.n)
        qp = _pin_q(model, q)
        M = pin.crba(model, data, qp)
        M = np.triu(M) + np.triu(M, 1).T
        rel("M", dy.mass_matrix(robot, q), M)
        rel("C M", clib.mass_matrix(p, q), M)
        rel("g", dy.gravity_torque(robot, q), pin.computeGeneralizedGravity(model, data, qp))
        model.armature = np.zeros(robot.n)
        tau = pin.rnea(model, data, qp, qd, qdd)
        model.armature = robot.reflected_motor_inertia
        rel("rnea", dy.rne(robot, q, qd, qdd), tau)
        rel("C rnea", clib.rne(p, q, qd, qdd), tau)
        u = robot.input_gain * V
        a = pin.aba(model, data, qp, qd, u - robot.electrical_damping * qd)
        rel("aba", dy.forward_dynamics(robot, q, qd, V, saturate=False), a)
        rel("C aba", clib.forward_dynamics(p, q, qd, u), a)
        if tip_frame is not None:
            pin.framesForwardKinematics(model, data, qp)
            T = data.oMf[model.getFrameId(tip_frame)].homogeneous
            err["fk"] = max(err["fk"], float(np.abs(dy.fkine(robot, q) - T).max()))
    return err


def test_small_urdf_against_pinocchio(tmp_path, clib):
    path = _write(tmp_path, twisty_urdf())
    table, notes = import_urdf(path, MOTORS, tip="tool")
    robot = from_dict(table, origin=str(path))
    assert robot.joint_names == ("j1", "j2", "j3", "j4", "j5")
    assert robot.joint_type[0] == "continuous" and np.isinf(robot.q_max[0])
    # fixed children merged: l2 carries the sensor, l5 the flange (no inertial) and the tool
    np.testing.assert_allclose(robot.mass, [2.0, 1.5 + 0.3, 1.1, 0.6, 0.4 + 0.25])
    assert any("to_sensor" in n for n in notes)
    np.testing.assert_allclose(robot.joint_axis[1], [0, 0.6, 0.8])
    err = _compare(robot, _pin_model(path), clib, tip_frame="tool")
    assert max(err.values()) < 1e-12, err
    # the joint variables are the URDF's: same zero, same sign (tool pose checked above), and
    # a non-unit axis in the URDF is normalized as Pinocchio does
    path2 = _write(tmp_path, twisty_urdf(joints={"j2": _joint("j2", "revolute", "l1", "l2",
                   "0.05 0.1 0.2", "0.3 -0.4 0.2", "0 3 4")}), "r2.urdf")  # fmt: skip
    r2 = _robot(path2, tip="tool")
    np.testing.assert_allclose(r2.joint_axis[1], [0, 0.6, 0.8], rtol=0, atol=1e-16)
    assert max(_compare(r2, _pin_model(path2), clib, count=10).values()) < 1e-12


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_shipped_arms_against_pinocchio(name, clib):
    """The shipped descriptions (converted from robotfmu/robots/urdf/*.urdf) against Pinocchio
    loading the URDF itself (the Panda with its two finger joints locked at 0)."""
    robot = load_robot(name)
    urdf, lock, tip = {
        "ur5": ("ur5_robot.urdf", (), "tool0"),
        "panda": ("panda.urdf", ("panda_finger_joint1", "panda_finger_joint2"), "panda_hand_tcp"),
    }[name]
    model = _pin_model(URDF_DIR / urdf, lock)
    err = _compare(robot, model, clib, tip_frame=tip)
    assert max(err.values()) < 1e-12, err


@pytest.mark.parametrize(
    ("name", "urdf", "kw"),
    [
        ("ur5", "ur5_robot.urdf", {"tip": "tool0"}),
        ("panda", "panda.urdf", {"tip": "panda_hand_tcp",
                                 "fix": {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}}),
    ],
)  # fmt: skip
def test_shipped_descriptions_are_the_conversion(name, urdf, kw):
    """ur5.toml / panda.toml are exactly what import-urdf makes of the shipped URDF and motor
    table today (one source of truth: regenerate with the command in their header)."""
    table, _ = import_urdf(URDF_DIR / urdf, URDF_DIR / f"{name}_motors.toml", **kw)
    fresh, shipped = from_dict(table), load_robot(name)
    for attr in ("joint_xyz", "joint_rpy", "joint_axis", "mass", "com", "inertia", "tool",
                 "gear_ratio", "motor_inertia", "viscous_friction", "torque_constant",
                 "resistance", "q_min", "q_max", "qd_max", "tau_max"):  # fmt: skip
        np.testing.assert_array_equal(getattr(fresh, attr), getattr(shipped, attr), attr)
    assert fresh.joint_names == shipped.joint_names and fresh.start_pose == shipped.start_pose
    assert shipped.source_file.startswith(urdf) and "sha256" in shipped.source_file
    assert shipped.assumed["electrical"] and "ASSUMED" in shipped.sources["electrical"]
    # the paper's 1 rad moves stay within the limits from the start pose
    q0 = shipped.q_start
    assert np.all(q0 >= shipped.q_min) and np.all(q0 + 1.0 <= shipped.q_max)
    from robotfmu.control import QuinticTrajectory

    assert QuinticTrajectory.for_robot(shipped).limit_violations(shipped) == []


def test_written_back_urdf_and_general_toml(tmp_path, clib):
    """A DH description (PUMA 560, standard DH) written as URDF (write_urdf) loads into
    Pinocchio with the same dynamics and tool pose; written as a general-form TOML it loads back
    into the same model."""
    puma = load_robot("puma560")
    path = _write(tmp_path, write_urdf(puma), "puma.urdf")
    err = _compare(puma, _pin_model(path), clib, tip_frame="tool", count=30)
    assert max(err.values()) < 1e-12, err
    back = from_dict(
        __import__("tomllib").loads(dump_description(general_table(puma))), origin="general"
    )
    assert back.convention == "general"
    q = np.random.default_rng(3).uniform(-2, 2, (20, 6))
    np.testing.assert_allclose(dy.mass_matrix(back, q), dy.mass_matrix(puma, q), rtol=1e-15)
    np.testing.assert_allclose(dy.fkine(back, q), dy.fkine(puma, q), atol=1e-15)


def test_cli_import_urdf(tmp_path, capsys):
    from robotfmu.cli import main

    path = _write(tmp_path, twisty_urdf())
    motors = tmp_path / "m.toml"
    motors.write_text(dump_description(MOTORS))
    out = tmp_path / "twisty.toml"
    assert main(["import-urdf", str(path), "--motors", str(motors), "--tip", "tool",
                 "--output-file", str(out)]) == 0  # fmt: skip
    assert "wrote" in capsys.readouterr().out
    robot = load_robot(out)
    assert robot.n == 5 and robot.source_file.startswith("r.urdf")
    assert "robotfmu import-urdf r.urdf --motors m.toml --tip tool" in out.read_text()
    # --out is a folder, as in every command: the description goes in under its robot's name
    argv = ["import-urdf", str(path), "--motors", str(motors), "--tip", "tool"]
    assert main([*argv, "--out", str(tmp_path / "d")]) == 0
    assert load_robot(tmp_path / "d" / f"{robot.name}.toml").n == 5
    # an error is one line on stderr naming the element, exit code 2
    bad = _write(tmp_path, twisty_urdf(links={"l3": ""}), "bad.urdf")
    assert main(["import-urdf", str(bad), "--motors", str(motors), "--output-file", str(out)]) == 2
    assert "link 'l3' (moved by joint 'j3') has no <inertial>" in capsys.readouterr().err


# -- bad URDFs -------------------------------------------------------------------------------------
BAD = [
    ("no chain", {}, {"base": "l3", "tip": "l2"}, r"no chain from base 'l3' to tip 'l2'"),
    (
        "branch",
        {
            "extra": _joint("j2b", "revolute", "l1", "side", axis="0 1 0"),
            "links": {"side": _inertial(0.2)},
        },
        {},
        r"a branch where a chain is expected: link 'l1' has 2 moving branches .*'j2b'",
    ),
    (
        "branch off the chain",
        {
            "extra": _joint("j2b", "revolute", "l1", "side", axis="0 1 0"),
            "links": {"side": _inertial(0.2)},
        },
        {"tip": "tool"},
        r"joint 'j2b' \(revolute, parent 'l1'\) moves a branch off the chain.*--fix j2b",
    ),
    (
        "missing inertial",
        {"links": {"l3": ""}},
        {},
        r"link 'l3' \(moved by joint 'j3'\) has no <inertial>",
    ),
    (
        "zero mass",
        {"links": {"l4": _inertial(0.0)}},
        {},
        r"zero-mass link 'l4' on the chain \(moved by joint 'j4'\)",
    ),
    (
        "unknown joint type",
        {"joints": {"j3": _joint("j3", "screw", "sensor", "l3")}},
        {},
        r"joint\[@name='j3'\].*Invalid joint type: screw",
    ),
    (
        "bad axis",
        {"joints": {"j3": _joint("j3", "revolute", "sensor", "l3", axis="0 0 0")}},
        {},
        r"joint 'j3': <axis xyz=\[0.0, 0.0, 0.0\]> is not a direction",
    ),
    (
        "prismatic on the chain",
        {"joints": {"j3": _joint("j3", "prismatic", "sensor", "l3")}},
        {},
        r"joint 'j3' on the chain is prismatic: not supported",
    ),
    (
        "floating",
        {"joints": {"j3": _joint("j3", "floating", "sensor", "l3", limit=False)}},
        {},
        r"joint 'j3' on the chain has type 'floating'",
    ),
    (
        "revolute without limit",
        {"joints": {"j3": _joint("j3", "revolute", "sensor", "l3", limit=False)}},
        {},
        r"joint 'j3' \(revolute\) has no <limit>",
    ),
    (
        "undefined child",
        {"joints": {"j3": _joint("j3", "revolute", "sensor", "l3x")}},
        {},
        r"joint 'j3' names child link 'l3x', which the URDF does not define",
    ),
    (
        "not an inertia",
        {"links": {"l3": _inertial(1.0, I=(1.0, 1.0, 1.0, 2.0, 0.0, 0.0))}},
        {},
        r"link 'l3': <inertia> is not positive semi-definite",
    ),
    ("not XML", {"extra": "<joint"}, {}, r"cannot parse the URDF"),
]


@pytest.mark.parametrize(("case", "override", "kw", "message"), BAD, ids=[b[0] for b in BAD])
def test_bad_urdf_errors(tmp_path, case, override, kw, message):
    path = _write(tmp_path, twisty_urdf(**override))
    with pytest.raises(UrdfError, match=message):
        import_urdf(path, MOTORS, **kw)


def test_bad_motor_tables_and_fix(tmp_path):
    path = _write(tmp_path, twisty_urdf())
    with pytest.raises(UrdfError, match=r"\[drive\] gear_ratio = \[1.0, 2.0\]: expected one"):
        import_urdf(path, {**MOTORS, "drive": {**MOTORS["drive"], "gear_ratio": [1.0, 2.0]}})
    with pytest.raises(UrdfError, match=r"\[electrical\] resistance is missing"):
        el = {k: v for k, v in MOTORS["electrical"].items() if k != "resistance"}
        import_urdf(path, {**MOTORS, "electrical": el})
    with pytest.raises(UrdfError, match=r"\[drive\] has unknown keys \['gear'\]"):
        import_urdf(path, {**MOTORS, "drive": {**MOTORS["drive"], "gear": 1.0}})
    with pytest.raises(UrdfError, match=r"joints = \['a'\] but the chain's joints are"):
        import_urdf(path, {**MOTORS, "joints": ["a"]})
    with pytest.raises(UrdfError, match=r"--fix 'nope': the URDF has no such joint"):
        import_urdf(path, MOTORS, fix={"nope": 0.0})
    with pytest.raises(UrdfError, match=r"--fix j5=3.0 is outside its limits"):
        import_urdf(path, MOTORS, fix={"j5": 3.0})
    # a frozen joint is merged like a fixed one: four moving joints, l5 + tool into l4
    scalar = {b: {k: (v[0] if isinstance(v, list) else v) for k, v in MOTORS[b].items()}
              for b in ("drive", "electrical")}  # fmt: skip
    r = _robot(path, scalar, fix={"j5": 0.3}, tip="tool")
    assert r.joint_names == ("j1", "j2", "j3", "j4")
    assert r.mass[-1] == pytest.approx(0.6 + 0.4 + 0.25)
    with pytest.raises(UrdfError, match="not found"):
        import_urdf(tmp_path / "missing.urdf", MOTORS)


def test_urdf_damping_and_friction_enter_the_drive(tmp_path):
    """<dynamics damping friction> (link side) become Bm += d/G^2 and Tc+- += -+f/|G|: the
    link-side damping and friction torques are the URDF's."""
    j2 = _joint("j2", "revolute", "l1", "l2", "0.05 0.1 0.2", "0.3 -0.4 0.2", "0 0.6 0.8")
    j2 = j2.replace("</joint>", '<dynamics damping="0.7" friction="1.3"/></joint>')
    r = _robot(_write(tmp_path, twisty_urdf(joints={"j2": j2})))
    G = r.gear_ratio[1]  # -55: negative
    b0 = G**2 * (1e-4 + 0.1 * 0.1 / 1.5)
    assert r.electrical_damping[1] == pytest.approx(b0 + 0.7, rel=1e-12)
    qd = np.array([0.0, 0.5, 0.0, 0.0, 0.0])
    assert dy.coulomb_torque(r, qd)[1] == pytest.approx(1.3, rel=1e-12)
    assert dy.coulomb_torque(r, -qd)[1] == pytest.approx(-1.3, rel=1e-12)


def test_prismatic_refused_in_descriptions():
    table = general_table(load_robot("planar2"))
    table["kinematics"]["type"] = ["revolute", "prismatic"]
    with pytest.raises(RobotDescriptionError, match=r"type\[1\] = 'prismatic'.*not supported"):
        from_dict(table)
    table["kinematics"]["type"] = ["revolute", "continuous"]
    table["limits"]["q_min_deg"] = [-180.0, -np.inf]
    table["limits"]["q_max_deg"] = [180.0, np.inf]
    r = from_dict(table)
    assert r.sampling_limits()[1][1] == np.pi
    table["kinematics"]["type"] = ["revolute", "revolute"]
    with pytest.raises(RobotDescriptionError, match=r"joint 2 .* is revolute: its limits"):
        from_dict(table)


# -- downstream: the FMUs of a 7-joint arm ---------------------------------------------------
def test_panda_fmus_cosimulate_the_paper_scenario(arm_runs):
    """The plant and controller FMUs of the 7-joint Panda (FMI 3.0, tests/conftest.py's
    ``arm_runs``) co-simulated by the master with the default controller over the first second
    of the paper's scenario (every joint +1 rad in 2 s from the start pose) equal the monolithic
    sampled-data simulation to 1e-6 rad; the FMUs' default start values are the start pose and
    start + 1 rad."""
    from fmpy import read_model_description

    from robotfmu.builder.compile import fmu_filename

    robot = load_robot("panda")
    runs = arm_runs["panda"]
    plant, ctrl = (
        runs["fmu_dir"] / fmu_filename("panda", k, "3.0") for k in ("plant", "controller")
    )
    start = {v.name: v.start for v in read_model_description(str(plant)).modelVariables}
    goal = {v.name: v.start for v in read_model_description(str(ctrl)).modelVariables}
    for j in range(7):
        assert float(start[f"q_start{j + 1}"]) == robot.q_start[j]
        assert float(goal[f"ref_goal{j + 1}"]) == robot.q_start[j] + 1.0
    assert "q_start8" not in start
    ref = runs["monolithic"]
    res = runs["backward"]
    assert res.q.shape == (301, 7) and ref.q.shape == (101, 7)
    d = np.abs(res.q[:101] - ref.q).max()
    assert d < 1e-6, d
    assert np.abs(res.q[50] - robot.q_start).min() > 0.05  # every joint is on its way at 0.5 s
    assert np.abs(res.e[:101]).max() < 3e-3


def test_design_toolkit_per_joint_on_the_arms():
    """The design toolkit's sampled-data check per joint over D_jj(q) within the joint limits
    (the Panda's joint-4 range excludes 0): 7 joints, D_jj >= G^2 Jm, a real spread on the
    shoulder, Tustin unstable and backward difference stable on every joint at T_s = 0.01."""
    from robotfmu.design import joint_inertia_samples, sampled_data_check

    for name in ("ur5", "panda"):
        robot = load_robot(name)
        d = joint_inertia_samples(robot, n_poses=40, seed=3)
        assert d.shape[1] == robot.n and np.all(d >= robot.reflected_motor_inertia - 1e-12)
        assert d[:, 1].max() > 1.5 * d[:, 1].min()  # the shoulder's inertia varies with q
        chk = sampled_data_check(robot, 1000.0, np.sqrt(2000.0), 0.01, inertia=d, ts_grid=[0.01])
        assert len(chk.joints) == robot.n
        for jc in chk.joints:
            assert jc.verdict["tustin"] == "unstable" and jc.verdict["backward"] == "stable"


def test_reference_limit_violations_are_reported():
    """The paper's PUMA 560 move (0 -> 1 rad on every joint) takes joint 3 past its 45 deg
    limit: said, not enforced; the shipped URDF arms' moves stay within theirs."""
    from robotfmu.control import QuinticTrajectory

    puma = load_robot("puma560")
    lines = QuinticTrajectory.for_robot(puma).limit_violations(puma)
    assert lines == ["joint 3 (joint3): the reference spans [0, 57.3] deg, beyond its limits "
                     "[-225, 45] deg"]  # fmt: skip
    panda = load_robot("panda")
    assert QuinticTrajectory.for_robot(panda).limit_violations(panda) == []
    assert QuinticTrajectory.make(7).limit_violations(panda)  # from zero: joint 4 is outside
