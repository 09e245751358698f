"""The general joint model and its arithmetic: rotations, roll-pitch-yaw, DH rows in general form.

Every joint j of a serial chain is a fixed placement in the frame of link j-1 (link 0 is the
base) followed by the joint's motion, exactly as a URDF ``<joint>``::

    T_{j-1,j}(q_j) = Trans(xyz_j) Rot_rpy(rpy_j) Rot(axis_j, q_j)

``xyz`` [m] and ``rpy`` [rad] are the URDF ``<origin>`` (roll-pitch-yaw about the fixed axes x, y,
z: ``Rot_rpy = Rz(yaw) Ry(pitch) Rx(roll)``), ``axis`` is a unit vector in the joint frame, and
the frame of link j is the joint frame after the rotation. Only revolute motion is modelled
(``revolute`` or ``continuous``, the latter without position limits): the motor model (gear
ratio motor:link in rad/rad, encoder counts per motor revolution), the FMU variables (rad,
rad/s) and the paper's scenario are rotary, so a prismatic joint is refused rather than carried
with wrong units.

Denavit-Hartenberg tables are two ways of writing this model (:func:`dh_to_general`):
modified (Craig) row j, ``Rx(alpha_{j-1}) Tx(a_{j-1}) Rz(theta_j) Tz(d_j)``, is a placement
``Rx(alpha_{j-1}) Tx(a_{j-1}) Tz(d_j) Rz(offset_j)`` and a rotation about z; a standard table is
regrouped into modified rows (row j takes a_{j-1}, alpha_{j-1} of row j-1), its link frames move
by ``Tx(a_j) Rx(alpha_j)`` and each link's centre of mass and inertia are re-expressed.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "JOINT_TYPES",
    "rot_x",
    "rot_y",
    "rot_z",
    "rpy_to_matrix",
    "matrix_to_rpy",
    "axis_rotation",
    "transform",
    "dh_to_general",
    "inertia_vector",
    "inertia_tensor",
    "inertia_problem",
]

#: the joint types of the model (both rotate about the axis; continuous has no position limits)
JOINT_TYPES = ("revolute", "continuous")


def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rpy_to_matrix(rpy) -> np.ndarray:
    """URDF roll-pitch-yaw [rad] as a rotation matrix ``Rz(yaw) Ry(pitch) Rx(roll)``."""
    r, p, y = (float(v) for v in rpy)
    return rot_z(y) @ rot_y(p) @ rot_x(r)


def matrix_to_rpy(R) -> np.ndarray:
    """Roll-pitch-yaw [rad] of a rotation matrix, accurate to rounding everywhere.

    pitch from the first column; yaw from it where defined (any yaw at gimbal lock); roll from
    ``Ry(pitch)^T Rz(yaw)^T R``, so that roll absorbs whatever yaw cannot resolve near
    pitch = +-pi/2 and ``rpy_to_matrix(matrix_to_rpy(R))`` equals R to a few ulp.
    """
    R = np.asarray(R, dtype=float)
    pitch = np.arctan2(-R[2, 0], np.hypot(R[0, 0], R[1, 0]))
    yaw = np.arctan2(R[1, 0], R[0, 0])
    M = rot_y(pitch).T @ rot_z(yaw).T @ R
    roll = np.arctan2(M[2, 1], M[1, 1])
    return np.array([roll, pitch, yaw])


def axis_rotation(axis: np.ndarray, theta):
    """Rotation by ``theta`` (any shape (...), real or complex) about the unit ``axis`` (3,):
    Rodrigues' formula ``c I + s [a]x + (1 - c) a a^T``; returns (..., 3, 3)."""
    a = np.asarray(axis, dtype=float)
    theta = np.asarray(theta)
    c, s = np.cos(theta)[..., None, None], np.sin(theta)[..., None, None]
    K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return c * np.eye(3) + s * K + (1.0 - c) * np.outer(a, a)


