"""The stance-reduced condensed QP of :mod:`invopt.mpc_qp`, compiled with Numba.

The controller builds one QP per MPC solve (every 26 ms, 500 Hz control): in NumPy
that is some forty array calls of a few hundred entries each, about 100 us in the
closed loop; here one call. :func:`invopt.mpc_qp.build_qp` uses it for
``full=False`` (the controller's path); the NumPy formulation stays the reference
(``full=True``, the inverse KKT's path), and the test suite holds the two to each other.

Structure used (:mod:`invopt.mpc_qp`, :func:`invopt.srb.condensed_srb_parts`): the
prediction blocks are :math:`A_d^m B_d = P + c_m Q` with
:math:`c_m = (m + 1/2) \\Delta t^2`, :math:`Q = [R_z^T B_\\omega; B_v]` (rows of
:math:`\\Theta, p`), :math:`P = \\Delta t [B_\\omega; B_v]` (rows of :math:`\\omega, v`),
:math:`B_\\omega = I_w^{-1} [r_i]_\\times`, :math:`B_v = I / m`; the free response is
:math:`A_d^{k+1} x_0` with :math:`A_d^{k+1} = I + t_{k+1} A + t_{k+1}^2 A^2 / 2`; and the
Hessian's block of steps :math:`(j, l)` is
:math:`2 [(N - \\max(j, l)) P^T S P + (\\sum_{k \\ge \\max(j, l)} c_{k-j} c_{k-l}) Q^T S Q]`.
"""

from __future__ import annotations

import math

import numpy as np

from invopt.jit import compiled

__all__ = ["stance_qp"]


