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

__all__ = ["foot_terms", "pin_q_v", "tree_kinematics"]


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


@compiled
def tree_kinematics(buf, q_src, v_src, topo, geom, foot_joint, foot_p, leg_v):
    """Every quantity of :class:`~controllers.robots.kinematics.Kinematics` in one pass over
    a free-flyer tree of revolute joints (the module docstring of
    :mod:`controllers.robots.kinematics`, ``TreeKinematics``).

    ``topo`` (nj, 4): parent, axis (0, 1, 2 for x, y, z; -1 for the universe and the
    free flyer), ``idx_q``, ``idx_v`` per joint; ``geom`` (nj, 16): the joint placement in
    its parent (rotation row-major, translation), the body's centre of mass in the joint
    frame and its mass; ``foot_joint`` (4,), ``foot_p`` (4, 3): each foot frame's joint and
    its origin in that joint's frame.
    """
    q, v, R = pin_q_v(buf, q_src, v_src)
    nj, nv = topo.shape[0], v.size
    Rw = np.zeros((nj, 3, 3))
    Pw = np.zeros((nj, 3))
    W = np.zeros((nj, 3))  # angular velocity, world
    V = np.zeros((nj, 3))  # velocity of the joint origin, world
    Ax = np.zeros((nj, 3))  # joint axis, world
    M = np.empty((3, 3))  # a parent rotation times a joint placement's
    r = np.empty(3)
    for i in range(3):
        Pw[1, i] = q[i]
        for j in range(3):
            Rw[1, i, j] = R[i, j]
    for i in range(3):  # the base twist back in the world frame
        V[1, i] = R[i, 0] * v[0] + R[i, 1] * v[1] + R[i, 2] * v[2]
        W[1, i] = R[i, 0] * v[3] + R[i, 1] * v[4] + R[i, 2] * v[5]
    for k in range(2, nj):
        par, ax, iq, iv = topo[k, 0], topo[k, 1], topo[k, 2], topo[k, 3]
        g = geom[k]
        for i in range(3):
            for j in range(3):
                M[i, j] = (Rw[par, i, 0] * g[j] + Rw[par, i, 1] * g[3 + j]
                           + Rw[par, i, 2] * g[6 + j])
        c, s = np.cos(q[iq]), np.sin(q[iq])
        a1, a2 = (ax + 1) % 3, (ax + 2) % 3  # rotation about e_ax: columns a1, a2 turn
        for i in range(3):
            Rw[k, i, ax] = M[i, ax]
            Rw[k, i, a1] = c * M[i, a1] + s * M[i, a2]
            Rw[k, i, a2] = -s * M[i, a1] + c * M[i, a2]
            Ax[k, i] = M[i, ax]
            Pw[k, i] = Pw[par, i] + (Rw[par, i, 0] * g[9] + Rw[par, i, 1] * g[10]
                                     + Rw[par, i, 2] * g[11])
        d0, d1, d2 = Pw[k, 0] - Pw[par, 0], Pw[k, 1] - Pw[par, 1], Pw[k, 2] - Pw[par, 2]
        w0, w1, w2 = W[par, 0], W[par, 1], W[par, 2]
        V[k, 0] = V[par, 0] + w1 * d2 - w2 * d1
        V[k, 1] = V[par, 1] + w2 * d0 - w0 * d2
        V[k, 2] = V[par, 2] + w0 * d1 - w1 * d0
        for i in range(3):
            W[k, i] = W[par, i] + Ax[k, i] * v[iv]
    com = np.zeros(3)
    vcom = np.zeros(3)
    mass = 0.0
    for k in range(1, nj):
        g = geom[k]
        m = g[15]
        if m == 0.0:
            continue
        for i in range(3):
            r[i] = Rw[k, i, 0] * g[12] + Rw[k, i, 1] * g[13] + Rw[k, i, 2] * g[14]
        com[0] += m * (Pw[k, 0] + r[0])
        com[1] += m * (Pw[k, 1] + r[1])
        com[2] += m * (Pw[k, 2] + r[2])
        vcom[0] += m * (V[k, 0] + W[k, 1] * r[2] - W[k, 2] * r[1])
        vcom[1] += m * (V[k, 1] + W[k, 2] * r[0] - W[k, 0] * r[2])
        vcom[2] += m * (V[k, 2] + W[k, 0] * r[1] - W[k, 1] * r[0])
        mass += m
    com /= mass
    vcom /= mass
    pos = np.empty((4, 3))
    vel = np.empty((4, 3))
    J = np.zeros((4, 3, nv))
    J_leg = np.empty((4, 3, 3))
    for f in range(4):
        jt = foot_joint[f]
        for i in range(3):
            pos[f, i] = Pw[jt, i] + (Rw[jt, i, 0] * foot_p[f, 0] + Rw[jt, i, 1] * foot_p[f, 1]
                                     + Rw[jt, i, 2] * foot_p[f, 2])
        d0, d1, d2 = pos[f, 0] - Pw[jt, 0], pos[f, 1] - Pw[jt, 1], pos[f, 2] - Pw[jt, 2]
        vel[f, 0] = V[jt, 0] + W[jt, 1] * d2 - W[jt, 2] * d1
        vel[f, 1] = V[jt, 1] + W[jt, 2] * d0 - W[jt, 0] * d2
        vel[f, 2] = V[jt, 2] + W[jt, 0] * d1 - W[jt, 1] * d0
        # base: d p / d v_lin = R, d p / d omega_local = -[p - p_base]x R
        e0, e1, e2 = pos[f, 0] - Pw[1, 0], pos[f, 1] - Pw[1, 1], pos[f, 2] - Pw[1, 2]
        for j in range(3):
            J[f, 0, j], J[f, 1, j], J[f, 2, j] = R[0, j], R[1, j], R[2, j]
            J[f, 0, 3 + j] = e2 * R[1, j] - e1 * R[2, j]
            J[f, 1, 3 + j] = e0 * R[2, j] - e2 * R[0, j]
            J[f, 2, 3 + j] = e1 * R[0, j] - e0 * R[1, j]
        k = jt
        while k > 1:  # the joints supporting the foot: a_k x (p - p_k)
            iv = topo[k, 3]
            r0, r1, r2 = pos[f, 0] - Pw[k, 0], pos[f, 1] - Pw[k, 1], pos[f, 2] - Pw[k, 2]
            J[f, 0, iv] = Ax[k, 1] * r2 - Ax[k, 2] * r1
            J[f, 1, iv] = Ax[k, 2] * r0 - Ax[k, 0] * r2
            J[f, 2, iv] = Ax[k, 0] * r1 - Ax[k, 1] * r0
            k = topo[k, 0]
        for r_ in range(3):
            for j in range(3):
                J_leg[f, r_, j] = J[f, r_, leg_v[3 * f + j]]
    return pos, vel, J_leg, J, com, vcom, q, v, R
