"""Output-error refinement: Levenberg-Marquardt on the weights with K(H) from the CARE.

The SDP fits weights to a *regressed* gain; the statistically right criterion
is the output error of the policy the weights imply,

.. math::

    J(\\theta, \\tau) = \\sum_i \\| F_i - \\hat F_i(K(\\theta, \\tau)) \\|^2 ,

with :math:`K(\\theta, \\tau) = H_F^{-1} B^T P` from the discounted CARE. It is
evaluated from sufficient statistics as :math:`J = J_0 + \\|r(\\theta)\\|^2`,
:math:`r` linear in the gain. Its derivatives come from the CARE's: for a weight
:math:`\\theta_j`,

.. math::

    A_{cl}^T \\partial_j P + \\partial_j P A_{cl} + T^T E^X_j T + K^T E^F_j K = 0 ,
    \\qquad \\partial_j K = H_F^{-1} (B^T \\partial_j P - E^F_j K) ,

(the Lyapunov solutions of :func:`invopt.inverse.sdp.lyapunov_terms`) and for
:math:`\\kappa = 1/\\tau`:
:math:`A_{cl}^T \\partial_\\kappa P + \\partial_\\kappa P A_{cl} - P = 0`.
Diagonal weights and tau are optimised in logarithms (positivity).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from invopt.errors import InfeasibleFitError, ShapeError
from invopt.inverse.sdp import model_basis
from invopt.lqr import care, lyap_batch
from invopt.models import LinearModel, SRBModel
from invopt.rewards import RewardStructure
from invopt.stats import AffineStats, SRBStats

__all__ = ["AffineResidual", "GainMap", "SRBResidual", "levenberg_marquardt"]


class GainMap:
    """:math:`(\\theta, \\tau) \\mapsto (P, K)` and its Jacobian, for a linear model.

    ``p_rows``: the rows of :math:`\\partial P` the caller needs (the SRB objective: the
    momentum rows; None: all); the others are left zero. The derivatives come from one
    eigendecomposition of the closed loop and the sparse basis
    (:mod:`invopt.inverse.gain_derivs`)."""

    def __init__(self, model: LinearModel, structure: RewardStructure, p_rows=None) -> None:
        from invopt.inverse.gain_derivs import SparseBasis

        self.model, self.structure = model, structure
        self.p_rows = np.arange(model.n) if p_rows is None else np.arange(model.n)[p_rows]
        self._sx = SparseBasis(structure.state_basis)
        self._sf = SparseBasis(structure.force_basis)

    def matrices(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:math:`H_X` (model coordinates) and :math:`H_F`."""
        T = self.model.T
        return T.T @ self.structure.H_X(theta) @ T, self.structure.H_F(theta)

    def gain(self, theta: np.ndarray, tau: float | None):
        """P, K and the derivatives dK/dtheta (p, m, n), dK/dkappa (m, n), dP/dtheta
        (p, n, n: the rows ``p_rows``), dP/dkappa."""
        H_X, H_F = self.matrices(theta)
        P, K, _, _ = self._riccati(H_X, H_F, tau, theta)
        return (P, K, *self.derivatives(theta, tau, P, K, H_F))

    def derivatives(self, theta: np.ndarray, tau: float | None, P: np.ndarray,
                    K: np.ndarray, H_F: np.ndarray | None = None):
        """dK/dtheta, dK/dkappa, dP/dtheta (the rows ``p_rows``), dP/dkappa at the CARE
        solution ``(P, K)`` of ``theta``, from one eigendecomposition of its closed loop."""
        from invopt.inverse.gain_derivs import basis_rows
        from invopt.lqr import eig_lyap_parts

        if H_F is None:
            H_F = self.structure.H_F(theta)
        B = self.model.B
        lam, V = np.linalg.eig(self._At(tau) - B @ K)
        rows = self.p_rows
        L = np.vstack([B.T, np.eye(len(P))[rows]])
        n, m = len(P), B.shape[1]
        parts = eig_lyap_parts(lam, V)
        X = None
        if parts is not None:
            denom, Vinv = parts
            W, G = L @ Vinv.T, 1.0 / denom
            X = np.concatenate([
                basis_rows(W, G, Vinv, self._sx, self.model.T @ V),
                basis_rows(W, G, Vinv, self._sf, K @ V),
                ((W @ ((V.T @ (-P) @ V) * G)) @ Vinv).real[None]])
        if X is None:  # ill-conditioned eigenvectors: the dense Schur-based solves
            EX, EF = model_basis(self.model, self.structure)
            C = np.concatenate([EX, K.T @ EF @ K, -P[None]])
            Xf = lyap_batch(self._At(tau) - B @ K, C)
            X = np.concatenate([B.T @ Xf, Xf[:, rows]], axis=1)
        BdP, Prow = X[:, :m], X[:, m:]
        dP = np.zeros((len(X), n, n))
        dP[:, rows] = Prow
        pX = len(self.structure.state_terms)
        BdP[pX:-1] -= self.structure.force_basis @ K
        dKall = np.linalg.inv(H_F) @ BdP  # numpy's solve with k right-hand sides: 10x slower
        self._last = (np.array(theta, float), 0.0 if tau is None else 1.0 / tau, K,
                      dKall[:-1], dKall[-1])
        return dKall[:-1], dKall[-1], dP[:-1], dP[-1]

    def _At(self, tau: float | None) -> np.ndarray:
        A = self.model.A
        return A if tau is None else A - np.eye(len(A)) / (2.0 * tau)

    def _riccati(self, H_X: np.ndarray, H_F: np.ndarray, tau: float | None,
                 theta: np.ndarray | None = None):
        """The discounted CARE, by chord-Newton iterations
        (:func:`invopt.inverse.warm_care.chord_newton`) from the first-order prediction of
        the gain at ``theta`` (from the last evaluation with derivatives), else from the
        last gain (successive calls of a fit are close: one or two eigendecompositions
        instead of a Schur decomposition); the Schur method when neither start
        stabilises or the iteration does not converge. Returns ``P, K, None, None`` (the
        closed loop of the solution is factorised by :meth:`derivatives`)."""
        from invopt.inverse.warm_care import chord_newton

        B = self.model.B
        At = self._At(tau)
        warm = getattr(self, "_warm", None)
        starts = []
        pred = self._predict(theta, tau)
        if pred is not None:
            starts.append(pred)
        if warm is not None and warm.shape == B.T.shape and (pred is None or warm is not
                                                              self._last[2]):
            starts.append(warm)
        if not (np.all(np.isfinite(H_X)) and np.all(np.isfinite(H_F))):
            starts = []  # overflowed trial weights: the Schur method names the problem
        for K0 in starts:
            out = chord_newton(At, B, H_X, H_F, K0)
            if out.P is not None:
                self._warm = out.K
                return out.P, out.K, None, None
            if out.started:  # it stabilised but did not converge: the other is no closer
                break
        P, K = care(self.model.A, B, H_X, H_F, tau)
        self._warm = K
        return P, K, None, None

    def _predict(self, theta: np.ndarray | None, tau: float | None) -> np.ndarray | None:
        """:math:`K_1 + \\sum_j \\partial_j K \\Delta\\theta_j + \\partial_\\kappa K
        \\Delta\\kappa` from the last evaluation with derivatives (in a fit: the point the
        trial step starts from, whatever trial points were evaluated since); else None."""
        last = getattr(self, "_last", None)
        if theta is None or last is None:
            return None
        theta1, kappa1, K1, dK, dKk = last
        kappa = 0.0 if tau is None else 1.0 / tau
        K = K1 + np.tensordot(theta - theta1, dK, axes=1) + (kappa - kappa1) * dKk
        return K if np.all(np.isfinite(K)) else None


