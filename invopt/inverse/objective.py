"""Output-error objectives of the inverse LQR: residuals, Jacobians, per-block scores.

Each objective is the whitened residual sum of squares of the forces a reward
implies, as a function of the weights :math:`\\theta`, the discount rate
:math:`\\kappa = 1/\\tau` (:math:`\\kappa = 0`: undiscounted) and nuisance parameters,

.. math::

    S(\\theta, \\kappa) = \\sum_i \\lVert W^{1/2} (F_i - \\hat F_i(\\theta, \\kappa)) \\rVert^2 ,

with :math:`W^{-1}` the force-noise covariance estimated from the residuals of the
unconstrained regression (so :math:`S` is on the scale of :math:`\\chi^2`). The
policy's gain comes from the discounted CARE (:class:`GainFamily`); its derivatives
from the Lyapunov equations of :mod:`invopt.inverse.refine`.

* :class:`AffineObjective`: constant-B models (joint space, any linear system),
  :math:`\\hat F = -K x + k`, the intercept profiled out by centring.
* :class:`SRBObjective`: the single-rigid-body Q-gradient policy
  :math:`\\hat F_f = H_3^{-1} B_f^T (g - G e)`, nuisance :math:`g`
  (:class:`~invopt.inverse.refine.SRBResidual` with per-axis whitening).
* :class:`GainObjective`: a known gain, :math:`\\lVert K(\\theta, \\kappa) - K\\rVert_F^2`.

Every objective gives ``residual(ev, extra)`` (the compressed residual and its Jacobian; its
squared norm plus ``const`` is :math:`S`), and data objectives give ``scores``: per
time block :math:`g_b = -\\tfrac12 \\partial S_b / \\partial(\\theta, \\kappa, \\text{nuisance})`,
with the Gauss-Newton Hessian over the same parameters (``full_hessian``), for the
sandwich factors of :mod:`invopt.inverse.confidence`.
"""

from __future__ import annotations

import numpy as np

from invopt.blocks import BlockedStats
from invopt.inverse.refine import GainMap, SRBResidual
from invopt.models import LinearModel
from invopt.rewards import RewardStructure
from invopt.stats import AffineStats

__all__ = [
    "AffineObjective", "Evaluation", "GainFamily", "GainObjective", "SRBObjective", "whitening",
]


class Evaluation:
    """The gain family at one :math:`(\\theta, \\kappa)`: ``P``, ``K`` and their
    derivatives ``dK`` (p, m, n), ``dK_kappa`` (m, n), ``dP`` (p, n, n), ``dP_kappa``.

    The derivatives are given, or computed on first access by ``derive`` (a callable
    returning the four): a fit's rejected trial steps need the output error only."""

    __slots__ = ("K", "P", "_d", "_derive", "kappa", "structure", "theta")

    def __init__(self, theta: np.ndarray, kappa: float, P: np.ndarray, K: np.ndarray,
                 dK=None, dK_kappa=None, dP=None, dP_kappa=None,
                 structure: RewardStructure | None = None, derive=None) -> None:
        self.theta, self.kappa, self.P, self.K = theta, kappa, P, K
        self.structure, self._derive = structure, derive
        self._d = None if derive is not None else (dK, dK_kappa, dP, dP_kappa)

    def _derivs(self) -> tuple:
        if self._d is None:
            self._d = self._derive()
            self._derive = None
        return self._d

    @property
    def dK(self) -> np.ndarray:
        return self._derivs()[0]

    @property
    def dK_kappa(self) -> np.ndarray:
        return self._derivs()[1]

    @property
    def dP(self) -> np.ndarray:
        return self._derivs()[2]

    @property
    def dP_kappa(self) -> np.ndarray:
        return self._derivs()[3]


