"""Robot descriptions: loading, derived quantities and validation messages."""

import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from robotfmu.description import RobotDescriptionError, list_robots, load_robot

ROBOTS = Path(__file__).resolve().parents[1] / "src" / "robotfmu" / "robots"


def test_shipped_robots():
    assert {"puma560", "puma560_akb", "planar2"} <= set(list_robots())
    assert load_robot("puma560").convention == "standard"
    assert load_robot("puma560_akb").convention == "modified"
    assert load_robot("planar2").n == 2


def test_puma560_numbers():
    r = load_robot()  # default
    assert r.name == "puma560" and r.n == 6
    # link-side motor inertia G^2 Jm from the [drive] block of robots/puma560.toml (Corke &
    # Armstrong-Helouvry 1994), read here with tomllib rather than the loader
    drive = tomllib.loads((ROBOTS / "puma560.toml").read_text())["drive"]
    g2jm = np.array(drive["gear_ratio"]) ** 2 * np.array(drive["motor_inertia"])
    np.testing.assert_allclose(r.reflected_motor_inertia, g2jm, rtol=1e-15, atol=0)
    assert 2.32 < r.reflected_motor_inertia[1] < 2.33  # joint 2: 107.815^2 * 200e-6 kg m^2
    # b = G^2 (Bm + Km Kb / R), joint 2: 107.815^2 * (0.817e-3 + 0.228^2/2.1)
    assert r.electrical_damping[1] == pytest.approx(107.815**2 * (0.817e-3 + 0.228**2 / 2.1))
    assert r.dh.alpha[0] == np.pi / 2 and r.dh.alpha[2] == -np.pi / 2
    np.testing.assert_array_equal(r.pose("qr"), [0, np.pi / 2, -np.pi / 2, 0, 0, 0])
    assert r.assumed["electrical"] and not r.assumed["links"]
    assert "ASSUMED" in r.sources["electrical"]


def _write(tmp_path, text):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    return p


def _mutate(tmp_path, pattern, repl):
    text = (ROBOTS / "puma560.toml").read_text()
    new, count = re.subn(pattern, repl, text, count=1, flags=re.M)
    assert count == 1, pattern
    return _write(tmp_path, new)


@pytest.mark.parametrize(
    ("pattern", "repl", "message"),
    [
        (r"^resistance = .*$", "", r"bad.toml: missing field '\[electrical\] resistance'"),
        (r"^mass = \[0.0, ", "mass = [", r"\[links\] mass has shape \(5,\).*expected \(6,\)"),
        (r"^mass = \[0.0, 17.4", "mass = [0.0, -17.4", r"mass\[1\] = -17.4 \(joint 2\)"),
        (r"^resistance = \[2.1", "resistance = [-2.1", r"resistance\[0\] = -2.1 .*> 0"),
        (r"^gear_ratio = \[-62.6111", "gear_ratio = [0.0", r"gear_ratio\[0\] = 0.0.*not be zero"),
        (
            r"\[0.13, 0.524, 0.539, 0.0, 0.0, 0.0\]",
            "[0.13, 0.524, 0.539, 0.5, 0.0, 0.0]",
            r"inertia\[1\] = .*link 2\) is not positive",
        ),
        (r"^convention = .*$", 'convention = "craig"', r"convention = 'craig'"),
        (r"^d = \[0.0, ", "d = ['x', ", r"\[kinematics\] d = .*expected numbers"),
    ],
)
def test_bad_descriptions(tmp_path, pattern, repl, message):
    path = _mutate(tmp_path, pattern, repl)
    with pytest.raises(RobotDescriptionError, match=message):
        load_robot(path)


def test_unknown_robot_lists_known():
    with pytest.raises(RobotDescriptionError, match=r"unknown robot 'puma600'.*puma560"):
        load_robot("puma600")