class AffineResidual:
    """:math:`r = \\mathrm{vec}(L_c^T (K - K_{ls})^T)` with :math:`L_c L_c^T` the centred
    state scatter, so :math:`J(K) = J_{ls} + \\|r\\|^2` (the intercept profiled out).

    With an excited subspace ``sub`` (:func:`invopt.excitation.excited_subspace`) the
    criterion is the output error on the projected states :math:`\\Pi x = W z`,
    :math:`z = V^T x`: :math:`r = \\mathrm{vec}(L_z^T (K W - K_z)^T)`,
    :math:`L_z L_z^T` the centred scatter of :math:`z` and :math:`K_z` the
    least-squares gain on :math:`z` (:meth:`AffineStats.regress_subspace`, stored as
    ``K_ls`` :math:`= K_z V^T`). It depends on :math:`K` only through :math:`K W`:
    the gain along unexcited directions is left free.
    """

    def __init__(self, stats: AffineStats, sub=None) -> None:
        Sxx, _ = stats.centred()
        if sub is None:
            self.K_ls, _, self.ssr_ls = stats.regress()
            self.Wb = np.eye(stats.n)
        else:
            self.K_ls, _, self.ssr_ls = stats.regress_subspace(sub)
            self.Wb = sub.W
            Sxx = sub.V.T @ Sxx @ sub.V
        lam, V = np.linalg.eigh(0.5 * (Sxx + Sxx.T))
        self.Lc = V * np.sqrt(np.clip(lam, 0, None))

    def __call__(self, K, dK, extra):
        r = (self.Lc.T @ ((K - self.K_ls) @ self.Wb).T).ravel()
        dKW = np.asarray(dK) @ self.Wb
        J = np.einsum("ai,kja->kij", self.Lc, dKW, optimize=True).reshape(len(dKW), -1).T
        return r, J, np.zeros((len(r), 0))

    def initial_extra(self) -> np.ndarray:
        return np.zeros(0)


