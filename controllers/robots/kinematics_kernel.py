"""Array plumbing around the Pinocchio pass of :mod:`controllers.robots.kinematics`,
compiled with Numba.

Before the pass: the state's packed buffer (pose, twist, q, dq) to Pinocchio's
:math:`q` (position, quaternion xyzw, joints in Pinocchio's order) and :math:`v`
(base-frame twist :math:`R^T \\dot p`, :math:`R^T \\omega`, joint rates), with the base
rotation :math:`R` of the quaternion. After it: foot velocities :math:`J_i v` and the
legs' (3, 3) Jacobian blocks from the four (6, nv) frame Jacobians.

Why compiled: these are a dozen NumPy calls on arrays of 3 to 108 entries each control
tick, where the calls cost more than the arithmetic (``bench/sim_mpc.py``).
"""

from __future__ import annotations

import numpy as np

from invopt.jit import compiled

__all__ = ["foot_terms", "pin_q_v"]


@compiled
def pin_q_v(buf, q_src, v_src):
    """Pinocchio ``q`` (19,), ``v`` (18,) and the base rotation ``R`` (3, 3) of a state.

    ``buf`` is (pose (7, quaternion wxyz), world twist (6), q, dq); ``q_src`` and
    ``v_src`` gather Pinocchio's layout from it (the twist still in the world frame).
    """
    w, x, y, z = buf[3], buf[4], buf[5], buf[6]
    xx, yy, zz, xy, xz, yz = x * x, y * y, z * z, x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    R = np.empty((3, 3))
    R[0, 0], R[0, 1], R[0, 2] = 1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy)
    R[1, 0], R[1, 1], R[1, 2] = 2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx)
    R[2, 0], R[2, 1], R[2, 2] = 2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy)
    q = np.empty(q_src.size)
    for i in range(q_src.size):
        q[i] = buf[q_src[i]]
    v = np.empty(v_src.size)
    for i in range(v_src.size):
        v[i] = buf[v_src[i]]
    for o in (0, 3):  # R^T of the linear and the angular velocity
        a, b, c = v[o], v[o + 1], v[o + 2]
        for j in range(3):
            v[o + j] = a * R[0, j] + b * R[1, j] + c * R[2, j]
    return q, v, R


@compiled
def foot_terms(J6, v, leg_v):
    """Foot velocities ``J6[i, :3] @ v`` (4, 3) and leg Jacobians (4, 3, 3),
    ``J_leg[i, r, j] = J6[i, r, leg_v[3 i + j]]``, of the frame Jacobians ``J6`` (4, 6, nv)."""
    nv = v.size
    vel = np.empty((4, 3))
    J_leg = np.empty((4, 3, 3))
    for i in range(4):
        for r in range(3):
            acc = 0.0
            for c in range(nv):
                acc += J6[i, r, c] * v[c]
            vel[i, r] = acc
            for j in range(3):
                J_leg[i, r, j] = J6[i, r, leg_v[3 * i + j]]
    return vel, J_leg
