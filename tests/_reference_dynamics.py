"""Test-only references for the general joint model (never a production path):

* :func:`column_mass_matrix` -- A(q) column by column from n Newton-Euler passes (qdd = e_i,
  qd = 0, no gravity): the pre-CRBA way, kept to check the composite-rigid-body algorithm;
* :func:`dh_rne` -- the DH path: link frames straight from a DH table (standard or modified,
  as written in a description file, COM and inertia in DH frame j), then Newton-Euler, to check
  that a DH description converted into the general form is the same arm.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np

from robotfmu import dynamics as dy

ROBOTS = Path(__file__).resolve().parents[1] / "src" / "robotfmu" / "robots"


def column_mass_matrix(robot, q) -> np.ndarray:
    """A(q), (..., n, n): column i is the Newton-Euler torque for qdd = e_i (qd = 0, g = 0)."""
    n = robot.n
    kin = dy._kinematics(robot, np.asarray(q, dtype=float))
    kin = {key: np.expand_dims(v, -3 if key != "I" else -4) for key, v in kin.items()}
    tau = dy._rne_core(robot, kin, np.zeros(n), np.eye(n), np.zeros(3))  # (..., column, row)
    return np.swapaxes(tau, -1, -2)


def dh_table(name: str) -> dict:
    """[kinematics] and [links] of a shipped DH description, radians."""
    t = tomllib.loads((ROBOTS / f"{name}.toml").read_text())
    k, links = t["kinematics"], t["links"]
    return {
        "convention": k["convention"],
        "d": np.array(k["d"], float),
        "a": np.array(k["a"], float),
        "alpha": np.deg2rad(np.array(k["alpha_deg"], float)),
        "offset": np.deg2rad(np.array(k["offset_deg"], float)),
        "mass": np.array(links["mass"], float),
        "com": np.array(links["com"], float),
        "inertia": np.array(links["inertia"], float),
        "gravity": np.array(t["gravity"], float),
    }


def _dh_frames(tab: dict, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotations (n+1, 3, 3) and origins (n+1, 3) of DH frames 0..n (one state q)."""
    n = len(tab["d"])
    R = [np.eye(3)]
    p = [np.zeros(3)]
    for j in range(n):
        th = q[j] + tab["offset"][j]
        ct, st = np.cos(th), np.sin(th)
        ca, sa = np.cos(tab["alpha"][j]), np.sin(tab["alpha"][j])
        a, d = tab["a"][j], tab["d"][j]
        if tab["convention"] == "standard":  # Rz(theta) Tz(d) Tx(a) Rx(alpha)
            Rj = np.array([[ct, -st * ca, st * sa], [st, ct * ca, -ct * sa], [0.0, sa, ca]])
            tj = np.array([a * ct, a * st, d])
        else:  # Rx(alpha) Tx(a) Rz(theta) Tz(d)
            Rj = np.array([[ct, -st, 0.0], [ca * st, ca * ct, -sa], [sa * st, sa * ct, ca]])
            tj = np.array([a, -sa * d, ca * d])
        p.append(p[-1] + R[-1] @ tj)
        R.append(R[-1] @ Rj)
    return np.array(R), np.array(p)


def dh_rne(tab: dict, q, qd, qdd, gravity=True) -> np.ndarray:
    """Joint torques of the DH chain (one state): Luh-Walker-Paul Newton-Euler in base-frame
    vectors on the DH frames (joint j turns about z_{j-1} (standard) or z_j (modified))."""
    q, qd, qdd = (np.asarray(x, dtype=float) for x in (q, qd, qdd))
    n = len(q)
    R, p = _dh_frames(tab, q)
    std = tab["convention"] == "standard"
    k = [R[j][:, 2] if std else R[j + 1][:, 2] for j in range(n)]
    o = [p[j] if std else p[j + 1] for j in range(n)]
    c = [p[j + 1] + R[j + 1] @ tab["com"][j] for j in range(n)]
    Iw = []
    for j in range(n):
        ixx, iyy, izz, ixy, iyz, ixz = tab["inertia"][j]
        Ic = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        Iw.append(R[j + 1] @ Ic @ R[j + 1].T)
    g = tab["gravity"] if gravity else np.zeros(3)
    w, wd, a_o = np.zeros(3), np.zeros(3), -g
    o_prev = np.zeros(3)
    F, N = [], []
    for j in range(n):
        r = o[j] - o_prev
        a_o = a_o + np.cross(wd, r) + np.cross(w, np.cross(w, r))  # joint point, fixed in j-1
        wd = wd + qdd[j] * k[j] + np.cross(w, qd[j] * k[j])
        w = w + qd[j] * k[j]
        s = c[j] - o[j]
        ac = a_o + np.cross(wd, s) + np.cross(w, np.cross(w, s))
        F.append(tab["mass"][j] * ac)
        N.append(Iw[j] @ wd + np.cross(w, Iw[j] @ w))
        o_prev = o[j]
    tau = np.zeros(n)
    f, m = np.zeros(3), np.zeros(3)  # wrench of links j..n about the base origin
    for j in range(n - 1, -1, -1):
        f = f + F[j]
        m = m + N[j] + np.cross(c[j], F[j])
        tau[j] = k[j] @ (m - np.cross(o[j], f))
    return tau


def dh_frames(tab: dict, q) -> np.ndarray:
    """4x4 DH frames 0..n of one state."""
    R, p = _dh_frames(tab, np.asarray(q, dtype=float))
    T = np.tile(np.eye(4), (len(R), 1, 1))
    T[:, :3, :3] = R
    T[:, :3, 3] = p
    return T
