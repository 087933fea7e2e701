"""MIT's single-rigid-body (SRB) model: 13 states with a gravity state, exact ZOH.

The model of the convex MPC (:mod:`controllers.convex_mpc`) and of its inverse
(:mod:`invopt.inverse.kkt`); pure NumPy/SciPy.

State (MIT order) :math:`x = (\\Theta, p, \\omega, v, g) \\in \\mathbb{R}^{13}`:
roll-pitch-yaw :math:`\\Theta`, CoM position :math:`p` (world), angular velocity
:math:`\\omega` (world), CoM velocity :math:`v` (world) and the constant gravity
state :math:`g = -9.81`. Inputs :math:`u = (f_1, \\dots, f_4)`, the ground
reaction forces on the robot (world, N). Linearised about the yaw
:math:`\\psi` (roll, pitch small):

.. math::

    \\dot\\Theta = R_z(\\psi)^T \\omega ,\\quad \\dot p = v ,\\quad
    \\dot\\omega = I_w^{-1} \\sum_i [r_i]_\\times f_i ,\\quad
    \\dot v = \\frac{1}{m} \\sum_i f_i + g\\, e_z ,\\quad \\dot g = 0 ,

with :math:`I_w = R_z(\\psi) I_b R_z(\\psi)^T` and :math:`r_i` = foot minus CoM
(world). Exact zero-order hold over :math:`\\Delta t`:

.. math::

    \\begin{bmatrix} A_d & B_d \\\\ 0 & I \\end{bmatrix}
    = \\exp\\left(\\Delta t \\begin{bmatrix} A & B \\\\ 0 & 0 \\end{bmatrix}\\right) .

Condensed over a horizon of :math:`N` steps:
:math:`X = A_{qp} x_0 + B_{qp} U` with block row :math:`k` of :math:`A_{qp}`
equal to :math:`A_d^{k+1}` and block :math:`(k, j \\le k)` of :math:`B_{qp}`
equal to :math:`A_d^{k-j} B_d`.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "GRAVITY",
    "N_STATE",
    "condensed",
    "continuous_srb",
    "discrete_srb",
    "rpy_from_quat",
    "skew",
    "world_inertia",
]

N_STATE = 13
GRAVITY = -9.81


def skew(r: np.ndarray) -> np.ndarray:
    """Cross-product matrix :math:`[r]_\\times`, shape (3, 3)."""
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


def rpy_from_quat(quat_wxyz: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (ZYX Euler angles, rad) of a unit quaternion (w, x, y, z)."""
    w, x, y, z = (float(c) for c in quat_wxyz)
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(min(max(2.0 * (w * y - z * x), -1.0), 1.0))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return np.array([roll, pitch, yaw])


def _rz(psi: float) -> np.ndarray:
    c, s = np.cos(psi), np.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def world_inertia(inertia_body: np.ndarray, yaw: float) -> np.ndarray:
    """:math:`I_w = R_z(\\psi) I_b R_z(\\psi)^T`, shape (3, 3), kg m^2."""
    R = _rz(yaw)
    return R @ np.asarray(inertia_body, float) @ R.T


def continuous_srb(
    mass: float, inertia_w: np.ndarray, r: np.ndarray, yaw: float
) -> tuple[np.ndarray, np.ndarray]:
    """Continuous SRB matrices :math:`A` (13, 13) and :math:`B` (13, 12).

    Parameters
    ----------
    mass : float
        Total mass :math:`m`, kg.
    inertia_w : ndarray (3, 3)
        World-frame inertia about the CoM :math:`I_w`, kg m^2.
    r : ndarray (4, 3)
        Foot positions relative to the CoM, world, m.
    yaw : float
        Linearisation yaw :math:`\\psi`, rad.
    """
    A = np.zeros((N_STATE, N_STATE))
    A[0:3, 6:9] = _rz(yaw).T
    A[3:6, 9:12] = np.eye(3)
    A[11, 12] = 1.0
    B = np.zeros((N_STATE, 12))
    r = np.asarray(r, float)
    S = np.zeros((3, 4, 3))  # S[:, i, :] = [r_i]x
    S[0, :, 1], S[0, :, 2] = -r[:, 2], r[:, 1]
    S[1, :, 0], S[1, :, 2] = r[:, 2], -r[:, 0]
    S[2, :, 0], S[2, :, 1] = -r[:, 1], r[:, 0]
    B[6:9] = np.linalg.solve(inertia_w, S.reshape(3, 12))
    B[9:12] = np.tile(np.eye(3) / mass, 4)
    return A, B


def discrete_srb(
    mass: float, inertia_w: np.ndarray, r: np.ndarray, yaw: float, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold :math:`A_d` (13, 13), :math:`B_d` (13, 12) by ``scipy.linalg.expm``."""
    from scipy.linalg import expm

    A, B = continuous_srb(mass, inertia_w, r, yaw)
    M = np.zeros((N_STATE + 12, N_STATE + 12))
    M[:N_STATE, :N_STATE] = A
    M[:N_STATE, N_STATE:] = B
    E = expm(dt * M)
    return E[:N_STATE, :N_STATE], E[:N_STATE, N_STATE:]


def condensed(Ad: np.ndarray, Bd: np.ndarray, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """Condensed prediction matrices :math:`A_{qp}` (13N, 13) and :math:`B_{qp}` (13N, 12N)."""
    n, m = Bd.shape
    A_qp = np.empty((n * horizon, n))
    G = np.empty((n * horizon, m))  # block k: A_d^k B_d
    P, AB = Ad, Bd
    for k in range(horizon):
        A_qp[n * k : n * (k + 1)] = P
        G[n * k : n * (k + 1)] = AB
        P, AB = Ad @ P, Ad @ AB
    B_qp = np.zeros((n * horizon, m * horizon))
    for j in range(horizon):
        B_qp[n * j :, m * j : m * (j + 1)] = G[: n * (horizon - j)]
    return A_qp, B_qp