class GainFamily:
    """:math:`(\\theta, \\kappa) \\mapsto (P, K)` of the discounted CARE and derivatives."""

    def __init__(self, model: LinearModel, structure: RewardStructure, p_rows=None) -> None:
        self.model, self.structure = model, structure
        self._map = GainMap(model, structure, p_rows)

    def value(self, theta: np.ndarray, kappa: float) -> tuple[np.ndarray, np.ndarray]:
        """``P`` and ``K`` only (no derivatives)."""
        H_X, H_F = self._map.matrices(np.asarray(theta, float))
        P, K, _, _ = self._map._riccati(H_X, H_F, None if kappa <= 0 else 1.0 / kappa,
                                         np.asarray(theta, float))
        return P, K

    def __call__(self, theta: np.ndarray, kappa: float, lazy: bool = False) -> Evaluation:
        """The evaluation at :math:`(\\theta, \\kappa)`; ``lazy``: its derivatives
        computed when first read."""
        theta = np.asarray(theta, float)
        tau = None if kappa <= 0 else 1.0 / kappa
        if lazy:
            P, K = self.value(theta, kappa)
            return Evaluation(theta, float(kappa), P, K, structure=self.structure,
                              derive=lambda: self._map.derivatives(theta, tau, P, K))
        P, K, dK, dKk, dP, dPk = self._map.gain(theta, tau)
        return Evaluation(theta, float(kappa), P, K, dK, dKk, dP, dPk, self.structure)


def _sqrt_psd(M: np.ndarray) -> np.ndarray:
    lam, V = np.linalg.eigh(0.5 * (M + M.T))
    return V * np.sqrt(np.clip(lam, 0.0, None))


