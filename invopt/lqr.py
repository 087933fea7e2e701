"""Forward oracles: discounted continuous-time LQR by the CARE and by Kleinman.

For the linear model :math:`\\dot x = A x + B F` and the discounted cost

.. math::

    J = \\int_0^\\infty e^{-t/\\tau} \\left(x^T H_X x + F^T H_F F\\right) dt ,

the optimal policy is :math:`F = -K x` with :math:`K = H_F^{-1} B^T P`, where
:math:`P` solves the discounted algebraic Riccati equation

.. math::

    A^T P + P A - P/\\tau - P B H_F^{-1} B^T P + H_X = 0 ,

i.e. the ordinary CARE of the shifted matrix :math:`A_\\tau = A - I/(2\\tau)`.
(:math:`\\tau = \\infty`, passed as ``None``, is the undiscounted problem.)
Two independent solvers are provided and must agree: :func:`care` (Schur
method, :func:`scipy.linalg.solve_continuous_are`) and :func:`kleinman` (policy
iteration: Lyapunov solves of the closed loop from a stabilising gain found by
Bass's method, independent of the Riccati solver).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from invopt.errors import ConfigError, InfeasibleFitError, ShapeError

__all__ = [
    "CARESolution",
    "care",
    "check_shape",
    "controllability_rank",
    "eig_lyap_parts",
    "kleinman",
    "lyap_batch",
    "lyap_eig",
    "shifted",
    "stabilising_gain",
]


def check_shape(name: str, array: np.ndarray, expected: tuple[int, ...]) -> np.ndarray:
    """Return ``array`` as float64, or raise :class:`ShapeError` naming it.

    The message reads "expected (12, 12), found (12, 13) for H_X".
    """
    arr = np.asarray(array, dtype=float)
    if arr.shape != tuple(expected):
        raise ShapeError(
            f"expected {tuple(expected)}, found {arr.shape} for {name}; "
            "check the state and force dimensions of the model"
        )
    if not np.all(np.isfinite(arr)):
        raise ShapeError(f"{name} has non-finite entries; expected a finite matrix")
    return arr


def _check_problem(A, B, H_X=None, H_F=None):
    A = np.asarray(A, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ShapeError(f"expected a square matrix (n, n), found {A.shape} for A")
    n = A.shape[0]
    B = np.asarray(B, dtype=float)
    if B.ndim != 2 or B.shape[0] != n:
        raise ShapeError(f"expected ({n}, m), found {B.shape} for B")
    m = B.shape[1]
    out = [check_shape("A", A, (n, n)), check_shape("B", B, (n, m))]
    if H_X is not None:
        out.append(check_shape("H_X", H_X, (n, n)))
    if H_F is not None:
        out.append(check_shape("H_F", H_F, (m, m)))
    return out


def shifted(A: np.ndarray, tau: float | None) -> np.ndarray:
    """:math:`A_\\tau = A - I/(2\\tau)` (``A`` itself when ``tau`` is ``None``)."""
    if tau is None:
        return np.asarray(A, dtype=float)
    if not tau > 0:
        raise ConfigError(f"tau must be a positive number of seconds, found {tau}")
    return np.asarray(A, dtype=float) - np.eye(len(A)) / (2.0 * tau)


def controllability_rank(A: np.ndarray, B: np.ndarray, rtol: float = 1e-10) -> int:
    """Rank of the controllability matrix :math:`[B, AB, \\dots, A^{n-1}B]` (scaled)."""
    A, B = _check_problem(A, B)
    n = len(A)
    blocks, M = [], B / max(np.linalg.norm(B), 1e-300)
    scale = max(np.linalg.norm(A, 2), 1e-300)
    for _ in range(n):
        blocks.append(M)
        M = A @ M / scale
    s = np.linalg.svd(np.hstack(blocks), compute_uv=False)
    return int((s > rtol * s[0]).sum())


class CARESolution(NamedTuple):
    """What :func:`care` returns: ``P`` (n, n) and ``K`` (m, n); unpacks as ``P, K``."""

    P: np.ndarray
    K: np.ndarray


def care(
    A: np.ndarray, B: np.ndarray, H_X: np.ndarray, H_F: np.ndarray, tau: float | None = None
) -> CARESolution:
    """Discounted LQR by the Schur method.

    Parameters
    ----------
    A, B : ndarray (n, n), (n, m)
        Linear model :math:`\\dot x = A x + B F`.
    H_X, H_F : ndarray (n, n), (m, m)
        State and force weights, :math:`H_X \\succeq 0`, :math:`H_F \\succ 0`.
    tau : float or None
        Discount time constant, s (``None``: undiscounted).

    Returns
    -------
    CARESolution
        A named tuple ``(P, K)``:
    P : ndarray (n, n)
        Solution of :math:`A_\\tau^T P + P A_\\tau - P B H_F^{-1} B^T P + H_X = 0`.
    K : ndarray (m, n)
        Gain, :math:`K = H_F^{-1} B^T P`, policy :math:`F = -K x`.

    Raises
    ------
    ShapeError
        On mismatched dimensions (naming the matrix and both shapes).
    InfeasibleFitError
        When the Riccati equation has no stabilising solution.
    """
    import scipy.linalg as sla  # not at module level: a fit imports it while the log streams

    A, B, H_X, H_F = _check_problem(A, B, H_X, H_F)
    At = shifted(A, tau)
    try:  # overflow of huge (trial) weights raises here instead of warning in LAPACK's wrapper
        with np.errstate(over="raise", invalid="raise", divide="raise"):
            P = sla.solve_continuous_are(At, B, H_X, H_F)
    except FloatingPointError as exc:
        raise InfeasibleFitError(
            f"the Riccati equation overflows ({exc}): the weights span too many decades for "
            "double precision; rescale them (or the model's units)"
        ) from exc
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise InfeasibleFitError(
            f"the Riccati equation has no stabilising solution ({exc}); check that (A, B) is "
            "stabilisable, H_F is positive definite and H_X >= 0"
        ) from exc
    P = 0.5 * (P + P.T)
    return CARESolution(P, np.linalg.solve(H_F, B.T @ P))


def lyap_batch(A: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Solve :math:`A^T X_k + X_k A + C_k = 0` for a stack of ``C`` (k, n, n).

    Uses one eigendecomposition :math:`A = V \\Lambda V^{-1}` for all right-hand
    sides: :math:`X = V^{-T} [\\tilde C_{ij} / -(\\lambda_i + \\lambda_j)] V^{-1}` with
    :math:`\\tilde C = V^T C V`. Falls back to the Bartels-Stewart solver when
    ``V`` is ill-conditioned (near-defective ``A``).
    """
    import scipy.linalg as sla  # not at module level: a fit imports it while the log streams

    A = np.asarray(A, dtype=float)
    C = np.asarray(C, dtype=float)
    single = C.ndim == 2
    Cs = C[None] if single else C
    lam, V = np.linalg.eig(A)
    X = lyap_eig(lam, V, Cs)
    if X is None:
        if np.min(np.abs(lam[:, None] + lam[None, :])) <= 1e-8 * max(
                1.0, float(np.abs(lam).max())):
            raise InfeasibleFitError(
                "the Lyapunov equation is singular: A has eigenvalues summing to zero (a "
                "marginal mode, e.g. an integrator with zero weight and no discount)")
        X = np.stack([sla.solve_continuous_lyapunov(A.T, -c) for c in Cs])
        X = 0.5 * (X + np.swapaxes(X, -1, -2))
    return X[0] if single else X


