"""Noisy logged states: the instrumental-variable output error and Hausman's test.

When the logged state is a noisy measurement of the state the controller acted on
(:math:`x^m_t = x_t + v_t`), least squares of :math:`F` on :math:`x^m` is biased
towards zero (errors in variables: attenuation by :math:`(S + \\Sigma_v)^{-1} S`),
and more data do not help. The previous sample :math:`z_t = x^m_{t-1}` is correlated
with :math:`x_t` but not with :math:`v_t` or the force noise :math:`e_t` (both white),
so the moment conditions :math:`E[\\tilde z_t (F_t + K x^m_t - k)^T] = 0`,
:math:`\\tilde z = (z, 1)`, hold at the true gain. The generalised method of moments
with weight :math:`(\\sum \\tilde z \\tilde z^T)^{-1}` gives the criterion (centred)

.. math::

    Q(K) = \\lVert S_{zz}^{-1/2} (S_{zF} + S_{zx} K^T) \\rVert_F^2
         = \\lVert L^T (K - K_{iv})^T \\rVert_F^2 ,\\qquad
    L^T = S_{zz}^{-1/2} S_{zx} ,\\; K_{iv}^T = -S_{zx}^{-1} S_{zF} ,

the same form as the least-squares output error of
:class:`~invopt.inverse.objective.AffineObjective` (with forces whitened), so the
whole pipeline applies unchanged (:class:`IVObjective`); its sandwich uses the
per-block moment contributions (the GMM influence function).

**Which one** (:func:`hausman`): the free least-squares and IV gains agree when the
states are measured without noise (or the controller acted on the same measurement,
so the logged state is what it saw: then least squares is consistent and more
efficient). Their difference :math:`d = \\mathrm{vec}(K_{iv} - K_{ls})`, its
covariance by the jackknife over time blocks, gives
:math:`T = d^T \\hat V^{+} d \\sim \\chi^2_{mn}`; the IV fit is used when
:math:`p < 10^{-3}`.

Both need the lagged statistics: blocks of :class:`~invopt.stats.AffineStats` over the
stacked state :math:`(x_t, x_{t-1})` (:func:`invopt.blocks.BlockedStats.from_arrays` with
``lagged=True``, and :func:`invopt.streaming.stream_blocks` by default).
"""

from __future__ import annotations

import numpy as np

from invopt.blocks import BlockedStats
from invopt.inverse.objective import AffineObjective, Evaluation
from invopt.stats import AffineStats

__all__ = ["IVObjective", "hausman", "iv_gain"]

P_SWITCH = 1e-3


def _parts(S: np.ndarray, count: float, n: int, m: int):
    """Centred moments of (x, z, F) from the stacked statistic (order x, z, 1, F)."""
    mean = S[2 * n, :] / count
    x, z, F = slice(0, n), slice(n, 2 * n), slice(2 * n + 1, 2 * n + 1 + m)
    C = S - count * np.outer(mean, mean)
    return C[z, z], C[z, x], C[z, F], C[x, x], C[x, F]


def iv_gain(S: np.ndarray, count: float, n: int, m: int, projector=None) -> np.ndarray:
    """The free IV gain :math:`K_{iv}` (m, n) of a stacked statistic."""
    _, Szx, SzF, _, _ = _parts(S, count, n, m)
    if projector is not None:
        Szx = Szx @ projector.T
    return -np.linalg.lstsq(Szx, SzF, rcond=1e-12)[0].T


def _ls_gain(S: np.ndarray, count: float, n: int, m: int) -> np.ndarray:
    _, _, _, Sxx, SxF = _parts(S, count, n, m)
    return -np.linalg.lstsq(Sxx, SxF, rcond=1e-12)[0].T


def hausman(blocked: BlockedStats, n: int, m: int) -> tuple[float, int, float]:
    """Hausman's statistic of the free least-squares and IV gains, its degrees of
    freedom and p-value (jackknife over the time blocks)."""
    from scipy import special

    Ss = np.array([b.S for b in blocked.blocks])
    cs = np.array([b.count for b in blocked.blocks])
    S, c = Ss.sum(0), float(cs.sum())
    d = (iv_gain(S, c, n, m) - _ls_gain(S, c, n, m)).ravel()
    nb = len(Ss)
    if nb < 8:
        return 0.0, d.size, 1.0
    jack = np.array([(iv_gain(S - Ss[b], c - cs[b], n, m)
                      - _ls_gain(S - Ss[b], c - cs[b], n, m)).ravel() for b in range(nb)])
    dev = jack - jack.mean(0)
    V = (nb - 1) / nb * dev.T @ dev
    lam, U = np.linalg.eigh(0.5 * (V + V.T))
    keep = lam > 1e-12 * max(lam.max(), 1e-300)
    if not keep.any():
        return 0.0, 0, 1.0
    y = U[:, keep].T @ d
    T = float(np.sum(y**2 / lam[keep]))
    dof = int(keep.sum())
    return T, dof, float(special.chdtrc(dof, T))