class AffineObjective:
    """Whitened output error of :math:`F = -K x + k` on blocks of
    :class:`~invopt.stats.AffineStats`.

    Parameters
    ----------
    blocked : BlockedStats
        Per-block statistics of :math:`(x, 1, F)`.
    whiten : ndarray (m, m), optional
        :math:`W^{1/2}` (forces are replaced by :math:`W^{1/2} F`); default identity.
    projector : ndarray (n, n), optional
        :math:`\\Pi = W_e V_e^T` onto the excited state directions (states replaced by
        :math:`\\Pi x`): a subspace fit, which depends on :math:`K` only through
        :math:`K \\Pi`.
    """

    p_rows = slice(0, 0)  # the fit needs dK only

    def __init__(self, blocked: BlockedStats, whiten: np.ndarray | None = None,
                 projector: np.ndarray | None = None) -> None:
        first = blocked.blocks[0]
        n, m = first.n, first.m
        T = np.eye(n + 1 + m)
        if projector is not None:
            T[:n, :n] = projector
        if whiten is not None:
            T[n + 1 :, n + 1 :] = whiten
        self.Wh = np.eye(m) if whiten is None else np.asarray(whiten, float)
        self.blocks = np.array([T @ b.S @ T.T for b in blocked.blocks])
        self.counts = np.array([b.count for b in blocked.blocks])
        self.stats = AffineStats(n, m, self.blocks.sum(0), float(self.counts.sum()))
        self.n, self.m = n, m
        Sxx, SxF = self.stats.centred()
        Sxx = 0.5 * (Sxx + Sxx.T)
        self.Lc = _sqrt_psd(Sxx)
        # least-squares gain (min-norm along unexcited directions): K_ls Sxx = -SxF^T
        self.K_ls = -np.linalg.lstsq(Sxx, SxF, rcond=1e-12)[0].T
        mF = self.stats.S[n, n + 1 :] / self.stats.count
        SFF = self.stats.S[n + 1 :, n + 1 :] - self.stats.count * np.outer(mF, mF)
        self.ssr_ls = max(float(np.trace(SFF) + np.sum(self.K_ls.T * SxF)), 0.0)
        self.const = self.ssr_ls

    def residual(self, ev: Evaluation, extra=None):
        """Compressed residual :math:`\\mathrm{vec}(L_c^T (W^{1/2} K - K_{ls})^T)` and its
        Jacobian (columns: the weights, then :math:`\\kappa`)."""
        K = self.Wh @ ev.K
        r = (self.Lc.T @ (K - self.K_ls).T).ravel()
        dKw = self._derivs(ev)
        J = (self.Lc.T @ np.swapaxes(dKw, 1, 2)).reshape(len(dKw), -1).T
        return r, J, np.zeros((len(r), 0))

    def vector(self, ev: Evaluation, extra=None) -> np.ndarray:
        """The compressed residual alone (no derivatives)."""
        return (self.Lc.T @ (self.Wh @ ev.K - self.K_ls).T).ravel()

    def value(self, P, K, theta, extra=None, structure=None) -> float:
        """:math:`\\lVert r \\rVert^2` of the compressed residual at a gain."""
        r = self.Lc.T @ (self.Wh @ K - self.K_ls).T
        return float(np.sum(r**2))

    def ssr(self, K: np.ndarray) -> float:
        """Whitened output error of a gain (intercept at its best)."""
        r = self.Lc.T @ (self.Wh @ K - self.K_ls).T
        return self.ssr_ls + float(np.sum(r**2))

    def intercept(self, K: np.ndarray) -> np.ndarray:
        """The best intercept :math:`k` of a gain, in force units (not whitened)."""
        n, S, N = self.n, self.stats.S, self.stats.count
        kw = S[n, n + 1 :] / N + (self.Wh @ K) @ (S[:n, n] / N)
        return np.linalg.solve(self.Wh, kw)

    def _derivs(self, ev: Evaluation) -> np.ndarray:
        return self.Wh @ np.concatenate([ev.dK, ev.dK_kappa[None]])

    def scores(self, ev: Evaluation, extra=None) -> np.ndarray:
        """(n_blocks, p + 1 + m): per-block scores over the weights, :math:`\\kappa` and
        the (whitened) intercept."""
        n = self.n
        K = self.Wh @ ev.K
        k = self.Wh @ self.intercept(ev.K)
        C = np.hstack([K, -k[:, None], np.eye(self.m)])
        R = np.einsum("ad,bde->bae", C, self.blocks, optimize=True)  # (nb, m, d)
        dKw = self._derivs(ev)
        g = -np.einsum("kaj,baj->bk", dKw, R[:, :, :n], optimize=True)
        return np.hstack([g, R[:, :, n]])

    def full_hessian(self, ev: Evaluation, extra=None) -> np.ndarray:
        """Gauss-Newton Hessian over (weights, kappa, intercept), uncentred."""
        n, S = self.n, self.stats.S
        dKw = self._derivs(ev)
        Sxx, Sx, N = S[:n, :n], S[:n, n], self.stats.count
        q = len(dKw)
        H = np.zeros((q + self.m, q + self.m))
        H[:q, :q] = np.einsum("kaj,ji,lai->kl", dKw, Sxx, dKw, optimize=True)
        H[:q, q:] = -(dKw @ Sx)
        H[q:, :q] = H[:q, q:].T
        H[q:, q:] = N * np.eye(self.m)
        return H

    def n_residuals(self) -> float:
        return self.stats.count * self.m


