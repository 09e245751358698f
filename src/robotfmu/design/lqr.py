"""LQR gain of the decoupled double integrator, paper eq. (9)-(10), (20)-(22).

After exact feedback linearization every joint is q_j'' = v_j (eq. 20, 27), i.e. per joint
z' = A z + b v with A = [[0, 1], [0, 0]], b = [0, 1]^T. With Q = diag(q_pos, q_vel) and a scalar
R = r the Riccati equation (10) has the closed-form solution

    Kp = sqrt(q_pos / r),    Kd = sqrt(q_vel / r + 2 Kp),

so Q = diag(1e4, 0), R = 0.01 gives K = [1000, sqrt(2000)] = [1000, 44.7214] (eq. 22).
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from robotfmu.validators import finite_matrix, nonnegative, positive

__all__ = [
    "LqrDesign",
    "double_integrator",
    "lqr_gain",
    "lqr_double_integrator",
    "PaperWeightsCheck",
    "paper_weights_check",
]


@dataclass(frozen=True)
class LqrDesign:
    """Per-joint LQR design of eq. (9)-(10) on the double integrator of eq. (20)."""

    q_pos: float  # weight on position error [1/rad^2]
    q_vel: float  # weight on velocity error [s^2/rad^2]
    r: float  # weight on the auxiliary input v [s^4/rad^2]
    gain: np.ndarray  # K = [Kp, Kd] (eq. 22): Kp [1/s^2], Kd [1/s]
    riccati: np.ndarray  # P, solution of eq. (10)
    poles: np.ndarray  # eigenvalues of A - b K (eq. 8) [rad/s]

    @property
    def kp(self) -> float:
        """Proportional gain Kp [1/s^2]."""
        return float(self.gain[0])

    @property
    def kd(self) -> float:
        """Derivative gain Kd [1/s]."""
        return float(self.gain[1])


def double_integrator() -> tuple[np.ndarray, np.ndarray]:
    """(A, b) of one decoupled joint, eq. (20)/(27): state [q, q'], input v = q''."""
    return np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]])


def lqr_gain(a, b, q, r) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """LQR gain K = R^-1 b^T P (eq. 9) with P from the Riccati equation (10), via
    :func:`control.lqr`. Checks the weights first: Q symmetric positive semidefinite, R symmetric
    positive definite, shapes matching (A, b), no NaN; raises ValueError saying what is wrong.

    Returns (K, P, closed-loop eigenvalues).
    """
    a = finite_matrix("A", a)
    b = finite_matrix("b", b)
    n, m = a.shape[0], b.shape[1]
    if a.shape != (n, n) or b.shape[0] != n:
        raise ValueError(f"A has shape {a.shape} and b {b.shape}: need A (n, n) and b (n, m)")
    q = finite_matrix("Q", q)
    r = finite_matrix("R", r)
    if q.shape != (n, n):
        raise ValueError(f"Q has shape {q.shape}; the system has {n} states, so Q must be {n}x{n}")
    if r.shape != (m, m):
        raise ValueError(f"R has shape {r.shape}; the system has {m} inputs, so R must be {m}x{m}")
    for name, w in (("Q", q), ("R", r)):
        if not np.allclose(w, w.T, rtol=1e-12, atol=0.0):
            raise ValueError(f"{name} = {w.tolist()} is not symmetric")
    eig_r = np.linalg.eigvalsh(r)
    if eig_r.min() <= 0.0:
        raise ValueError(
            f"R = {r.tolist()} is not positive definite (eigenvalues {eig_r.tolist()}): "
            "eq. (9) needs R^-1, so every input must be weighted by a positive number"
        )
    eig_q = np.linalg.eigvalsh(q)
    if eig_q.min() < -1e-12 * max(1.0, float(np.abs(eig_q).max())):
        raise ValueError(f"Q = {q.tolist()} is not positive semidefinite (eigenvalues {eig_q})")
    k, p, poles = control.lqr(a, b, q, r)
    return np.asarray(k), np.asarray(p), np.asarray(poles)


