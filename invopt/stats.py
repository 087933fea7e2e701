"""Streaming sufficient statistics for the policy regressions of :mod:`invopt.inverse`.

Both statistics are sums over samples, so they are accumulated chunk by chunk
from Parquet (memory independent of the log length) and statistics of several
logs (or machines) add with ``+``.

**Affine policy, constant B** (joint space, linear systems). With
:math:`w_i = (x_i, 1, F_i)` the statistic is :math:`S = \\sum_i w_i w_i^T`; the
least-squares policy :math:`F = -K x + k` and its residual follow from
:math:`S` alone (theory.md sec. 4).

**Q-gradient policy, configuration-dependent B** (single rigid body). The
policy :math:`F_i = H_F^{-1} B_i^T (g - G e_i)` on stance feet, with
:math:`M = [-G, g]` (6, n+1), :math:`z_i = (e_i, 1)` and per-axis force weights
:math:`H_F = I \\otimes \\mathrm{diag}(h)`, predicts the component (foot f, axis a)

.. math::

    \\hat F_{ifa} = h_a^{-1} b_{ifa}^T M z_i = h_a^{-1} (z_i \\otimes b_{ifa})^T \\mathrm{vec} M ,
    \\qquad b_{ifa} = J_a \\rho_{if}, \\; \\rho_{if} = c_{if} (r_{if}, 1) .

The normal equations, for any :math:`h`, are
:math:`\\sum_a h_a^{-2} S_a \\mathrm{vec} M = \\sum_a h_a^{-1} q_a` with
:math:`S_a = (I \\otimes J_a) R (I \\otimes J_a)^T`, :math:`q_a = (I \\otimes J_a) w_a`,
where the only sums over samples are

.. math::

    R = \\sum_i z_i z_i^T \\otimes \\sum_f \\rho_{if}\\rho_{if}^T , \\qquad
    w_a = \\sum_i z_i \\otimes \\sum_f \\rho_{if} F_{ifa} ,

of size :math:`(4(n+1))^2` (stored by their unique entries), plus the force
sums for the residual and :math:`R^2`.

Streaming from files: :mod:`invopt.streaming`; excitation of a log (which states
its ``zz`` moves): :mod:`invopt.excitation`.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from invopt.errors import InfeasibleFitError, ShapeError
from invopt.models import SRBModel

if TYPE_CHECKING:  # pandas loads on first use: the fit path streams Arrow batches
    import pandas as pd

    from invopt.excitation import ExcitedSubspace

__all__ = ["AffineStats", "SRBStats"]


@dataclasses.dataclass(eq=False)
class AffineStats:
    """:math:`S = \\sum_i w_i w_i^T`, :math:`w_i = (x_i, 1, F_i)`.

    Attributes
    ----------
    n, m : int
        State and force dimensions.
    S : ndarray (n + 1 + m, n + 1 + m)
    count : float
        Number of samples.
    """

    n: int
    m: int
    S: np.ndarray
    count: float = 0.0

    @classmethod
    def zeros(cls, n: int, m: int) -> AffineStats:
        """Empty statistics."""
        return cls(n, m, np.zeros((n + 1 + m, n + 1 + m)))

    @classmethod
    def from_arrays(cls, x: np.ndarray, F: np.ndarray) -> AffineStats:
        """Statistics of states ``x`` (N, n) and forces ``F`` (N, m)."""
        x, F = np.atleast_2d(x), np.atleast_2d(F)
        if x.shape[0] != F.shape[0]:
            raise ShapeError(f"expected {x.shape[0]} force rows to match x, found {F.shape} for F")
        return cls.zeros(x.shape[1], F.shape[1]).update(x, F)

    def update(self, x: np.ndarray, F: np.ndarray) -> AffineStats:
        """Add a batch in place; return ``self``."""
        if x.shape[1:] != (self.n,) or F.shape != (x.shape[0], self.m):
            raise ShapeError(
                f"expected ({x.shape[0]}, {self.n}) and ({x.shape[0]}, {self.m}), found "
                f"{x.shape} and {F.shape} for the state and force batch"
            )
        w = np.hstack([x, np.ones((x.shape[0], 1)), F])
        self.S += w.T @ w
        self.count += x.shape[0]
        return self

    def __add__(self, other: AffineStats) -> AffineStats:
        if (self.n, self.m) != (other.n, other.m):
            raise ShapeError(
                f"expected statistics of (n, m) = {(self.n, self.m)}, found {(other.n, other.m)}"
            )
        return AffineStats(self.n, self.m, self.S + other.S, self.count + other.count)

    @property
    def zz(self) -> np.ndarray:
        """:math:`\\sum z z^T`, :math:`z = (x, 1)`."""
        return self.S[: self.n + 1, : self.n + 1]

    def regress(self) -> tuple[np.ndarray, np.ndarray, float]:
        """Least-squares :math:`F = -K x + k`; returns ``K`` (m, n), ``k`` (m,), SSR."""
        n = self.n
        Szz, SzF = self.zz, self.S[: n + 1, n + 1 :]
        beta = np.linalg.solve(Szz, SzF)
        ssr = float(np.trace(self.S[n + 1 :, n + 1 :]) - np.sum(beta * SzF))
        return -beta[:n].T, beta[n], max(ssr, 0.0)

    def regress_subspace(self, sub: ExcitedSubspace) -> tuple[np.ndarray, np.ndarray, float]:
        """Least-squares :math:`F = -K_z z + k` on the excited coordinates
        :math:`z = V^T x`; returns :math:`K = K_z V^T` (m, n) (zero along the
        unexcited directions, :math:`K (I - W V^T) = 0`), ``k`` and the SSR."""
        n, r = self.n, sub.rank
        T = np.zeros((n + 1, r + 1))
        T[:n, :r], T[n, r] = sub.V, 1.0
        Szz, SzF = T.T @ self.zz @ T, T.T @ self.S[: n + 1, n + 1 :]
        beta = np.linalg.solve(Szz, SzF)
        ssr = float(np.trace(self.S[n + 1 :, n + 1 :]) - np.sum(beta * SzF))
        return -beta[:r].T @ sub.V.T, beta[r], max(ssr, 0.0)

    def sst(self) -> float:
        """Total sum of squares of the forces about their mean."""
        n = self.n
        sF = self.S[n, n + 1 :]
        return float(np.trace(self.S[n + 1 :, n + 1 :]) - sF @ sF / self.count)

    def centred(self) -> tuple[np.ndarray, np.ndarray]:
        """Centred scatters :math:`\\sum (x-\\bar x)(x-\\bar x)^T` and
        :math:`\\sum (x-\\bar x)(F-\\bar F)^T`."""
        n = self.n
        mx, mF = self.S[:n, n] / self.count, self.S[n, n + 1 :] / self.count
        Sxx = self.S[:n, :n] - self.count * np.outer(mx, mx)
        SxF = self.S[:n, n + 1 :] - self.count * np.outer(mx, mF)
        return Sxx, SxF

    def ssr(self, K: np.ndarray) -> float:
        """Output error :math:`\\min_k \\sum_i \\|F_i + K x_i - k\\|^2` of a gain ``K``."""
        Sxx, SxF = self.centred()
        n = self.n
        mF = self.S[n, n + 1 :] / self.count
        SFF = self.S[n + 1 :, n + 1 :] - self.count * np.outer(mF, mF)
        return float(np.trace(SFF) + 2 * np.sum(K.T * SxF) + np.sum(K * (K @ Sxx)))


def _triu(k: int) -> tuple[np.ndarray, np.ndarray]:
    return np.triu_indices(k)


def _pairs(z: np.ndarray) -> np.ndarray:
    """Rows :math:`z_p z_q`, :math:`p \\le q` (``triu_indices`` order), of rows ``z`` (k, N)."""
    k = len(z)
    out = np.empty((k * (k + 1) // 2, z.shape[1]))
    start = 0
    for p in range(k):
        np.multiply(z[p:], z[p], out=out[start : start + k - p])
        start += k - p
    return out


def _rho_pairs(rho: np.ndarray) -> np.ndarray:
    """Rows of the 10 unique entries of :math:`\\sum_f \\rho_f \\rho_f^T` and a row of ones,
    ``rho`` (n_feet, 4, N)."""
    out = np.empty((11, rho.shape[-1]))
    for t, (r, s) in enumerate(zip(*_triu(4), strict=True)):
        _foot_sum(rho[:, r], rho[:, s], out[t])
    out[10] = 1.0
    return out


def _foot_sum(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> np.ndarray:
    """``out`` = :math:`\\sum_f a_f b_f` of rows ``a``, ``b`` (n_feet, ...), foot by foot."""
    np.multiply(a[0], b[0], out=out)
    tmp = np.empty_like(out)
    for f in range(1, len(a)):
        out += np.multiply(a[f], b[f], out=tmp)
    return out


@dataclasses.dataclass(eq=False)
class SRBStats:
    """Sufficient statistics of the SRB Q-gradient policy (see the module docstring).

    Attributes
    ----------
    n, n_feet : int
        State dimension (12) and number of feet.
    core : ndarray (n + 1, n + 1, 10)
        :math:`R` by z entries and the unique pairs of rho entries.
    W : ndarray (n + 1, 4, 3)
        :math:`\\sum_i z_{ip} \\sum_f \\rho_{ifr} F_{ifa}`.
    zz : ndarray (n + 1, n + 1)
        :math:`\\sum_i z_i z_i^T` (state covariance, excitation).
    FF, SF, n_stance : ndarray (n_feet, 3), (n_feet, 3), (n_feet,)
        Per foot and axis: sum of squared and of stance forces; stance counts.
    r_sum : ndarray (n_feet, 3)
        Sum of stance lever arms (nominal linearisation point).
    yaw_cs : ndarray (2,)
        Sums of cos and sin of yaw (nominal yaw).
    count : float
    """

    n: int
    n_feet: int
    core: np.ndarray
    W: np.ndarray
    zz: np.ndarray
    FF: np.ndarray
    SF: np.ndarray
    n_stance: np.ndarray
    r_sum: np.ndarray
    yaw_cs: np.ndarray
    count: float = 0.0

    @classmethod
    def zeros(cls, n: int = 12, n_feet: int = 4) -> SRBStats:
        """Empty statistics."""
        k = n + 1
        return cls(
            n,
            n_feet,
            np.zeros((k, k, 10)),
            np.zeros((k, 4, 3)),
            np.zeros((k, k)),
            np.zeros((n_feet, 3)),
            np.zeros((n_feet, 3)),
            np.zeros(n_feet),
            np.zeros((n_feet, 3)),
            np.zeros(2),
        )

    def update_samples(self, e, rho, F, contact, yaw) -> SRBStats:
        """Add a batch (arrays as :class:`invopt.models.SRBSamples`) in place."""
        return self.update_rows(
            np.asarray(e, float).T,
            np.asarray(rho, float).transpose(1, 2, 0),
            np.asarray(F, float).transpose(1, 2, 0),
            np.asarray(contact).T,
            np.asarray(yaw, float),
        )

    def update_rows(self, e, rho, F, contact, yaw, chunk: int = 8192) -> SRBStats:
        """Add a batch by rows (as :class:`invopt.models.SRBRows`) in place.

        Per chunk of samples, with :math:`z = (e, 1)`: the unique products
        :math:`z_p z_q` (:math:`p \\le q`) times the unique entries of
        :math:`\\sum_f \\rho_f \\rho_f^T` and a one is one matrix product (``core``
        and ``zz``); :math:`z` times :math:`\\sum_f \\rho_{fr} F_{fa}` another (``W``).
        """
        N, k = e.shape[-1], self.n + 1
        ip, iq = np.triu_indices(k)
        C = np.zeros((len(ip), 11))
        for i in range(0, N, chunk):  # chunks keep the temporaries in cache
            sl = slice(i, min(i + chunk, N))
            z = np.empty((k, sl.stop - i))
            z[: self.n], z[self.n] = e[:, sl], 1.0
            C += _pairs(z) @ _rho_pairs(rho[..., sl]).T
            V = np.empty((4, 3, z.shape[1]))
            for r in range(4):
                _foot_sum(rho[:, r, None, sl], F[..., sl], V[r])
            V = V.reshape(12, -1)
            self.W += (z @ V.T).reshape(k, 4, 3)
        up = ip < iq
        for a, b, rows in ((ip, iq, slice(None)), (iq[up], ip[up], up)):
            self.core[a, b] += C[rows, :10]
            self.zz[a, b] += C[rows, 10]
        self.FF += np.einsum("fan,fan->fa", F, F)
        self.SF += F.sum(-1)
        self.n_stance += contact.sum(-1)
        self.r_sum += rho[:, :3].sum(-1)
        self.yaw_cs += [np.cos(yaw).sum(), np.sin(yaw).sum()]
        self.count += N
        return self

    def update(self, model: SRBModel, frame: pd.DataFrame) -> SRBStats:
        """Add a batch of log rows in place; return ``self``."""
        s = model.sample_rows(frame)
        return self.update_rows(s.e, s.rho, s.F, s.contact, s.yaw)

    def __add__(self, other: SRBStats) -> SRBStats:
        if (self.n, self.n_feet) != (other.n, other.n_feet):
            raise ShapeError("expected SRB statistics of the same robot (state size and feet)")
        f = [getattr(self, k.name) + getattr(other, k.name) for k in dataclasses.fields(self)[2:]]
        return SRBStats(self.n, self.n_feet, *f)

    def R(self) -> np.ndarray:
        """:math:`R` expanded, shape (4(n+1), 4(n+1)), index p*4 + r."""
        k = self.n + 1
        pr = np.zeros((4, 4), dtype=int)
        pr[_triu(4)] = np.arange(10)
        pr = np.triu(pr) + np.triu(pr, 1).T
        p = np.arange(k)
        full = self.core[p[:, None, None, None], p[None, None, :, None], pr[None, :, None, :]]
        return full.reshape(4 * k, 4 * k)

    def axis_normal(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-axis :math:`S_a` (3, 6(n+1), 6(n+1)) and :math:`q_a` (3, 6(n+1))."""
        k = self.n + 1
        R = self.R()
        J = SRBModel.J_axes()
        S, q = [], []
        for a in range(3):
            IJ = np.kron(np.eye(k), J[a])
            S.append(IJ @ R @ IJ.T)
            q.append(IJ @ self.W[:, :, a].reshape(-1))
        return np.array(S), np.array(q)

    def sst(self) -> float:
        """Stance force sum of squares about the per-foot, per-axis mean."""
        cnt = np.maximum(self.n_stance, 1.0)[:, None]
        return float(np.sum(self.FF - self.SF**2 / cnt))

    def nominal(self) -> tuple[np.ndarray, np.ndarray, float]:
        """Mean stance lever arms (n_feet, 3), contact fractions (n_feet,), mean yaw."""
        if not self.n_stance.min() > 0:
            feet = [int(i) for i in np.flatnonzero(self.n_stance == 0)]
            raise InfeasibleFitError(
                f"feet {feet} are never in contact in the log; the SRB force model has no "
                "columns for them. Check the contact flags"
            )
        return (
            self.r_sum / self.n_stance[:, None],
            self.n_stance / self.count,
            float(np.arctan2(self.yaw_cs[1], self.yaw_cs[0])),
        )
