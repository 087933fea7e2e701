"""MIT's single-rigid-body (SRB) model: 13 states with a gravity state, exact ZOH.

The model of the convex MPC (:mod:`controllers.convex_mpc`) and of its inverse
(:mod:`invopt.inverse.kkt`); pure NumPy.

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

Structure. :math:`A` maps :math:`\\omega \\to \\Theta`, :math:`v \\to p` and
:math:`g \\to v_z` only, and :math:`B` enters :math:`\\omega` and :math:`v` only, so
:math:`A^3 = 0` (its only non-zero square entry is :math:`(A^2)_{p_z, g} = 1`) and
:math:`A^2 B = 0`. The augmented matrix :math:`M` then has :math:`M^3 = 0` and the
exponential is the exact three-term series

.. math::

    A_d = I + \\Delta t A + \\tfrac{\\Delta t^2}{2} A^2 ,\\qquad
    B_d = \\Delta t B + \\tfrac{\\Delta t^2}{2} A B ,\\qquad
    A_d^k = I + k \\Delta t A + \\tfrac{(k \\Delta t)^2}{2} A^2 ,\\qquad
    A_d^m B_d = \\Delta t B + (m + \\tfrac12) \\Delta t^2 A B ,

which :func:`discrete_srb` and :func:`condensed_srb` evaluate (equal to
``scipy.linalg.expm`` and to :func:`condensed` up to round-off, see
``tests/controllers/test_speed_equivalence.py``).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from invopt.rotations import rot_z

__all__ = [
    "N_STATE",
    "condensed",
    "condensed_srb",
    "condensed_srb_parts",
    "continuous_srb",
    "discrete_srb",
    "inv3",
    "world_inertia",
]

N_STATE = 13


def world_inertia(inertia_body: np.ndarray, yaw: float) -> np.ndarray:
    """:math:`I_w = R_z(\\psi) I_b R_z(\\psi)^T`, shape (3, 3), kg m^2."""
    R = rot_z(yaw)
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
    A[0:3, 6:9] = rot_z(yaw).T
    A[3:6, 9:12] = np.eye(3)
    A[11, 12] = 1.0
    B = np.zeros((N_STATE, 12))
    B[6:9], B[9:12] = _input_blocks(mass, inertia_w, r)
    return A, B


def _input_blocks(mass: float, inertia_w: np.ndarray, r: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Rows of :math:`B`: :math:`I_w^{-1} [r_i]_\\times` (3, 12) and :math:`I / m` (3, 12)."""
    S = np.zeros(36)  # (3, 4, 3) flattened: S[:, i, :] = [r_i]x
    S[_SKEW_AT] = np.asarray(r, float).reshape(-1)[_SKEW_FROM] * _SKEW_SIGN
    return inv3(inertia_w) @ S.reshape(3, 12), _TILED_EYE / mass


def inv3(M: np.ndarray) -> np.ndarray:
    """Inverse of a 3 x 3 matrix by its adjugate, :math:`M^{-1} = \\mathrm{adj}(M) / \\det M`.

    Python floats: a fraction of ``numpy.linalg``'s per-call cost for the MPC's inertia
    (symmetric positive definite, condition number ~4, so the explicit inverse loses nothing
    against a factorisation).

    Raises
    ------
    ShapeError
        If ``M`` is not 3 x 3.
    ZeroDivisionError
        If ``M`` is singular.
    """
    M = np.asarray(M, float)
    if M.shape != (3, 3):
        from invopt.errors import ShapeError

        raise ShapeError(f"inv3: expected a (3, 3) matrix, found shape {M.shape}")
    (a, b, c), (d, e, f), (g, h, i) = M.tolist()
    A, B, C = e * i - f * h, f * g - d * i, d * h - e * g  # cofactors of the first row
    s = 1.0 / (a * A + b * B + c * C)
    return np.array([A * s, (c * h - b * i) * s, (b * f - c * e) * s,
                     B * s, (a * i - c * g) * s, (c * d - a * f) * s,
                     C * s, (b * g - a * h) * s, (a * e - b * d) * s]).reshape(3, 3)


def _skew_layout() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where ``[r_i]x`` of the four feet go in ``S`` (3, 4, 3), from which ``r`` entry, sign."""
    at, src, sign = [], [], []
    for i in range(4):  # [r]x = [[0, -z, y], [z, 0, -x], [-y, x, 0]]
        for row, col, comp, sg in ((0, 1, 2, -1.0), (0, 2, 1, 1.0), (1, 0, 2, 1.0),
                                   (1, 2, 0, -1.0), (2, 0, 1, -1.0), (2, 1, 0, 1.0)):
            at.append(row * 12 + 3 * i + col)
            src.append(3 * i + comp)
            sign.append(sg)
    return np.array(at), np.array(src), np.array(sign)


_SKEW_AT, _SKEW_FROM, _SKEW_SIGN = _skew_layout()
_TILED_EYE = np.tile(np.eye(3), 4)


def discrete_srb(
    mass: float, inertia_w: np.ndarray, r: np.ndarray, yaw: float, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold :math:`A_d` (13, 13), :math:`B_d` (13, 12).

    The three-term series of the module docstring (:math:`M^3 = 0`), which is the
    exponential exactly; ``scipy.linalg.expm`` of the augmented matrix agrees to round-off.
    """
    A, B = continuous_srb(mass, inertia_w, r, yaw)
    AB = A @ B
    Ad = np.eye(N_STATE) + dt * A
    Ad[5, 12] = 0.5 * dt * dt  # (A^2)[z, g] = 1 is A^2's only non-zero entry
    return Ad, dt * B + (0.5 * dt * dt) * AB