class SRBObjective:
    """Whitened output error of the SRB Q-gradient policy (per-axis weights ``w``).

    The residual of :class:`~invopt.inverse.refine.SRBResidual` with
    :math:`D \\to \\mathrm{diag}(w) D` and :math:`\\Omega \\to \\Omega\\,\\mathrm{diag}(w)`;
    nuisance: the affine term :math:`g` (6).
    """

    p_rows = slice(6, 12)  # the momentum rows of dP (the Q-gradient's G)

    def __init__(self, blocked: BlockedStats, w: np.ndarray, g0: np.ndarray,
                 structure: RewardStructure) -> None:
        self.structure = structure
        self.blocked = blocked
        self.stats = blocked.total()
        self.w = np.asarray(w, float)
        self.res = SRBResidual(self.stats, g0)
        Omega = self.res.Omega
        self.Omega_w = Omega * self.w[None, :]
        ff = self.stats.FF.sum(0)
        self.const = float(np.sum(self.w**2 * (ff - np.sum(Omega**2, 0))))
        self.k = self.stats.n + 1

    def _D(self, theta: np.ndarray, structure: RewardStructure | None = None):
        structure = structure or self.structure
        H3 = structure.H_F(theta)[:3, :3]
        D = np.linalg.inv(H3)
        pX = len(structure.state_terms)
        dD = [np.zeros((3, 3))] * pX + [-D @ E[:3, :3] @ D for E in structure.force_basis]
        return D, np.array(dD)

    def residual(self, ev: Evaluation, extra: np.ndarray):
        """Compressed residual and Jacobians (weights then kappa; nuisance ``g``)."""
        D, dD = self._D(ev.theta, ev.structure)
        Wd = np.diag(self.w)
        res = self.res
        m = np.concatenate([(-ev.P[6:]).ravel(order="F"), extra])
        Y = res.Y(m)
        r = (Y @ (Wd @ D).T - self.Omega_w).ravel()
        dG = np.concatenate([ev.dP[:, 6:], ev.dP_kappa[None, 6:]])
        dm = np.zeros((len(dG), len(m)))
        dm[:, :-6] = -np.swapaxes(dG, 1, 2).reshape(len(dG), -1)
        dDw = np.concatenate([dD, np.zeros((1, 3, 3))])
        dY = res.Y(dm) @ (Wd @ D).T + np.einsum("rb,pab->pra", Y, Wd @ dDw, optimize=True)
        ext = np.zeros((6, len(m)))
        ext[:, -6:] = np.eye(6)
        Jx = (res.Y(ext) @ (Wd @ D).T).reshape(6, -1).T
        return r, dY.reshape(len(dG), -1).T, Jx

    def vector(self, ev: Evaluation, extra: np.ndarray) -> np.ndarray:
        """The compressed residual alone (no derivatives)."""
        D, _ = self._D(ev.theta, ev.structure)
        m = np.concatenate([(-ev.P[6:]).ravel(order="F"), extra])
        return (self.res.Y(m) @ (np.diag(self.w) @ D).T - self.Omega_w).ravel()

    def value(self, P, K, theta, extra, structure=None) -> float:
        """:math:`\\lVert r \\rVert^2` of the compressed residual."""
        D, _ = self._D(theta, structure)
        m = np.concatenate([(-P[6:]).ravel(order="F"), extra])
        r = self.res.Y(m) @ (np.diag(self.w) @ D).T - self.Omega_w
        return float(np.sum(r**2))

    def scores(self, ev: Evaluation, extra: np.ndarray) -> np.ndarray:
        """(n_blocks, p + 1 + 6) per-block scores (module docstring of
        :mod:`invopt.inverse.objective`): with :math:`\\phi_{ifc} = (I \\otimes J_c)(z_i
        \\otimes \\rho_{if})`, :math:`g_m = \\sum_a w_a^2 \\sum_c D_{ac} (X_{ca} - \\sum_d
        D_{ad} G_{cd} m)` and :math:`g_{D_{ac}} = w_a^2 (X_{ca}^T m - \\sum_d D_{ad}
        m^T G_{cd} m)`, chained to the weights."""
        D, dD = self._D(ev.theta, ev.structure)
        m = np.concatenate([(-ev.P[6:]).ravel(order="F"), extra])
        IJ = self.res.IJ  # (3, 6k, 4k)
        dG = np.concatenate([ev.dP[:, 6:], ev.dP_kappa[None, 6:]])
        dm = np.zeros((len(dG), len(m)))
        dm[:, :-6] = -np.swapaxes(dG, 1, 2).reshape(len(dG), -1)
        dDall = np.concatenate([dD, np.zeros((1, 3, 3))])
        w2 = self.w**2
        IJm = np.einsum("cij,i->cj", IJ, m)  # (3, 4k): (I x J_d)^T m
        out = []
        for blk in self.blocked.blocks:
            R = blk.R()
            Wb = blk.W.reshape(4 * self.k, 3)
            X = np.einsum("cij,ja->cai", IJ, Wb, optimize=True)  # (3 c, 3 a, 6k)
            GRm = np.einsum("cij,jl,dl->cdi", IJ, R, IJm, optimize=True)  # G_cd m (3,3,6k)
            pred = np.einsum("ad,cdi->aci", D, GRm, optimize=True)  # sum_d D_ad G_cd m
            resid = X.transpose(1, 0, 2) - pred  # (a, c, 6k)
            g_m = np.einsum("a,ac,aci->i", w2, D, resid, optimize=True)
            g_D = w2[:, None] * np.einsum("aci,i->ac", resid, m)
            g_theta = dm @ g_m + np.einsum("pac,ac->p", dDall, g_D)
            out.append(np.concatenate([g_theta, g_m[-6:]]))
        return np.array(out)

    def full_hessian(self, ev: Evaluation, extra: np.ndarray):
        """Gauss-Newton Hessian over (weights, kappa, g)."""
        _, J, Jx = self.residual(ev, extra)
        Jf = np.hstack([J, Jx])
        return Jf.T @ Jf

    def ssr(self, ev: Evaluation, extra: np.ndarray) -> float:
        r = self.residual(ev, extra)[0]
        return float(r @ r) + self.const

    def n_residuals(self) -> float:
        return float(self.stats.n_stance.sum() * 3)