class IVObjective(AffineObjective):
    """The GMM criterion of the module docstring as an output-error objective.

    Parameters
    ----------
    blocked : BlockedStats
        Blocks of stacked statistics over :math:`(x_t, x_{t-1})` (n = 2 n_x).
    n : int
        State dimension of the model.
    whiten, projector
        As :class:`~invopt.inverse.objective.AffineObjective`.
    """

    def __init__(self, blocked: BlockedStats, n: int, whiten=None, projector=None) -> None:
        m = blocked.blocks[0].m
        self.n, self.m = n, m
        self.Wh = np.eye(m) if whiten is None else np.asarray(whiten, float)
        T = np.eye(2 * n + 1 + m)
        if projector is not None:
            T[:n, :n] = projector
            T[n : 2 * n, n : 2 * n] = projector
        T[2 * n + 1 :, 2 * n + 1 :] = self.Wh
        self.blocks_iv = np.array([T @ b.S @ T.T for b in blocked.blocks])
        self.counts = np.array([b.count for b in blocked.blocks])
        S = self.blocks_iv.sum(0)
        N = float(self.counts.sum())
        self.S_iv = S
        Szz, Szx, SzF, _, _ = _parts(S, N, n, m)
        lam, V = np.linalg.eigh(0.5 * (Szz + Szz.T))
        inv_half = (V / np.sqrt(np.where(lam > 1e-12 * lam.max(), lam, np.inf))) @ V.T
        self.Lc = (inv_half @ Szx).T
        self.K_ls = iv_gain(S, N, n, m)  # whitened (forces already transformed)
        R = inv_half @ (SzF + Szx @ self.K_ls.T)
        self.ssr_ls = float(np.sum(R**2))  # zero when exactly identified
        self.const = self.ssr_ls
        # the plain statistics of (x, 1, F) for intercepts and R^2
        idx = np.r_[0:n, 2 * n : 2 * n + 1 + m]
        self.stats = AffineStats(n, m, S[np.ix_(idx, idx)], N)
        self._inv_half = inv_half

    def _moments(self, K: np.ndarray, k: np.ndarray) -> np.ndarray:
        """Per-block moments :math:`\\sum_b \\tilde z (F' + K' x - k')^T`, (nb, n + 1, m)."""
        n, m = self.n, self.m
        zt = np.r_[n : 2 * n, 2 * n]  # z and the constant
        Sz = self.blocks_iv[:, zt, :]
        C = np.hstack([K, np.zeros((m, n)), -k[:, None], np.eye(m)])  # acts on (x, z, 1, F)
        return Sz @ C.T

    def _G(self, ev: Evaluation) -> np.ndarray:
        """:math:`\\partial m / \\partial` (weights, kappa, intercept): (q, n + 1, m)."""
        n, m = self.n, self.m
        zt = np.r_[n : 2 * n, 2 * n]
        S = self.S_iv
        Szx = S[np.ix_(zt, np.arange(n))]
        dKw = self._derivs(ev)
        Gt = Szx[None] @ np.swapaxes(dKw, 1, 2)  # (q, n+1, m)
        Gk = np.zeros((m, n + 1, m))
        for a in range(m):
            Gk[a, :, a] = -S[zt, 2 * n]
        return np.concatenate([Gt, Gk])

    def _weight(self) -> np.ndarray:
        n = self.n
        zt = np.r_[n : 2 * n, 2 * n]
        return np.linalg.pinv(self.S_iv[np.ix_(zt, zt)])

    def scores(self, ev: Evaluation, extra=None) -> np.ndarray:
        K = self.Wh @ ev.K
        k = self.Wh @ self.intercept(ev.K)
        M = self._moments(K, k)  # (nb, n+1, m)
        G = self._G(ev)
        W = self._weight()
        WG = W[None] @ G  # (q, n+1, m)
        return -np.einsum("qim,bim->bq", WG, M, optimize=True)

    def full_hessian(self, ev: Evaluation, extra=None) -> np.ndarray:
        G = self._G(ev)
        W = self._weight()
        WG = W[None] @ G
        return np.einsum("pim,qim->pq", G, WG, optimize=True)