def eig_lyap_parts(lam: np.ndarray, V: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray] | None:
    """The pieces of a Lyapunov solve in the eigenbasis of :math:`A = V \\Lambda V^{-1}`:
    the denominators :math:`-(\\lambda_i + \\lambda_j)` and :math:`V^{-1}`; None when
    a denominator is near zero or :math:`V` too ill-conditioned to use."""
    denom = -(lam[:, None] + lam[None, :])
    if not np.min(np.abs(denom)) > 1e-12 * max(1.0, float(np.abs(lam).max())):
        return None
    try:
        Vinv = np.linalg.inv(V)
    except np.linalg.LinAlgError:
        return None
    # 1-norm condition estimate (an SVD per call costs more than the solve)
    if not np.linalg.norm(V, 1) * np.linalg.norm(Vinv, 1) < 1e8:
        return None
    return denom, Vinv


def lyap_eig(lam: np.ndarray, V: np.ndarray, C: np.ndarray) -> np.ndarray | None:
    """:func:`lyap_batch` from a given eigendecomposition :math:`A = V \\Lambda V^{-1}`
    (stack ``C`` (k, n, n)); None when it is too ill-conditioned to use."""
    parts = eig_lyap_parts(lam, V)
    if parts is None:
        return None
    denom, Vinv = parts
    X = (Vinv.T @ ((V.T @ C @ V) / denom) @ Vinv).real
    return 0.5 * (X + np.swapaxes(X, -1, -2))