class GainObjective:
    """A known gain: :math:`r = \\mathrm{vec}(K(\\theta, \\kappa) - K) / s`, ``s`` the gain's
    RMS entry (no data, no blocks)."""

    p_rows = slice(0, 0)

    def __init__(self, K: np.ndarray) -> None:
        self.K = np.asarray(K, float)
        self.s = max(float(np.sqrt(np.mean(self.K**2))), 1e-300)
        self.const = 0.0

    def residual(self, ev: Evaluation, extra=None):
        r = ((ev.K - self.K) / self.s).ravel()
        dK = np.concatenate([ev.dK, ev.dK_kappa[None]])
        J = (dK / self.s).reshape(len(dK), -1).T
        return r, J, np.zeros((len(r), 0))

    def vector(self, ev: Evaluation, extra=None) -> np.ndarray:
        return ((ev.K - self.K) / self.s).ravel()

    def value(self, P, K, theta, extra=None, structure=None) -> float:
        return self.ssr_of(K)

    def ssr_of(self, K: np.ndarray) -> float:
        return float(np.sum(((K - self.K) / self.s) ** 2))

    def n_residuals(self) -> float:
        return float(self.K.size)


NOISE_FLOOR = 1e-12


def whitening(cov: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """:math:`W^{1/2} = \\mathrm{diag}(1/s) / \\bar\\sigma`: each force channel in units of
    its own spread ``scale`` (unit-free, so channels in N and N m weigh alike), and the
    whole by the mean relative residual variance of the free regression,
    :math:`\\bar\\sigma^2 = \\mathrm{mean}_k(\\Sigma_{kk} / s_k^2)`, so the output error is on
    a :math:`\\chi^2` scale.

    Not the full noise covariance (generalised least squares): that weighting is the
    free regression's, and when the class does not fit (a stand, an MPC) it makes the
    fit chase the channels that regression fits best, whatever its misfit elsewhere.
    Unequal or correlated channel noise is accounted for by the sandwich factors of
    :mod:`invopt.inverse.confidence` instead."""
    cov = 0.5 * (np.asarray(cov, float) + np.asarray(cov, float).T)
    s2 = np.asarray(scale, float) ** 2
    s2 = np.maximum(s2, 1e-12 * max(float(s2.max(initial=0.0)), 1e-300))  # constant channels
    rel = np.clip(np.diag(cov), 0.0, None) / s2
    sigma2 = max(float(rel.mean()), NOISE_FLOOR)
    return np.diag(1.0 / np.sqrt(s2 * sigma2))
