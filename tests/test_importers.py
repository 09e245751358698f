"""The import seam (robotfmu.importers.chain): the DH importer against the loader's own DH
conversion, and the chain's checks."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from robotfmu import dynamics as dy
from robotfmu.description import DHTable, from_dict, load_robot
from robotfmu.importers.chain import Chain, ChainError, Joint, Limits, Link, write_description
from robotfmu.importers.dh import DHError, dh_chain

ROBOTS = Path(__file__).resolve().parents[1] / "src" / "robotfmu" / "robots"


def _dh_import(name: str):
    """The DH rows, links and limits of robots/<name>.toml, read with tomllib, through the DH
    importer with the file's own [drive]/[electrical] as the motor table."""
    t = tomllib.loads((ROBOTS / f"{name}.toml").read_text())
    k, links, lim = t["kinematics"], t["links"], t["limits"]
    dh = DHTable(k["convention"], np.array(k["d"]), np.array(k["a"]),
                 np.deg2rad(k["alpha_deg"]), np.deg2rad(k["offset_deg"]))  # fmt: skip
    q_min, q_max = np.deg2rad(lim["q_min_deg"]), np.deg2rad(lim["q_max_deg"])
    exempt = links.get("triangle_inequality_exempt", ())
    ch = dh_chain(dh, links["mass"], links["com"], links["inertia"], q_min, q_max, name=name,
                  triangle_exempt=exempt)  # fmt: skip
    motors = {"drive": t["drive"], "electrical": t["electrical"], "start_pose": "qz"}
    table, notes = write_description(ch, motors, gravity=t["gravity"])
    assert notes == []  # no link-side friction in a DH table
    return from_dict(table, origin=f"dh {name}")


@pytest.mark.parametrize("name", ["puma560", "puma560_akb", "planar2"])
def test_dh_importer_gives_the_loaders_model(name):
    """A standard (puma560, planar2) or modified (puma560_akb) DH table through the DH importer:
    the same general-form joints and links as the loader makes of the DH description, the
    same joint-space dynamics, and the last DH frame as the tool frame (the same tool pose)."""
    fresh, ref = _dh_import(name), load_robot(name)
    assert fresh.convention == "general" and ref.convention != "general"
    for attr in ("joint_xyz", "joint_rpy", "joint_axis", "mass", "com", "inertia", "q_min",
                 "q_max", "gear_ratio", "viscous_friction", "resistance"):  # fmt: skip
        np.testing.assert_array_equal(getattr(fresh, attr), getattr(ref, attr), attr)
    rng = np.random.default_rng(3)
    q = rng.uniform(-1.0, 1.0, (5, ref.n))
    qd = rng.uniform(-1.0, 1.0, (5, ref.n))
    np.testing.assert_allclose(dy.mass_matrix(fresh, q), dy.mass_matrix(ref, q), rtol=0,
                               atol=1e-12)  # fmt: skip
    np.testing.assert_allclose(dy.bias(fresh, q, qd), dy.bias(ref, q, qd), rtol=0, atol=1e-12)
    np.testing.assert_allclose(dy.fkine(fresh, q), dy.fkine(ref, q), rtol=0, atol=1e-12)
    if ref.dh.convention == "standard":  # DH frame n: Tx(a_n) Rx(alpha_n) on the last link frame
        np.testing.assert_array_equal(fresh.tool, ref.frame_offsets[-1])


def test_dh_importer_errors():
    dh = DHTable("standard", np.zeros(2), np.ones(2), np.zeros(2), np.zeros(2))
    ok = dict(mass=[1.0, 1.0], com=np.zeros((2, 3)), inertia=[[0.01, 0.01, 0.01, 0, 0, 0]] * 2,
              q_min=[-1.0, -math.inf], q_max=[1.0, math.inf])  # fmt: skip
    ch = dh_chain(dh, **ok)
    assert [j.type for j in ch.joints] == ["revolute", "continuous"]
    with pytest.raises(DHError, match=r"com has shape \(3,\), expected \(2, 3\)"):
        dh_chain(dh, **{**ok, "com": [0.0, 0.0, 0.0]})
    with pytest.raises(DHError, match=r"mass = \[1.0, nan\]: not finite"):
        dh_chain(dh, **{**ok, "mass": [1.0, math.nan]})
    with pytest.raises(ValueError, match="DH convention 'craig'"):
        dh_chain(DHTable("craig", *([np.zeros(2)] * 4)), **ok)


def test_write_description_names_the_motor_table_and_the_importers_error():
    """The motor table's mistakes are the importer's error class, naming the table."""
    link = Link("l1", 1.0, np.zeros(3), np.diag([0.01, 0.01, 0.01]))
    joint = Joint("j1", "revolute", np.zeros(3), np.zeros(3), np.array([0.0, 0.0, 1.0]), link,
                  Limits(-1.0, 1.0), damping=0.5)  # fmt: skip

    class MyError(ChainError):
        pass

    ch = Chain("one", "one joint", [joint], np.eye(4), "test", "x", "k", "l", "lim", error=MyError)
    motors = {
        "drive": {"source": "t", "gear_ratio": 10.0, "motor_inertia": 0.0,
                  "viscous_friction": 0.0, "coulomb_friction_pos": 0.0,
                  "coulomb_friction_neg": 0.0},
        "electrical": {"source": "t", "torque_constant": 0.1, "back_emf_constant": 0.1,
                       "resistance": 1.0, "voltage_limit": 24.0},
    }  # fmt: skip
    table, notes = write_description(ch, motors, motor_where="m.toml")
    assert table["drive"]["viscous_friction"].tolist() == [0.5 / 100.0]
    assert "damping [0.5]" in notes[0]
    table, notes = write_description(ch, motors, fold_friction=False)
    assert table["drive"]["viscous_friction"].tolist() == [0.0] and notes == []
    with pytest.raises(MyError, match=r"m.toml: \[drive\] gear_ratio holds a zero"):
        write_description(ch, {**motors, "drive": {**motors["drive"], "gear_ratio": 0.0}},
                          motor_where="m.toml")  # fmt: skip
    with pytest.raises(MyError, match=r"m.toml: missing block \[electrical\]"):
        write_description(ch, {"drive": motors["drive"]}, motor_where="m.toml")