def lqr_double_integrator(q_pos: float = 1e4, q_vel: float = 0.0, r: float = 0.01) -> LqrDesign:
    """Per-joint LQR of eq. (20)-(22): Q = diag(q_pos, q_vel), R = r (scalar, > 0).

    The defaults are the weights that give the paper's K = [1000, 44.72] exactly (eq. 22);
    the printed eq. (21) weights do not (see :func:`paper_weights_check`).
    """
    q_pos = nonnegative("q_pos (LQR weight on position)", q_pos)
    q_vel = nonnegative("q_vel (LQR weight on velocity)", q_vel)
    if q_pos == 0.0:
        raise ValueError("q_pos (LQR weight on position) = 0.0: must be > 0, else Kp = 0")
    r = positive("r (LQR weight on v; R must be positive definite)", r)
    a, b = double_integrator()
    k, p, poles = lqr_gain(a, b, np.diag([q_pos, q_vel]), np.array([[r]]))
    return LqrDesign(q_pos=q_pos, q_vel=q_vel, r=r, gain=k.ravel(), riccati=p, poles=poles)


@dataclass(frozen=True)
class PaperWeightsCheck:
    """Why the weights printed in eq. (21) cannot give the gain printed in eq. (22)."""

    r_shape: tuple[int, int]  # shape of the printed R (12x12)
    inputs: int  # number of inputs of eq. (20) (6): R must be inputs x inputs
    r_rank: int  # rank of the printed R (6 of 12: singular)
    lqr_error: str  # what control.lqr says when given the printed Q, R
    k_nonzero_block: np.ndarray  # per-joint K from Q = 1e4 I2, R = 100 (R's nonzero block)
    k_paper: np.ndarray  # eq. (22)
    k_fixed: np.ndarray  # per-joint K from Q = diag(1e4, 0), R = 0.01
    explanation: str


def paper_weights_check(n_joints: int = 6) -> PaperWeightsCheck:
    """Show that eq. (21) (Q = 1e4 [[I, 0], [0, I]], R = 100 [[0, 0], [0, I]]) cannot produce
    eq. (22) (K = [1000 I, 44.7 I]) while Q = diag(1e4, 0), R = 0.01 per joint does.

    - eq. (20) has n inputs (b is 2n x n), so R must be n x n; the printed R is 2n x 2n;
    - the printed R is singular (its upper-left block is zero), so R^-1 in eq. (9) does not exist;
    - reading R as its nonzero block, R = 100 I with Q = 1e4 I gives K = [10, 10.954] per joint;
    - K = [Kp, Kd] = [sqrt(q_pos/r), sqrt(q_vel/r + 2 Kp)] is matched by q_vel = 0,
      q_pos / r = 1e6, e.g. Q = diag(1e4, 0), R = 0.01: K = [1000, 44.7214].
    """
    n = int(n_joints)
    eye, zero = np.eye(n), np.zeros((n, n))
    q_paper = 1e4 * np.block([[eye, zero], [zero, eye]])
    r_paper = 100.0 * np.block([[zero, zero], [zero, eye]])
    a = np.block([[zero, eye], [zero, zero]])
    b = np.vstack([zero, eye])
    try:
        lqr_gain(a, b, q_paper, r_paper)
        error = "(no error)"
    except ValueError as exc:
        error = str(exc)
    if len(error) > 160:
        error = error[:157] + "..."
    k_block = lqr_double_integrator(1e4, 1e4, 100.0).gain
    k_fixed = lqr_double_integrator(1e4, 0.0, 0.01).gain
    rank = int(np.linalg.matrix_rank(r_paper))
    text = (
        f"eq. (21) prints R as a {2 * n}x{2 * n} matrix, but eq. (20) has {n} inputs, so R must be "
        f"{n}x{n}; it is also singular (rank {rank} of {2 * n}: its upper-left block is 0), so the "
        f"R^-1 of eq. (9) does not exist. Taking its nonzero block, R = 100 I, with Q = 1e4 I "
        f"gives "
        f"K = [{k_block[0]:.4g}, {k_block[1]:.5g}] per joint, not eq. (22)'s [1000, 44.7]. "
        f"Since Kp = sqrt(q_pos/r) and Kd = sqrt(q_vel/r + 2 Kp), eq. (22) needs q_vel = 0 and "
        f"q_pos/r = 1e6: Q = diag(1e4, 0), R = 0.01 gives K = [{k_fixed[0]:.6g}, {k_fixed[1]:.6g}]."
    )
    return PaperWeightsCheck(
        r_shape=r_paper.shape,
        inputs=n,
        r_rank=rank,
        lqr_error=error,
        k_nonzero_block=k_block,
        k_paper=np.array([1000.0, 44.7]),
        k_fixed=k_fixed,
        explanation=text,
    )
