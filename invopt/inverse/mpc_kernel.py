"""The first-step output error's batch of QPs, compiled with Numba.

Most MPC solves of a trot have no active constraint: the QP's solution is the
unconstrained minimiser :math:`U = -H^{-1} g`, and its sensitivity to the state weights
is :math:`\\partial U / \\partial w = -H^{-1} D` (:mod:`invopt.inverse.mpc_output`). One
compiled call does, for every solve, the QP build of :func:`invopt.mpc_qp_kernel.stance_qp`,
the Cholesky factor of :math:`H`, that minimiser, the check of every bound and pyramid row,
and the first-step rows of the sensitivity; the solves it flags infeasible go to DAQP and
the active-set sensitivity in Python. NumPy per-call costs (some twenty calls of a few
hundred entries per solve) would otherwise exceed the arithmetic.
"""

from __future__ import annotations

import numpy as np

from invopt.jit import compiled
from invopt.mpc_qp_kernel import stance_qp

__all__ = ["first_step_batch"]


@compiled
def _cholesky_solve(L, b):
    """:math:`x = (L L^T)^{-1} b` for ``b`` (n, k), by two triangular substitutions (the
    right-hand sides innermost: contiguous rows)."""
    n, k = b.shape
    y = b.copy()
    for i in range(n):
        for j in range(i):
            lij = L[i, j]
            for c in range(k):
                y[i, c] -= lij * y[j, c]
        d = L[i, i]
        for c in range(k):
            y[i, c] /= d
    for i in range(n - 1, -1, -1):
        for j in range(i + 1, n):
            lji = L[j, i]
            for c in range(k):
                y[i, c] -= lji * y[j, c]
        d = L[i, i]
        for c in range(k):
            y[i, c] /= d
    return y


@compiled
def first_step_batch(x0, X_ref, cols, counts, mass, inertia_w, r, yaw, dt, sw, mu, f_max,
                     tol, jac):
    """First-step forces (and their weight sensitivities) of ``S`` stance-reduced QPs.

    Parameters
    ----------
    x0 : ndarray (S, 13)
    X_ref : ndarray (S, N, 12)
    cols : ndarray (S, n_max) of int
        Stance columns of each solve (the first ``counts[s]`` entries).
    counts : ndarray (S,) of int
    mass : float
    inertia_w : ndarray (S, 3, 3)
    r : ndarray (S, 4, 3)
    yaw : ndarray (S,)
    dt : float
    sw : ndarray (13,)
        :math:`\\sqrt{w}` with 0 on the gravity state (force weight one).
    mu, f_max, tol : float
        Friction coefficient, normal-force limit, feasibility tolerance (N).
    jac : bool
        Also return the sensitivities.

    Returns
    -------
    u0 : ndarray (S, 12)
        First-step forces, zero on swing feet (valid where ``feasible``).
    feasible : ndarray (S,) of bool
        The unconstrained minimiser satisfies every constraint.
    du0 : ndarray (S, 12, 12)
        :math:`\\partial u_0 / \\partial w` (zeros when ``jac`` is false or not feasible).
    """
    S = x0.shape[0]
    N = X_ref.shape[1]
    u0 = np.zeros((S, 12))
    du0 = np.zeros((S, 12, 12))
    feasible = np.zeros(S, np.bool_)
    for s in range(S):
        n = counts[s]
        c = cols[s, :n]
        H, g, _, free, B_c = stance_qp(x0[s], X_ref[s], c, mass, inertia_w[s], r[s], yaw[s],
                                       dt, sw, 1.0)
        L = np.linalg.cholesky(H)
        rhs = np.empty((n, 1))
        for i in range(n):
            rhs[i, 0] = -g[i]
        u = _cholesky_solve(L, rhs)[:, 0]
        ok = True
        for f in range(n // 3):
            fx, fy, fz = u[3 * f], u[3 * f + 1], u[3 * f + 2]
            if (fz < -tol or fz > f_max + tol or abs(fx) > mu * fz + tol
                    or abs(fy) > mu * fz + tol):
                ok = False
                break
        feasible[s] = ok
        if not ok:
            continue
        for i in range(n):
            if c[i] < 12:
                u0[s, c[i]] = u[i]
        if not jac:
            continue
        # D = 2 sum_k B_kj^T e_kj, e the unweighted error of the predicted states
        e = free.copy()
        for k in range(N):
            for q in range(12):
                e[13 * k + q] -= X_ref[s, k, q]
        for row in range(13 * N):
            acc = 0.0
            for i in range(n):
                acc += B_c[row, i] * u[i]
            e[row] += acc
        D = np.zeros((n, 12))
        for k in range(N):
            for q in range(12):
                ek = 2.0 * e[13 * k + q]
                for i in range(n):
                    D[i, q] += B_c[13 * k + q, i] * ek
        # first-step rows of H^{-1} D: (H^{-1})_{first,:} = solve(H, E_first)^T
        nf = 0
        for i in range(n):
            if c[i] < 12:
                nf += 1
        E = np.zeros((n, nf))
        j = 0
        for i in range(n):
            if c[i] < 12:
                E[i, j] = 1.0
                j += 1
        Z = _cholesky_solve(L, E)
        j = 0
        for i in range(n):
            if c[i] < 12:
                for q in range(12):
                    acc = 0.0
                    for l_ in range(n):
                        acc += Z[l_, j] * D[l_, q]
                    du0[s, c[i], q] = -acc
                j += 1
    return u0, feasible, du0
