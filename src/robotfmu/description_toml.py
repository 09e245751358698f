"""Write a robot description table (the layout :func:`robotfmu.description.from_dict` reads) as
TOML text. Floats are written with ``repr`` so every number round-trips bit for bit; ``inf``
and ``-inf`` are TOML floats; sources become multi-line strings.

:func:`general_table` gives the general-form table of any :class:`RobotDescription` (e.g. a DH
description rewritten as placements and axes).
"""

from __future__ import annotations

import math
import textwrap

import numpy as np

from robotfmu.description import RobotDescription
from robotfmu.joint_model import matrix_to_rpy

__all__ = ["dump_description", "general_table"]

_TOP = ("name", "title", "source_file", "gravity", "start_pose")
_BLOCK_ORDER = ("kinematics", "links", "drive", "electrical", "limits", "poses")
_FIRST = ("source", "assumed", "convention")


def _number(x) -> str:
    x = float(x)
    if math.isnan(x):
        raise ValueError("a description holds no NaN")
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return repr(x)


def _string(s: str) -> str:
    if "\n" in s or len(s) > 70:
        body = s.replace("\\", "\\\\").replace('"', '\\"')
        if "\n" not in body:  # wrapped with line-ending backslashes (TOML drops them)
            lines = textwrap.wrap(body, 94, break_long_words=False, break_on_hyphens=False,
                                  drop_whitespace=False)  # fmt: skip
            body = " \\\n".join(line.strip() for line in lines)
        return '"""' + body + '"""'
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _value(v) -> str:
    if isinstance(v, bool | np.bool_):
        return "true" if v else "false"
    if isinstance(v, str):
        return _string(v)
    if isinstance(v, np.ndarray):
        v = v.tolist()
    if isinstance(v, list | tuple):
        if v and isinstance(v[0], list | tuple | np.ndarray):
            rows = ",\n".join("    " + _value(r) for r in v)
            return "[\n" + rows + ",\n]"
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, int | np.integer):
        return str(int(v))
    return _number(v)


def dump_description(table: dict, header: str = "") -> str:
    """TOML text of a description table (top-level keys, then the blocks in the usual order)."""
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    for key in _TOP:
        if key in table:
            lines.append(f"{key} = {_value(table[key])}")
    for key, v in table.items():
        if key not in _TOP and not isinstance(v, dict):
            lines.append(f"{key} = {_value(v)}")
    blocks = [b for b in _BLOCK_ORDER if b in table] + [
        b for b, v in table.items() if isinstance(v, dict) and b not in _BLOCK_ORDER
    ]
    for b in blocks:
        block = table[b]
        lines += ["", f"[{b}]"]
        keys = [k for k in _FIRST if k in block] + [k for k in block if k not in _FIRST]
        for k in keys:
            lines.append(f"{k} = {_value(block[k])}")
    return "\n".join(lines) + "\n"


def general_table(robot: RobotDescription) -> dict:
    """The description table of ``robot`` in the general form (placements, axes, link-frame
    COM and inertia): what :func:`dump_description` writes and ``from_dict`` reads back into the
    same dynamics. A standard-DH description's DH link frames (``frame_offsets``) are not part of
    the general form; its last one becomes the tool frame."""
    tool = robot.frame_offsets[-1] @ robot.tool
    sources = dict(robot.sources)
    kin = {
        "source": sources.get("kinematics", "")
        + ("" if robot.dh is None else f" (written in {robot.dh.convention} DH; general form)"),
        "convention": "general",
        "joint_names": list(robot.joint_names),
        "type": list(robot.joint_type),
        "xyz": robot.joint_xyz,
        "rpy": robot.joint_rpy,
        "axis": robot.joint_axis,
    }
    if not np.allclose(tool, np.eye(4), rtol=0, atol=0):
        kin["tool_xyz"] = tool[:3, 3]
        kin["tool_rpy"] = matrix_to_rpy(tool[:3, :3])
    limits = {
        "source": sources.get("limits", ""),
        "q_min_deg": np.rad2deg(robot.q_min),
        "q_max_deg": np.rad2deg(robot.q_max),
    }
    if np.any(np.isfinite(robot.qd_max)):
        limits["qd_max"] = robot.qd_max
    if np.any(np.isfinite(robot.tau_max)):
        limits["tau_max"] = robot.tau_max
    table = {
        "name": robot.name,
        "title": robot.title,
        "gravity": robot.gravity,
        "start_pose": robot.start_pose,
        "kinematics": kin,
        "links": {
            "source": sources.get("links", ""),
            "mass": robot.mass,
            "com": robot.com,
            "inertia": robot.inertia,
        },
        "drive": {"source": sources.get("drive", "")},
        "electrical": {"source": sources.get("electrical", "")},
        "limits": limits,
        "poses": {"source": sources.get("poses", "")},
    }
    if robot.source_file:
        table["source_file"] = robot.source_file
    if robot.triangle_exempt:
        table["links"]["triangle_inequality_exempt"] = list(robot.triangle_exempt)
    for attr in ("gear_ratio", "motor_inertia", "viscous_friction", "coulomb_friction_pos",
                 "coulomb_friction_neg"):  # fmt: skip
        table["drive"][attr] = getattr(robot, attr)
    for attr in ("torque_constant", "back_emf_constant", "resistance", "voltage_limit"):
        table["electrical"][attr] = getattr(robot, attr)
    for b in ("kinematics", "links", "drive", "electrical", "limits", "poses"):
        if robot.assumed.get(b):
            table[b]["assumed"] = True
    for name, q in robot.poses.items():
        table["poses"][name] = np.rad2deg(q)
    return _plain(table)


def _plain(x):
    """numpy arrays as (nested) lists of floats, as a parsed TOML file has them."""
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, np.ndarray):
        return x.tolist()
    return x