@compiled
def stance_qp(x0, X_ref, cols, mass, inertia_w, r, yaw, dt, sw, alpha):
    """Cost and prediction of the stance-reduced QP.

    Parameters
    ----------
    x0 : ndarray (13,)
    X_ref : ndarray (N, 12)
    cols : ndarray (n,) of int
        Stance force columns in the flattened ``(N, 4, 3)`` forces, increasing.
    mass : float
    inertia_w : ndarray (3, 3)
        World-frame inertia about the CoM.
    r : ndarray (4, 3)
        Feet relative to the CoM, world.
    yaw, dt : float
    sw : ndarray (13,)
        :math:`\\sqrt{\\mathrm{diag}(S)}` of one step (0 on the gravity state).
    alpha : float

    Returns
    -------
    H : ndarray (n, n)
    g : ndarray (n,)
    c : float
        Cost :math:`\\tfrac12 U^T H U + g^T U + c`.
    free : ndarray (13 N,)
        :math:`A_{qp} x_0`.
    B_c : ndarray (13 N, n)
        The stance columns of :math:`B_{qp}`.
    """
    N, n, ns = X_ref.shape[0], cols.size, 13
    cy, sy = math.cos(yaw), math.sin(yaw)
    Rt = np.array([[cy, sy, 0.0], [-sy, cy, 0.0], [0.0, 0.0, 1.0]])  # R_z(yaw)^T
    # I_w^{-1} by the adjugate
    M = inertia_w
    a, b, c_, d, e_, f = M[0, 0], M[0, 1], M[0, 2], M[1, 0], M[1, 1], M[1, 2]
    g_, h, i_ = M[2, 0], M[2, 1], M[2, 2]
    A0, B0, C0 = e_ * i_ - f * h, f * g_ - d * i_, d * h - e_ * g_
    s = 1.0 / (a * A0 + b * B0 + c_ * C0)
    Iinv = np.array([[A0 * s, (c_ * h - b * i_) * s, (b * f - c_ * e_) * s],
                     [B0 * s, (a * i_ - c_ * g_) * s, (c_ * d - a * f) * s],
                     [C0 * s, (b * g_ - a * h) * s, (a * e_ - b * d) * s]])
    # B_w (3, 12): I_w^{-1} [r_i]x,  [r]x = [[0, -z, y], [z, 0, -x], [-y, x, 0]]
    Bw = np.empty((3, 12))
    for i in range(4):
        x, y, z = r[i, 0], r[i, 1], r[i, 2]
        for row in range(3):
            u0, u1, u2 = Iinv[row, 0], Iinv[row, 1], Iinv[row, 2]
            Bw[row, 3 * i] = u1 * z - u2 * y
            Bw[row, 3 * i + 1] = u2 * x - u0 * z
            Bw[row, 3 * i + 2] = u0 * y - u1 * x
    Q = np.zeros((6, 12))  # rows of Theta, p
    P = np.zeros((6, 12))  # rows of omega, v
    inv_m = 1.0 / mass
    for col in range(12):
        for row in range(3):
            Q[row, col] = (Rt[row, 0] * Bw[0, col] + Rt[row, 1] * Bw[1, col]
                           + Rt[row, 2] * Bw[2, col])
            P[row, col] = dt * Bw[row, col]
        Q[3 + col % 3, col] = inv_m
        P[3 + col % 3, col] = dt * inv_m
    # free response and the weighted error e = sqrt(S) (A_qp x0 - X_ref)
    free = np.empty(ns * N)
    err = np.empty(ns * N)  # sqrt(S) e, the weights applied twice
    cost = 0.0
    wx, wy, wz = x0[6], x0[7], x0[8]
    th0 = Rt[0, 0] * wx + Rt[0, 1] * wy + Rt[0, 2] * wz  # R_z^T omega
    th1 = Rt[1, 0] * wx + Rt[1, 1] * wy + Rt[1, 2] * wz
    th2 = Rt[2, 0] * wx + Rt[2, 1] * wy + Rt[2, 2] * wz
    for k in range(N):
        t = (k + 1.0) * dt
        o = ns * k
        free[o] = x0[0] + t * th0
        free[o + 1] = x0[1] + t * th1
        free[o + 2] = x0[2] + t * th2
        free[o + 3] = x0[3] + t * x0[9]
        free[o + 4] = x0[4] + t * x0[10]
        free[o + 5] = x0[5] + t * x0[11] + 0.5 * t * t * x0[12]
        for q in range(6, 11):
            free[o + q] = x0[q]
        free[o + 11] = x0[11] + t * x0[12]
        free[o + 12] = x0[12]
        for q in range(ns):
            ref = X_ref[k, q] if q < 12 else 0.0
            ek = sw[q] * (free[o + q] - ref)
            cost += ek * ek
            err[o + q] = sw[q] * ek
    js = np.empty(n, np.int64)  # step and force component of each variable
    cs = np.empty(n, np.int64)
    for a_ in range(n):
        js[a_], cs[a_] = cols[a_] // 12, cols[a_] % 12
    # B_c: block (k, j) of B_qp is A_d^(k - j) B_d = [c_(k-j) Q; P; 0] for k >= j
    B_c = np.zeros((ns * N, n))
    for a_ in range(n):
        j, comp = js[a_], cs[a_]
        for k in range(j, N):
            cm = (k - j + 0.5) * (dt * dt)
            o = ns * k
            for row in range(6):
                B_c[o + row, a_] = cm * Q[row, comp]
                B_c[o + 6 + row, a_] = P[row, comp]
    # g = 2 B_c^T S e by steps: Q^T and P^T of each step's weighted error, (N, 12) each
    eq = np.zeros((N, 12))
    ep = np.zeros((N, 12))
    for k in range(N):
        o = ns * k
        for comp in range(12):
            sq = 0.0
            sp = 0.0
            for row in range(6):
                sq += Q[row, comp] * err[o + row]
                sp += P[row, comp] * err[o + 6 + row]
            eq[k, comp], ep[k, comp] = sq, sp
    grad = np.empty(n)
    for a_ in range(n):
        j, comp = js[a_], cs[a_]
        acc = 0.0
        for k in range(j, N):
            acc += (k - j + 0.5) * (dt * dt) * eq[k, comp] + ep[k, comp]
        grad[a_] = 2.0 * acc
    # Hessian from the two (12, 12) products of the weighted row blocks
    QQ = np.zeros((12, 12))
    PP = np.zeros((12, 12))
    for p_ in range(12):
        for q in range(12):
            sq = 0.0
            sp = 0.0
            for row in range(6):
                sq += (sw[row] * Q[row, p_]) * (sw[row] * Q[row, q])
                sp += (sw[6 + row] * P[row, p_]) * (sw[6 + row] * P[row, q])
            QQ[p_, q] = sq
            PP[p_, q] = sp
    coupling = np.zeros((N, N))  # sum_{k >= max(j, l)} c_(k-j) c_(k-l)
    for j in range(N):
        for l_ in range(N):
            acc = 0.0
            for k in range(max(j, l_), N):
                acc += ((k - j + 0.5) * (dt * dt)) * ((k - l_ + 0.5) * (dt * dt))
            coupling[j, l_] = acc
    H = np.empty((n, n))
    for a_ in range(n):
        ja, ca = js[a_], cs[a_]
        for b_ in range(a_, n):
            jb, cb = js[b_], cs[b_]
            top = max(ja, jb)
            v = 2.0 * ((N - top) * PP[ca, cb] + coupling[ja, jb] * QQ[ca, cb])
            H[a_, b_] = v
            H[b_, a_] = v
        H[a_, a_] += 2.0 * alpha
    return H, grad, cost, free, B_c
