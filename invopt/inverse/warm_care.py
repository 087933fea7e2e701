"""The discounted CARE from a nearby gain: Newton's method with its factorisation reused.

A fit evaluates the gain family at many close points. From a stabilising gain
:math:`K_0` near the solution, Newton's method on the Riccati residual

.. math::

    \\mathcal{R}(P) = A_\\tau^T P + P A_\\tau - P B H_F^{-1} B^T P + H_X

solves :math:`A_j^T \\Delta + \\Delta A_j = -\\mathcal{R}(P_j)` with the closed loop
:math:`A_j = A_\\tau - B H_F^{-1} B^T P_j` (Kleinman's iteration). Each step needs a new
eigendecomposition of :math:`A_j`, the cost of the step. The *chord* variant keeps the
factorisation :math:`A_0 = V \\Lambda V^{-1}` of the start's closed loop for every
step: a solve is then a change of basis and an elementwise division,

.. math::

    \\Delta = V^{-T} \\left[(V^T \\mathcal{R}(P_j) V) \\oslash D\\right] V^{-1} ,
    \\qquad D_{ab} = -(\\lambda_a + \\lambda_b) ,

and the iteration converges linearly with a rate of the order of
:math:`\\lVert B (K_j - K_0) \\rVert / \\min |D|`, small when the start is close. Where a
step contracts by less than :data:`REFACTOR` the closed loop is factorised again at the
current gain (a full Newton step), so a far start still converges quadratically. The
first step from :math:`K_0` is the policy evaluation of :math:`K_0`
(:math:`A_0^T P_0 + P_0 A_0 + H_X + K_0^T H_F K_0 = 0`), as in Kleinman's iteration.

The start is the first-order prediction :math:`K_0 = K_1 + \\sum_j \\partial_j K\\,
\\Delta\\theta_j + \\partial_\\kappa K\\, \\Delta\\kappa` from the last evaluation with
derivatives, or that evaluation's gain itself.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from invopt.lqr import eig_lyap_parts

__all__ = ["ChordResult", "chord_newton"]

REFACTOR = 0.25  # a chord step contracting less than this: factorise the closed loop again
TOL = 1e-13  # relative change of the gain at convergence
FLOOR = 1e-10  # a change below this that stops shrinking: round-off, converged
MAX_FACTOR = 8
MAX_STEPS = 60


class _Basis:
    """The eigenbasis Lyapunov solver of one closed loop."""

    def __init__(self, Acl: np.ndarray) -> None:
        self.ok = False
        if not np.all(np.isfinite(Acl)):
            return
        lam, V = np.linalg.eig(Acl)
        if lam.real.max() >= 0:
            return
        parts = eig_lyap_parts(lam, V)
        if parts is None:
            return
        self.denom, self.Vinv = parts
        self.V, self.ok = V, True

    def solve(self, C: np.ndarray) -> np.ndarray:
        """:math:`X` with :math:`A^T X + X A + C = 0` (symmetrised)."""
        X = (self.Vinv.T @ ((self.V.T @ C @ self.V) / self.denom) @ self.Vinv).real
        return 0.5 * (X + X.T)


class ChordResult(NamedTuple):
    """``P`` and ``K`` (None when not converged); ``started``: the start stabilised the
    closed loop (a failure after it is the iteration's, not the start's)."""

    P: np.ndarray | None
    K: np.ndarray | None
    started: bool


def chord_newton(At: np.ndarray, B: np.ndarray, H_X: np.ndarray, H_F: np.ndarray,
                 K0: np.ndarray) -> ChordResult:
    """The CARE of :math:`(A_\\tau, B, H_X, H_F)` by the chord-Newton iteration from the
    gain ``K0`` (module docstring). No solution (``P`` None) when ``K0`` does not
    stabilise :math:`A_\\tau`, a closed loop's eigenvectors are too ill-conditioned to
    use, or the iteration does not converge: the caller falls back to the Schur
    method."""
    fail = ChordResult(None, None, True)
    basis = _Basis(At - B @ K0)
    if not basis.ok:
        return ChordResult(None, None, False)
    P = basis.solve(H_X + K0.T @ H_F @ K0)
    K = np.linalg.solve(H_F, B.T @ P)
    factors, last = 1, np.inf
    for _ in range(MAX_STEPS):
        PA = P @ At
        R = PA + PA.T - (P @ B) @ K + H_X
        D = basis.solve(R)
        dK = np.linalg.solve(H_F, B.T @ D)
        P = P + D
        K = K + dK
        if not np.all(np.isfinite(K)):
            return fail
        change = float(np.linalg.norm(dK)) / max(float(np.linalg.norm(K)), 1e-300)
        if change <= TOL or (change <= FLOOR and change >= 0.5 * last):
            return ChordResult(0.5 * (P + P.T), np.linalg.solve(H_F, B.T @ P), True)
        if change > REFACTOR * last:
            if factors >= MAX_FACTOR:
                return fail
            basis = _Basis(At - B @ K)
            factors += 1
            if not basis.ok:
                return fail
        last = change
    return fail
