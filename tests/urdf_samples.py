"""Small URDFs and a motor table for the URDF importer's tests (written in the tests: no files,
no downloads)."""

from __future__ import annotations

from pathlib import Path

MOTORS = {
    "drive": {
        "source": "test",
        "gear_ratio": [40.0, -55.0, 30.0, 70.0, 25.0],
        "motor_inertia": [2e-4, 1e-4, 5e-5, 3e-5, 2e-5],
        "viscous_friction": 1e-4,
        "coulomb_friction_pos": 0.0,
        "coulomb_friction_neg": 0.0,
    },
    "electrical": {
        "source": "test",
        "assumed": True,
        "torque_constant": 0.1,
        "back_emf_constant": 0.1,
        "resistance": 1.5,
        "voltage_limit": 24.0,
    },
}


def _inertial(m, xyz="0 0 0", rpy="0 0 0", I=(0.02, 0.03, 0.04, 0.001, -0.002, 0.003)):  # noqa: E741
    ixx, iyy, izz, ixy, iyz, ixz = I
    return (f'<inertial><origin xyz="{xyz}" rpy="{rpy}"/><mass value="{m}"/>'
            f'<inertia ixx="{ixx}" iyy="{iyy}" izz="{izz}" ixy="{ixy}" iyz="{iyz}" '
            f'ixz="{ixz}"/></inertial>')  # fmt: skip


def _joint(name, jtype, parent, child, xyz="0 0 0", rpy="0 0 0", axis="0 0 1", limit=True):
    lim = '<limit lower="-2.5" upper="2.2" effort="50" velocity="3"/>' if limit else ""
    ax = f'<axis xyz="{axis}"/>' if axis is not None else ""
    return (f'<joint name="{name}" type="{jtype}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz}" rpy="{rpy}"/>{ax}{lim}</joint>')  # fmt: skip


def twisty_urdf(**override) -> str:
    """Five moving joints: rotated and oblique axes, non-zero rpy everywhere, a continuous joint,
    fixed joints between moving ones (folded into a placement), fixed children with their own
    inertials (merged, one with a rotated inertial frame), a fixed mount before the first joint."""
    links = {
        "world": "",
        "base_link": _inertial(3.0),
        "l1": _inertial(2.0, "0.05 0.02 0.1", "0.2 -0.1 0.4"),
        "l2": _inertial(1.5, "0.3 0 0.02", "0 0 0", (0.01, 0.05, 0.05, 0.0, 0.0, 0.001)),
        "sensor": _inertial(0.3, "0.01 0.02 0.03", "0.7 0.2 -1.1", (1e-3, 2e-3, 3e-3, 0, 0, 0)),
        "l3": _inertial(1.1, "0.0 0.2 0.0", "0.1 0.1 0.1"),
        "l4": _inertial(0.6, "0.02 -0.01 0.05"),
        "l5": _inertial(0.4, "0 0 0.04", "0 0 0", (2e-3, 2e-3, 1e-3, 0, 0, 0)),
        "flange": "",
        "tool": _inertial(0.25, "0 0.03 0.08", "0.3 0 0"),
    }
    links.update(override.pop("links", {}))
    joints = [
        _joint("mount", "fixed", "world", "base_link", "0.1 -0.2 0.3", "0.1 0.2 0.3", None, False),
        _joint("j1", "continuous", "base_link", "l1", "0 0 0.3", "0 0 0.5", "0 0 1", False),
        _joint("j2", "revolute", "l1", "l2", "0.05 0.1 0.2", "0.3 -0.4 0.2", "0 0.6 0.8"),
        _joint("to_sensor", "fixed", "l2", "sensor", "0.4 0 0", "-0.5 0.3 0.9", None, False),
        _joint("j3", "revolute", "sensor", "l3", "0.02 0 0.1", "1.2 0 0", "1 0 0"),
        _joint(
            "j4", "revolute", "l3", "l4", "0 0.35 0", "0 1.5707963267948966 0", "0.3 -0.5 0.8124"
        ),
        _joint("j5", "revolute", "l4", "l5", "0 0 0.12", "-0.2 0.1 2.0", "0 -1 0"),
        _joint("to_flange", "fixed", "l5", "flange", "0 0 0.05", "0 0 0.7854", None, False),
        _joint("to_tool", "fixed", "flange", "tool", "0.01 0 0.02", "0.1 0.2 0.3", None, False),
    ]
    for name, text in override.pop("joints", {}).items():
        joints = [text if f'name="{name}"' in j else j for j in joints]
    extra = override.pop("extra", "")
    assert not override
    body = "".join(f'<link name="{k}">{v}</link>' for k, v in links.items() if v is not None)
    return f'<robot name="twisty">{body}{"".join(joints)}{extra}</robot>'


def _write(tmp_path, text, name="r.urdf") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p