def stabilising_gain(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """A stabilising gain by Bass's method (no Riccati solver involved).

    With :math:`\\beta > \\max_i |\\mathrm{Re}\\,\\lambda_i(A)|`, solve
    :math:`(A + \\beta I) W + W (A + \\beta I)^T = 2 B B^T`; then
    :math:`K = B^T W^{-1}` makes :math:`A - B K` Hurwitz when (A, B) is controllable.
    """
    import scipy.linalg as sla  # not at module level: a fit imports it while the log streams

    A, B = _check_problem(A, B)
    n = len(A)
    beta = 1.0 + np.abs(np.linalg.eigvals(A).real).max() + np.linalg.norm(A, 2) * 1e-3
    Ab = A + beta * np.eye(n)
    W = sla.solve_continuous_lyapunov(Ab, 2.0 * B @ B.T)
    try:
        return B.T @ np.linalg.inv(0.5 * (W + W.T))
    except np.linalg.LinAlgError as exc:
        raise InfeasibleFitError(
            "(A, B) is not controllable: Bass's Gramian is singular; check B"
        ) from exc


def kleinman(
    A: np.ndarray,
    B: np.ndarray,
    H_X: np.ndarray,
    H_F: np.ndarray,
    tau: float | None = None,
    K0: np.ndarray | None = None,
    tol: float = 1e-12,
    max_iter: int = 100,
) -> tuple[np.ndarray, np.ndarray]:
    """Discounted LQR by Kleinman's policy iteration.

    From a stabilising :math:`K_0` (default: :func:`stabilising_gain` of
    :math:`A_\\tau`), iterate policy evaluation and improvement

    .. math::

        (A_\\tau - B K_j)^T P_j + P_j (A_\\tau - B K_j) + H_X + K_j^T H_F K_j = 0 ,
        \\qquad K_{j+1} = H_F^{-1} B^T P_j ,

    which converges quadratically to the CARE solution (the LQ case of the
    policy iteration of theory.md sec. 5).

    Returns
    -------
    P, K : ndarray
        As :func:`care`.

    Raises
    ------
    InfeasibleFitError
        If ``K0`` does not stabilise :math:`A_\\tau`, or no convergence in ``max_iter``.
    """
    import scipy.linalg as sla  # not at module level: a fit imports it while the log streams

    A, B, H_X, H_F = _check_problem(A, B, H_X, H_F)
    At = shifted(A, tau)
    K = stabilising_gain(At, B) if K0 is None else check_shape("K0", K0, B.T.shape)
    P_old = None
    for _ in range(max_iter):
        Acl = At - B @ K
        if np.linalg.eigvals(Acl).real.max() >= 0:
            raise InfeasibleFitError(
                "Kleinman iteration needs a stabilising initial gain: A - I/(2 tau) - B K0 has "
                "an eigenvalue with non-negative real part; pass a stabilising K0 or omit it"
            )
        P = sla.solve_continuous_lyapunov(Acl.T, -(H_X + K.T @ H_F @ K))
        P = 0.5 * (P + P.T)
        K = np.linalg.solve(H_F, B.T @ P)
        if P_old is not None and np.linalg.norm(P - P_old) <= tol * max(np.linalg.norm(P), 1e-300):
            return P, K
        P_old = P
    raise InfeasibleFitError(f"Kleinman iteration did not converge in {max_iter} iterations")