@functools.lru_cache(maxsize=32)
def _free_prediction(horizon: int, dt: float) -> np.ndarray:
    """Yaw-independent part of :math:`A_d^{k+1}`, k = 0..N-1, shape (N, 13, 13)."""
    k1 = (np.arange(horizon) + 1.0) * dt
    A = np.tile(np.eye(N_STATE), (horizon, 1, 1))
    for i in range(3):
        A[:, 3 + i, 9 + i] = k1
    A[:, 11, 12] = k1
    A[:, 5, 12] = 0.5 * k1 * k1
    return A


@functools.lru_cache(maxsize=32)
def _step_factors(horizon: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """:math:`(k+1) \\Delta t` and :math:`(m + 1/2) \\Delta t^2`, shape (N, 1, 1) each."""
    k1 = ((np.arange(horizon) + 1.0) * dt)[:, None, None]
    m = (np.arange(horizon) + 0.5)[:, None, None] * (dt * dt)
    k1.flags.writeable = m.flags.writeable = False
    return k1, m


@functools.lru_cache(maxsize=32)
def _toeplitz_index(horizon: int) -> np.ndarray:
    """Flat index into ``G`` (N + 1, 13, 12) of every entry of :math:`B_{qp}` (13 N, 12 N):
    block :math:`(k, j)` is ``G[k - j]`` for ``j <= k``, else ``G[N]`` (a zero block)."""
    k = np.arange(horizon)
    d = k[:, None] - k[None, :]
    block = np.where(d >= 0, d, horizon)  # (N, N)
    r, c = np.arange(N_STATE), np.arange(12)
    idx = (block[:, None, :, None] * N_STATE + r[None, :, None, None]) * 12 + c
    idx = idx.reshape(N_STATE * horizon, 12 * horizon)
    idx.flags.writeable = False
    return idx


def condensed_srb(
    mass: float, inertia_w: np.ndarray, r: np.ndarray, yaw: float, dt: float, horizon: int
) -> tuple[np.ndarray, np.ndarray]:
    """:math:`A_{qp}` (13N, 13) and :math:`B_{qp}` (13N, 12N) of the SRB in closed form.

    Same result as ``condensed(*discrete_srb(...), horizon)`` (up to round-off) without
    the matrix powers: :math:`A_d^{k+1} = I + (k+1) \\Delta t A + ((k+1) \\Delta t)^2 A^2 / 2`
    and :math:`A_d^m B_d = \\Delta t B + (m + 1/2) \\Delta t^2 A B` (module docstring).
    """
    A_qp, G, _, _ = condensed_srb_parts(mass, inertia_w, r, yaw, dt, horizon)
    return A_qp, G.reshape(-1)[_toeplitz_index(int(horizon))]  # one gather of the blocks


def condensed_srb_parts(
    mass: float, inertia_w: np.ndarray, r: np.ndarray, yaw: float, dt: float, horizon: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:math:`A_{qp}`, the blocks of :math:`B_{qp}` and their two (6, 12) row blocks.

    Returns ``(A_qp, G, Q, P)``: ``G`` (N + 1, 13, 12) holds :math:`A_d^m B_d` for
    m = 0..N-1 and a zero block ``G[N]`` (:math:`B_{qp}` is
    ``G.reshape(-1)[_toeplitz_index(N)]``); :math:`A_d^m B_d = P + c_m Q` with
    :math:`c_m = (m + 1/2) \\Delta t^2`, :math:`Q = [R_z^T B_\\omega; B_v]` in the rows of
    :math:`\\Theta, p` and :math:`P = \\Delta t [B_\\omega; B_v]` in the rows of
    :math:`\\omega, v`.
    """
    N, n = int(horizon), N_STATE
    c, s = math.cos(yaw), math.sin(yaw)
    Rt = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])  # R_z(yaw)^T
    B_w, B_v = _input_blocks(mass, inertia_w, r)
    k1, m = _step_factors(N, float(dt))
    A_qp = _free_prediction(N, float(dt)).copy()
    A_qp[:, 0:3, 6:9] = k1 * Rt
    Q = np.concatenate((Rt @ B_w, B_v))
    P = np.concatenate((dt * B_w, dt * B_v))
    G = np.zeros((N + 1, n, 12))  # G[m] = A_d^m B_d; G[N] = 0 fills j > k
    G[:N, 0:6] = m * Q
    G[:N, 6:12] = P
    return A_qp.reshape(n * N, n), G, Q, P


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
