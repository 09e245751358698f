"""What the URDF importer says about a URDF it cannot take as it is (issue 22): folded friction,
xacro files, unphysical inertias (also in TOML descriptions), mimic-coupled frozen joints, a
gripper at the end of the chain, the robot's name, XML entities."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest
from urdf_samples import MOTORS, _inertial, _joint, _write, twisty_urdf

from robotfmu.description import RobotDescriptionError, from_dict, list_robots, load_robot
from robotfmu.description_toml import dump_description, general_table
from robotfmu.urdf import UrdfError, import_urdf

J2 = _joint("j2", "revolute", "l1", "l2", "0.05 0.1 0.2", "0.3 -0.4 0.2", "0 0.6 0.8")
J2_DYN = J2.replace("</joint>", '<dynamics damping="0.7" friction="1.3"/></joint>')


def test_folded_friction_is_reported_and_can_be_left_out(tmp_path, capsys):
    path = _write(tmp_path, twisty_urdf(joints={"j2": J2_DYN}))
    table, notes = import_urdf(path, MOTORS)
    said = [n for n in notes if "folded into the motors" in n]
    assert len(said) == 1 and "damping [0.0, 0.7, 0.0, 0.0, 0.0]" in said[0]
    assert "friction [0.0, 1.3, 0.0, 0.0, 0.0]" in said[0]
    G = np.array(MOTORS["drive"]["gear_ratio"])
    assert table["drive"]["viscous_friction"][1] == pytest.approx(1e-4 + 0.7 / G[1] ** 2)
    table, notes = import_urdf(path, MOTORS, fold_friction=False)
    np.testing.assert_array_equal(table["drive"]["viscous_friction"], np.full(5, 1e-4))
    np.testing.assert_array_equal(table["drive"]["coulomb_friction_pos"], np.zeros(5))
    assert any("left out" in n and "damping [0.0, 0.7" in n for n in notes)
    # the command: --no-urdf-friction, and the note printed
    from robotfmu.cli import main

    motors = tmp_path / "m.toml"
    motors.write_text(dump_description(MOTORS))
    out = tmp_path / "r.toml"
    assert main(["import-urdf", str(path), "--motors", str(motors), "--output-file", str(out),
                 "--no-urdf-friction"]) == 0  # fmt: skip
    assert "left out" in capsys.readouterr().out
    assert tomllib.loads(out.read_text())["drive"]["viscous_friction"] == [1e-4] * 5
    assert "--no-urdf-friction" in out.read_text()  # the header's command makes it again


XACRO_NS = 'xmlns:xacro="http://www.ros.org/wiki/xacro"'


@pytest.mark.parametrize(
    "edit",
    [
        # a property: used to fail with "could not convert string to float: '${L}'"
        lambda t: t.replace('"0.05 0.1 0.2"', '"0.05 0.1 ${L}"'),
        # a payload inside a macro: used to import with exit 0, the payload missing
        lambda t: t.replace('<robot name="twisty">', f'<robot name="twisty" {XACRO_NS}>').replace(
            "</robot>",
            '<xacro:macro name="payload"><link name="p">' + _inertial(2.0) + "</link>"
            '<joint name="p_fixed" type="fixed"><parent link="tool"/><child link="p"/></joint>'
            "</xacro:macro><xacro:payload/></robot>",
        ),
    ],
    ids=["property", "macro"],
)
def test_xacro_is_detected(tmp_path, edit):
    path = _write(tmp_path, edit(twisty_urdf()), "arm.urdf.xacro")
    with pytest.raises(UrdfError, match=r"arm.urdf.xacro: a xacro file .*run xacro first "
                                         r"\(`xacro arm.urdf.xacro > arm.urdf`"):  # fmt: skip
        import_urdf(path, MOTORS)


def test_xacro_output_keeping_the_namespace_imports(tmp_path):
    """xacro's output may keep xmlns:xacro (the shipped ur5_robot.urdf does): not a xacro file."""
    text = twisty_urdf().replace('<robot name="twisty">', f'<robot name="twisty" {XACRO_NS}>')
    assert import_urdf(_write(tmp_path, text), MOTORS)[0]["name"] == "twisty"


def test_inertia_triangle_inequality(tmp_path):
    """Principal moments violating I3 <= I1 + I2 are refused, naming the link: in a URDF and in
    a TOML description (the same validator); a mass-free link (a lumped inertia) is exempt."""
    bad = twisty_urdf(links={"l3": _inertial(1.0, I=(0.01, 0.01, 0.05, 0.0, 0.0, 0.0))})
    with pytest.raises(UrdfError, match=r"link 'l3': <inertia> .*triangle inequality.*0\.05 > "):
        import_urdf(_write(tmp_path, bad), MOTORS)
    ok = twisty_urdf(links={"l3": _inertial(1.0, I=(0.01, 0.04, 0.05, 0.0, 0.0, 0.0))})
    import_urdf(_write(tmp_path, ok), MOTORS)  # 0.05 <= 0.01 + 0.04
    table = general_table(load_robot("planar2"))
    table["links"]["inertia"][1] = [0.01, 0.01, 0.05, 0.0, 0.0, 0.0]
    with pytest.raises(RobotDescriptionError, match=r"\[links\] inertia\[1\].*triangle inequality"):
        from_dict(table)
    table["links"]["triangle_inequality_exempt"] = [2]  # link 2, 1-based as in the messages
    assert from_dict(table).inertia[1, 2] == 0.05
    table["links"]["triangle_inequality_exempt"] = [7]
    with pytest.raises(RobotDescriptionError, match=r"triangle_inequality_exempt = \[7\]"):
        from_dict(table)
    table["links"]["triangle_inequality_exempt"] = []
    table["links"]["mass"][1] = 0.0  # no mass: a lumped inertia about the axis, not a body
    from_dict(table)
    for name in list_robots():  # the shipped robots load (PUMA link 3 exempt, with its reason)
        load_robot(name)
    assert load_robot("puma560").triangle_exempt == (3,)