def test_replace_validates_and_broadcasts():
    r = load_robot("puma560")
    r0 = r.replace(back_emf_constant=0.0)
    np.testing.assert_array_equal(r0.back_emf_constant, np.zeros(6))
    assert r.back_emf_constant[0] == 0.228  # original untouched
    with pytest.raises(RobotDescriptionError, match=r"resistance\[0\] = 0.0"):
        r.replace(resistance=0.0)
    with pytest.raises(RobotDescriptionError, match="not finite"):
        r.replace(mass=np.nan)


# -- the general joint form -----------------------------------------------------------------------
def _mutate_general(tmp_path, pattern, repl):
    text = (ROBOTS / "panda.toml").read_text()
    new, count = re.subn(pattern, repl, text, count=1, flags=re.M)
    assert count == 1, pattern
    return _write(tmp_path, new)


def test_general_form_loads_with_names_limits_and_start_pose():
    r = load_robot("panda")
    assert r.convention == "general" and r.dh is None and r.n == 7
    assert r.joint_names[3] == "panda_joint4" and r.start_pose == "default"
    assert r.q_max[3] < 0  # joint 4's range excludes zero: the start pose is not zero
    np.testing.assert_allclose(np.rad2deg(r.q_start), [0, -45, 0, -135, 0, 90, 45])
    assert r.qd_max[0] == 2.175 and r.tau_max[6] == 12.0
    assert np.all(np.isinf(load_robot("puma560").tau_max))  # not given: no limit
    # a DH description is converted: placements + z axes, no tool, DH rows kept for the record
    p = load_robot("puma560")
    np.testing.assert_array_equal(p.joint_axis, np.tile([0.0, 0.0, 1.0], (6, 1)))
    assert p.dh.convention == "standard" and p.dh.a[1] == 0.4318


@pytest.mark.parametrize(
    ("pattern", "repl", "message"),
    [
        (
            r"^    \[0.0, 0.0, 1.0\],",
            "    [0.0, 0.0, 2.0],",
            r"axis\[0\] = \[0.0, 0.0, 2.0\].*unit",
        ),  # noqa: E501
        (r'^start_pose = "default"', 'start_pose = "home"', r"start_pose = 'home': no such pose"),
        (r'^start_pose = "default"', 'start_pose = "mid"', ""),
        (r"^default = \[0.0, -45.0", "default = [0.0, -145.0", r"start pose 'default': joint 2"),
        (r'^type = \["revolute", ', 'type = ["prismatic", ', r"type\[0\] = 'prismatic'"),
        (r'^type = \["revolute", ', 'type = ["screw", ', r"type\[0\] = 'screw'.*revolute"),
        (r"^rpy = \[", "rpy_deg = [", r"missing field '\[kinematics\] rpy'"),
        (r"^qd_max = \[2.175", "qd_max = [0.0", r"qd_max\[0\] = 0.0.*velocity limit must be > 0"),
        (r"^q_min_deg = \[-166\.\d+", "q_min_deg = [-inf", r"joint 1 .* is revolute: its limits"),
    ],
)
def test_bad_general_descriptions(tmp_path, pattern, repl, message):
    path = _mutate_general(tmp_path, pattern, repl)
    if not message:  # accepted
        assert load_robot(path).start_pose == "mid"
        return
    with pytest.raises(RobotDescriptionError, match=message):
        load_robot(path)


def test_replace_of_kinematics_drops_the_dh_record():
    p = load_robot("puma560")
    q = p.replace(com=p.com * 1.01)
    assert q.convention == "general" and q.dh is None
    with pytest.raises(RobotDescriptionError, match="converted into the general form"):
        p.replace(a=[0.0] * 6)