class SRBResidual:
    """Output error of the SRB Q-gradient policy :math:`F_f = D B_f^T [-G, g] z` with
    :math:`G` the momentum rows of :math:`P`, :math:`D = H_3^{-1}` the shared per-foot
    force weight, from :class:`~invopt.stats.SRBStats`: with :math:`R = L_R L_R^T`,
    :math:`Y_{:,b} = L_R^T (I \\otimes J_b)^T \\mathrm{vec} M` and
    :math:`\\Omega_{:,a} = L_R^+ w_a`,
    :math:`J = \\|Y D^T - \\Omega\\|_F^2 + \\sum F^2 - \\|\\Omega\\|^2`.
    """

    def __init__(self, stats: SRBStats, g0: np.ndarray) -> None:
        R = stats.R()
        lam, V = np.linalg.eigh(0.5 * (R + R.T))
        keep = lam > 1e-12 * lam.max()
        self.LR = V[:, keep] * np.sqrt(lam[keep])
        pinv = (V[:, keep] / np.sqrt(lam[keep])).T
        k = stats.n + 1
        J = SRBModel.J_axes()
        self.IJ = np.array([np.kron(np.eye(k), J[b]) for b in range(3)])  # (3, 6k, 4k)
        W = stats.W.reshape(4 * k, 3)
        self.Omega = pinv @ W
        self.const = float(stats.FF.sum() - np.sum(self.Omega**2))
        self.k, self.g0 = k, np.asarray(g0, dtype=float)
        # Phi_b = L_R^T (I x J_b)^T, (3, rank, 6k): Y(m)[:, b] = Phi_b m
        self.Phi = np.einsum("ri,bji->brj", self.LR.T, self.IJ, optimize=True)

    def Y(self, m: np.ndarray) -> np.ndarray:
        """:math:`Y` (rank, 3) of ``m`` (6k,), or (p, rank, 3) of a stack ``m`` (p, 6k)."""
        if m.ndim == 1:
            return (self.Phi @ m).T
        return np.einsum("brj,pj->prb", self.Phi, m, optimize=True)

    def ssr_axes(self, stats: SRBStats, G: np.ndarray, g: np.ndarray, D: np.ndarray) -> np.ndarray:
        """Residual sum of squares per force axis (x, y, z)."""
        m = np.concatenate([(-G).ravel(order="F"), g])
        r = self.Y(m) @ D.T - self.Omega
        return np.sum(r**2, 0) + stats.FF.sum(0) - np.sum(self.Omega**2, 0)

    def ssr(self, G: np.ndarray, g: np.ndarray, D: np.ndarray) -> float:
        m = np.concatenate([(-G).ravel(order="F"), g])
        return float(np.sum((self.Y(m) @ D.T - self.Omega) ** 2) + self.const)

    def __call__(self, G, dG, g, D, dD):
        m = np.concatenate([(-G).ravel(order="F"), g])
        Y = self.Y(m)
        r = (Y @ D.T - self.Omega).ravel()
        dG = np.asarray(dG)
        dm = np.zeros((len(dG), len(m)))
        dm[:, : -6] = -np.swapaxes(dG, 1, 2).reshape(len(dG), -1)  # column-major vec
        dY = self.Y(dm) @ D.T + np.einsum("rb,pab->pra", Y, np.asarray(dD), optimize=True)
        ext = np.zeros((6, len(m)))
        ext[:, -6:] = np.eye(6)
        extra = self.Y(ext) @ D.T
        return r, dY.reshape(len(dG), -1).T, extra.reshape(6, -1).T

    def initial_extra(self) -> np.ndarray:
        return self.g0.copy()


def levenberg_marquardt(
    fun: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    x0: np.ndarray,
    max_iter: int = 100,
    tol: float = 1e-12,
) -> tuple[np.ndarray, float]:
    """Minimise :math:`\\|r(x)\\|^2` by Levenberg-Marquardt (Marquardt's diagonal scaling).

    ``fun`` returns the residual and the Jacobian, or raises
    :class:`InfeasibleFitError` where the model is undefined (the step is then
    rejected). Returns the minimiser and :math:`\\|r\\|^2`.
    """
    x = np.asarray(x0, dtype=float)
    r, J = fun(x)
    cost, lam = float(r @ r), 1e-3
    for _ in range(max_iter):
        g = J.T @ r
        H = J.T @ J
        d = np.maximum(np.diag(H), 1e-12 * max(np.diag(H).max(), 1e-300))
        improved = False
        for _ in range(30):
            try:
                step = np.linalg.solve(H + lam * np.diag(d), -g)
                if not np.all(np.isfinite(step)):
                    raise np.linalg.LinAlgError("non-finite step")
                r_new, J_new = fun(x + step)
                if not (np.all(np.isfinite(r_new)) and np.all(np.isfinite(J_new))):
                    raise np.linalg.LinAlgError("non-finite residual")
            except (InfeasibleFitError, ShapeError, np.linalg.LinAlgError, FloatingPointError):
                lam *= 10.0
                continue
            c_new = float(r_new @ r_new)
            if c_new < cost:
                improved = True
                rel = (cost - c_new) / max(cost, 1e-300)
                x, r, J, cost = x + step, r_new, J_new, c_new
                lam = max(lam / 5.0, 1e-12)
                break
            lam *= 10.0
        if not improved or rel < tol or cost == 0.0:
            break
    return x, cost