def _fingers(mult="1", offset="0"):
    lim = '<limit lower="0" upper="0.04" effort="20" velocity="0.2"/>'
    f1 = ('<joint name="f1" type="prismatic"><parent link="tool"/><child link="fl"/>'
          f'<axis xyz="0 1 0"/>{lim}</joint>')  # fmt: skip
    f2 = ('<joint name="f2" type="prismatic"><parent link="tool"/><child link="fr"/>'
          f'<axis xyz="0 -1 0"/>{lim}<mimic joint="f1" multiplier="{mult}" offset="{offset}"/>'
          "</joint>")  # fmt: skip
    return twisty_urdf(links={"fl": _inertial(0.1), "fr": _inertial(0.1)}, extra=f1 + f2)


def test_fix_of_mimic_coupled_joints_is_checked(tmp_path):
    path = _write(tmp_path, _fingers())
    r = from_dict(import_urdf(path, MOTORS, fix={"f1": 0.01, "f2": 0.01})[0])
    assert r.mass[-1] == pytest.approx(0.4 + 0.25 + 0.2)
    with pytest.raises(
        UrdfError, match=r"--fix f2=0.0 breaks its <mimic> of 'f1'.*must be f2 = 0.01 "
    ):
        import_urdf(path, MOTORS, fix={"f1": 0.01, "f2": 0.0})
    path = _write(tmp_path, _fingers("2", "0.005"), "m2.urdf")
    import_urdf(path, MOTORS, fix={"f1": 0.01, "f2": 0.025})
    with pytest.raises(UrdfError, match=r"it must be f2 = 0.025 \(= 2\*0.01 \+ 0.005\)"):
        import_urdf(path, MOTORS, fix={"f1": 0.01, "f2": 0.01})


def _gripper_arm():
    g = _joint("gripper", "revolute", "tool", "jaw", "0 0 0.05", "0 0 0", "1 0 0")
    return twisty_urdf(links={"jaw": _inertial(0.2)}, extra=g)


def test_gripper_at_the_end_and_the_robot_name_are_pointed_out(tmp_path):
    path = _write(tmp_path, _gripper_arm())
    scalar = {b: {k: (v[0] if isinstance(v, list) else v) for k, v in MOTORS[b].items()}
              for b in ("drive", "electrical")}  # fmt: skip
    table, notes = import_urdf(path, scalar)
    assert table["kinematics"]["joint_names"][-1] == "gripper"
    said = " ".join(notes)
    assert "'gripper' looks like a gripper" in said and "--fix gripper" in said
    assert "robot name 'twisty'" in said and "twisty_plant_fmi2.fmu" in said and "--name" in said
    with pytest.raises(UrdfError, match=r"expected one finite number or 6.*--fix gripper"):
        import_urdf(path, MOTORS)  # 5 values per joint for a 6-joint chain
    table, notes = import_urdf(path, MOTORS, fix={"gripper": 0.0}, name="arm")
    assert table["name"] == "arm" and not any("robot name" in n for n in notes)
    assert not any("looks like a gripper" in n for n in notes)
    # a motor table that lists the joints has said which joints it means: no note
    table, notes = import_urdf(path, {**scalar, "joints": table["kinematics"]["joint_names"]
                                      + ["gripper"]})  # fmt: skip
    assert not any("looks like a gripper" in n for n in notes)


def test_external_xml_entities_are_not_read(tmp_path):
    """An external entity is refused saying why (it used to be "Entity 'x' not defined, line
    1, column 77"); an internal one is expanded by the parser as XML says."""
    head = '<?xml version="1.0"?><!DOCTYPE robot [<!ENTITY x SYSTEM "file:///etc/hostname">]>'
    text = head + twisty_urdf().replace('"twisty"', '"&x;"')
    with pytest.raises(UrdfError, match=r"entity 'x' is not defined.*external entities .*not read"):
        import_urdf(_write(tmp_path, text), MOTORS)
    head = '<?xml version="1.0"?><!DOCTYPE robot [<!ENTITY x "arm">]>'
    text = head + twisty_urdf().replace('"twisty"', '"&x;"')
    assert import_urdf(_write(tmp_path, text), MOTORS)[0]["name"] == "arm"