@pytest.mark.parametrize("rule", range(12))
def test_every_sign_rule_names_the_bad_value(rule):
    """Each per-joint sign rule (description._SIGN_RULES, checked at once by the fast path and
    value by value after it) refuses a breaking value at joint 3 and names key, index, value."""
    import dataclasses

    from robotfmu.description import _SIGN_RULES, RobotDescriptionError

    assert len(_SIGN_RULES) == 12
    block, key, attr, ok, _ = _SIGN_RULES[rule]
    robot = load_robot("puma560")
    bad = next(v for v in (-1.0, 0.0, 1.0) if not ok(v))
    arr = getattr(robot, attr).copy()
    arr[2] = bad
    with pytest.raises(RobotDescriptionError, match=rf"\[{block}\] {key}\[2\] = {bad!r} "):
        dataclasses.replace(robot, **{attr: arr})
    arr[2] = getattr(robot, attr)[2]
    dataclasses.replace(robot, **{attr: arr})  # the value restored passes


_SCALED_FIELDS = ("mass", "inertia", "torque_constant", "back_emf_constant", "resistance",
                  "coulomb_friction_pos", "coulomb_friction_neg", "qd_max")  # fmt: skip


@pytest.mark.parametrize("robot", ["puma560", "ur5", "panda"])
def test_scaled_is_the_replace_of_the_products_and_keeps_the_kinematics(robot):
    """``scaled`` (a study's nominal model per run) against ``replace`` of the products: the
    same numbers bit for bit, over random factors >= 0 per joint and scalars (0 included for
    the fields whose rule allows it); the copy passes the full validation; the kinematics and
    the DH record are the original's (fkine at a random pose equal bit for bit), where
    ``replace`` of an inertia drops the DH frames."""
    from robotfmu.description import _validate
    from robotfmu.dynamics import fkine

    r = load_robot(robot)
    rng = np.random.default_rng(7)
    for k in range(40):
        factors = {
            name: (float(rng.uniform(0.5, 2.0)) if k % 3 == 0 else rng.uniform(0.5, 2.0, r.n))
            for name in _SCALED_FIELDS
        }
        if k % 4 == 1:  # a factor 0 where the rule allows it (">= 0", "<= 0")
            factors["mass"] = factors["coulomb_friction_neg"] = 0.0
        s = r.scaled(**factors)
        for name, f in factors.items():
            f = np.asarray(f)
            cur = getattr(r, name)
            want = cur * (f[:, None] if f.ndim and cur.ndim == 2 else f)
            assert np.array_equal(getattr(s, name), want, equal_nan=False), name
        _validate(s)
        assert s.convention == r.convention and s.dh == r.dh
        q = rng.uniform(-1.0, 1.0, r.n)
        assert np.array_equal(fkine(s, q), fkine(r, q))
    assert r.scaled().mass is r.mass and r.scaled(mass=1.0).origin.endswith("(modified)")


@pytest.mark.parametrize(
    ("factors", "message"),
    [
        ({"mass": -0.1}, r"scaled\(mass=-0.1\): a factor must be finite and >= 0"),
        ({"resistance": np.inf}, r"scaled\(resistance=inf\): a factor must be finite"),
        ({"inertia": np.nan}, r"scaled\(inertia=nan\): a factor must be finite"),
        ({"mass": [1.0, 2.0]}, r"a scalar or one per joint \(6\)"),
        ({"com": 2.0}, r"scaled\(com=...\): not a field a factor scales; one of \[.*'inertia'"),
        ({"torque_constant": 0.0}, r"torque_constant\[0\] = 0.0 \(joint 1\): must be > 0"),
        ({"gear_ratio": [1, 1, 0, 1, 1, 1]}, r"gear_ratio\[2\] = -?0.0 \(joint 3\): .*not be zero"),
        ({"qd_max": 0.0}, r"scaled\(qd_max=0.0\): joint 1: qd_max = inf times 0 is undefined"),
        ({"mass": 1e308}, r"mass\[1\] = inf: not finite"),
    ],
)
def test_scaled_refuses_what_breaks_a_rule_and_names_it(factors, message):
    r = load_robot("puma560")
    with pytest.raises(RobotDescriptionError, match=message):
        r.scaled(**factors)