def transform(xyz, R) -> np.ndarray:
    """Homogeneous 4x4 transform from a translation and a rotation matrix."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = xyz
    return T


def inertia_tensor(v) -> np.ndarray:
    """3x3 tensor from [Ixx, Iyy, Izz, Ixy, Iyz, Ixz]."""
    ixx, iyy, izz, ixy, iyz, ixz = (float(x) for x in v)
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


def inertia_vector(J) -> np.ndarray:
    """[Ixx, Iyy, Izz, Ixy, Iyz, Ixz] of a 3x3 tensor (symmetrized)."""
    J = 0.5 * (np.asarray(J, dtype=float) + np.asarray(J, dtype=float).T)
    return np.array([J[0, 0], J[1, 1], J[2, 2], J[0, 1], J[1, 2], J[0, 2]])


def inertia_problem(J, mass: float) -> str | None:
    """Why ``J`` (3x3, about the centre of mass) is not the inertia of a rigid body of mass
    ``mass``, or None: not positive semi-definite, or (mass > 0) principal moments that break
    the triangle inequality I3 <= I1 + I2 (each moment is a sum of two of the body's second
    moments of mass, so no body has I3 > I1 + I2). A body of mass 0 may carry a lumped inertia
    (a rotor, or a link reported only by its moment about the joint axis)."""
    J = np.asarray(J, dtype=float)
    eig = np.linalg.eigvalsh(0.5 * (J + J.T))
    tol = 1e-12 * max(1.0, float(np.abs(J).max()))
    if eig.min() < -tol:
        return f"is not positive semi-definite (eigenvalues {np.round(eig, 12).tolist()})"
    if mass > 0 and eig[2] > eig[0] + eig[1] + tol:
        return (f"breaks the triangle inequality of its principal moments: {eig[2]:.6g} > "
                f"{eig[0]:.6g} + {eig[1]:.6g} (no rigid body has these moments)")  # fmt: skip
    return None


def _clean(x: np.ndarray, scale: float) -> np.ndarray:
    """Rounding residue such as 0.35 cos(pi/2) = 2e-17 set to 0 (keeps parameters readable)."""
    x = np.array(x, dtype=float)
    x[np.abs(x) < 1e-15 * max(scale, 1e-300)] = 0.0
    return x


def dh_to_general(
    convention: str,
    d: np.ndarray,
    a: np.ndarray,
    alpha: np.ndarray,
    offset: np.ndarray,
    com: np.ndarray,
    inertia: np.ndarray,
) -> dict[str, np.ndarray]:
    """A DH table (rows j = 1..n, radians; com (n, 3) and inertia (n, 6) in DH frame j) in the
    general joint form: ``joint_xyz``, ``joint_rpy``, ``joint_axis`` (n, 3), ``com``, ``inertia``
    in the general link frames, and ``frame_offsets`` (n, 4, 4), the fixed transform from the
    general frame of link j to its DH frame j (identity for modified DH, ``Tx(a_j) Rx(alpha_j)``
    for standard DH)."""
    if convention not in ("standard", "modified"):
        raise ValueError(f"DH convention {convention!r}: 'standard' or 'modified'")
    d, a, alpha, offset = (np.asarray(x, dtype=float) for x in (d, a, alpha, offset))
    com = np.array(com, dtype=float)
    inertia = np.array(inertia, dtype=float)
    n = d.shape[0]
    offsets = np.tile(np.eye(4), (n, 1, 1))
    if convention == "standard":
        # regroup: joint j's placement takes (a_{j-1}, alpha_{j-1}) of row j-1 (0 for j = 1);
        # link j's COM and inertia move from standard frame j into the general frame
        # (standard frame j) * (Tx(a_j) Rx(alpha_j))^-1
        a_mod = np.concatenate([[0.0], a[:-1]])
        alpha_mod = np.concatenate([[0.0], alpha[:-1]])
        for j in range(n):
            Rx = rot_x(alpha[j])
            com[j] = Rx @ com[j] + np.array([a[j], 0.0, 0.0])
            inertia[j] = inertia_vector(Rx @ inertia_tensor(inertia[j]) @ Rx.T)
            offsets[j] = transform([a[j], 0.0, 0.0], Rx)
        com = _clean(com, float(np.abs(com).max(initial=0.0)))
        inertia = _clean(inertia, float(np.abs(inertia).max(initial=0.0)))
    else:
        a_mod, alpha_mod = a, alpha
    xyz = np.empty((n, 3))
    rpy = np.empty((n, 3))
    for j in range(n):
        Rx = rot_x(alpha_mod[j])
        # Rx(alpha) Tx(a) Tz(d) Rz(offset): translation Rx(alpha) [a, 0, d]
        xyz[j] = Rx @ np.array([a_mod[j], 0.0, d[j]])
        rpy[j] = matrix_to_rpy(Rx @ rot_z(offset[j]))
    xyz = _clean(xyz, float(np.abs(xyz).max(initial=0.0)))
    rpy = _clean(rpy, 1.0)
    axis = np.tile([0.0, 0.0, 1.0], (n, 1))
    return {
        "joint_xyz": xyz,
        "joint_rpy": rpy,
        "joint_axis": axis,
        "com": com,
        "inertia": inertia,
        "frame_offsets": offsets,
    }
