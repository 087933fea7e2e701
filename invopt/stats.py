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
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from invopt.errors import InfeasibleFitError, ShapeError
from invopt.models import JointModel, SRBModel

if TYPE_CHECKING:  # pandas loads on first use: the fit path streams Arrow batches
    import pandas as pd

__all__ = [
    "AffineStats",
    "ExcitedSubspace",
    "SRBStats",
    "excitation_check",
    "excited_subspace",
    "stream",
]


def excitation_check(zz: np.ndarray, count: float, names: tuple[str, ...], rtol: float = 1e-9):
    """Raise :class:`InfeasibleFitError` naming the states the data do not excite.

    ``zz`` is :math:`\\sum z z^T` with :math:`z = (x, 1)`. The state covariance is
    scaled to unit diagonal (a correlation matrix); eigenvalues below ``rtol``
    (or zero variance) are directions the log never moves, so the controller's
    gain on them cannot be identified from it.
    """
    n = len(names)
    mean, cov = _state_covariance(zz, count, n)
    var = np.diag(cov).copy()
    dead = [names[i] for i in range(n) if not var[i] > 1e-24 * max(1.0, np.abs(mean[i]) ** 2)]
    if dead:
        raise InfeasibleFitError(
            f"the log does not excite the states {', '.join(dead)}: they are constant over "
            "the whole log (zero variance), so the controller's feedback on them cannot be "
            "identified; record a log with disturbances or commands that move them"
        )
    d = 1.0 / np.sqrt(var)
    lam, V = np.linalg.eigh(cov * d[:, None] * d[None, :])
    bad = lam < rtol * lam.max()
    if bad.any():
        comps = sorted({names[int(np.argmax(np.abs(V[:, k])))] for k in np.flatnonzero(bad)})
        raise InfeasibleFitError(
            f"the log does not excite the states {', '.join(comps)} independently: the state "
            f"covariance has rank {int((~bad).sum())} of {n} (they move only in fixed "
            "combinations with others), so the feedback on them cannot be separated; add "
            "independent disturbances or commands"
        )


@dataclasses.dataclass(frozen=True, eq=False)
class ExcitedSubspace:
    """The state directions a log excites (see :func:`excited_subspace`).

    Attributes
    ----------
    V : ndarray (n, r)
        Coordinates of the excited subspace, :math:`z = V^T x`.
    W : ndarray (n, r)
        Its basis, :math:`V^T W = I`; :math:`\\Pi = W V^T` projects a state onto the
        excited directions along the unexcited ones.
    names : tuple of str
        State names.
    constant : tuple of str
        States with zero variance over the whole log.
    combinations : tuple of tuple of str
        Per unexcited direction that is not a constant state, the states it loads on
        (loading at least 0.3 of its largest): they move only in fixed combinations
        with the others.
    rtol : float
        Relative eigenvalue threshold used.
    """

    V: np.ndarray
    W: np.ndarray
    names: tuple[str, ...]
    constant: tuple[str, ...]
    combinations: tuple[tuple[str, ...], ...]
    rtol: float

    @property
    def rank(self) -> int:
        """Number of excited directions :math:`r`."""
        return int(self.V.shape[1])

    @property
    def full(self) -> bool:
        """Whether every state direction is excited."""
        return self.rank == len(self.names)

    @property
    def unexcited(self) -> tuple[str, ...]:
        """Names of the states that are constant or load on an unexcited direction."""
        seen = list(self.constant)
        for combo in self.combinations:
            seen += [c for c in combo if c not in seen]
        return tuple(seen)

    def describe(self) -> str:
        """Which states are not excited and why, in words."""
        parts = []
        if self.constant:
            parts.append(f"{', '.join(self.constant)} (constant over the whole log)")
        if self.combinations:
            involved = sorted({c for combo in self.combinations for c in combo},
                              key=self.names.index)
            k = len(self.combinations)
            who = (f"all {len(involved)} varying states" if len(involved) + len(self.constant)
                   == len(self.names) else ", ".join(involved))
            parts.append(f"{k} direction{'s' * (k > 1)} along which {who} move only in "
                         "fixed combinations with other states")
        return (f"the log excites {self.rank} of {len(self.names)} state directions "
                f"(correlation eigenvalues >= {self.rtol:g} of the largest); not excited: "
                + "; ".join(parts))


def _state_covariance(zz: np.ndarray, count: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Refuse non-finite or too few samples; return the state mean and covariance."""
    if not np.all(np.isfinite(zz)):
        raise InfeasibleFitError(
            "the state statistics are not finite (NaN or Inf in the states); validate the log "
            "(Log.validate) and drop non-finite rows"
        )
    if count < n + 2:
        raise InfeasibleFitError(
            f"the log has {int(count)} usable samples, fewer than the {n + 2} needed to "
            "regress a policy on the state; record a longer log"
        )
    mean = zz[:n, n] / count
    return mean, zz[:n, :n] / count - np.outer(mean, mean)


def excited_subspace(
    zz: np.ndarray, count: float, names: tuple[str, ...], rtol: float = 1e-6
) -> ExcitedSubspace:
    """The subspace of state directions the log excites.

    With :math:`\\Sigma` the state covariance and :math:`D` its diagonal standard
    deviations, the correlation matrix :math:`C = D^{-1}\\Sigma D^{-1} = U \\Lambda U^T`
    is split at :math:`\\lambda \\ge` ``rtol`` :math:`\\lambda_{max}`: the kept
    eigenvectors :math:`U_e` give :math:`V = D^{-1} U_e` (coordinates
    :math:`z = V^T x`) and :math:`W = D U_e` (basis), :math:`V^T W = I`. Constant
    states (zero variance) are excluded first. A policy's gain is identified by
    the log only on :math:`W`: :math:`K W`, never :math:`K (I - W V^T)`.

    Raises
    ------
    InfeasibleFitError
        On non-finite statistics, fewer than n + 2 samples, or no state that varies.
    """
    n = len(names)
    mean, cov = _state_covariance(zz, count, n)
    var = np.diag(cov).copy()
    live = var > 1e-24 * np.maximum(1.0, np.abs(mean) ** 2)
    if not live.any():
        raise InfeasibleFitError(
            "no state varies over the log (every state is constant), so no feedback can be "
            "identified; record a log with disturbances or commands"
        )
    idx = np.flatnonzero(live)
    d = np.sqrt(var[idx])
    lam, U = np.linalg.eigh(cov[np.ix_(idx, idx)] / np.outer(d, d))
    keep = lam >= rtol * lam.max()
    V, W = np.zeros((n, int(keep.sum()))), np.zeros((n, int(keep.sum())))
    V[idx] = U[:, keep] / d[:, None]
    W[idx] = U[:, keep] * d[:, None]
    combos = []
    for k in np.flatnonzero(~keep):
        a = np.abs(U[:, k])
        combos.append(tuple(names[idx[i]] for i in np.flatnonzero(a >= 0.3 * a.max())))
    constant = tuple(names[i] for i in np.flatnonzero(~live))
    return ExcitedSubspace(V, W, tuple(names), constant, tuple(combos), rtol)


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


def stream(
    source: str | Path | pd.DataFrame | Iterable[pd.DataFrame],
    model: SRBModel | JointModel,
    batch_size: int = 8192,
):
    """Accumulate the model's statistics from a Parquet file, a frame or frames.

    Returns :class:`SRBStats` for an :class:`SRBModel`, :class:`AffineStats`
    for a :class:`JointModel`.
    """
    if isinstance(source, str | Path):
        batches: Iterable[pd.DataFrame] = _parquet_batches(source, model, batch_size)
    elif _is_frame(source):
        batches = (source.iloc[i : i + batch_size] for i in range(0, len(source), batch_size))
    else:
        batches = source
    if isinstance(model, SRBModel):
        stats = SRBStats.zeros(12, len(model.feet))
        for _, b in _checked(batches):
            s = model.sample_rows(b)
            stats.update_rows(s.e, s.rho, s.F, s.contact, s.yaw)
        return stats
    nj = len(model.joint_names)
    stats = AffineStats.zeros(2 * nj, nj)
    for _, b in _checked(batches):
        stats.update(*model.samples(b))
    return stats


def _is_frame(obj) -> bool:
    """Whether ``obj`` is a pandas DataFrame (without importing pandas: if it is not
    imported yet, nothing can be one)."""
    import sys

    pandas = sys.modules.get("pandas")
    return pandas is not None and isinstance(obj, pandas.DataFrame)


def _parquet_batches(path: str | Path, model, batch_size: int):
    """Row batches of the model's columns. ``pre_buffer=False``: pyarrow's default
    pre-buffering keeps whole row groups' bytes alive (resident memory then grows
    with the file), and only the needed columns are decoded. ``use_threads=False``:
    the batches are decoded in the prefetch thread already; pyarrow's own pool only
    adds CPU time (about 20 % more on 1e6 rows)."""
    import pyarrow.parquet as pq

    names = pq.read_schema(path).names
    cols = model.columns(names) if isinstance(model, SRBModel) else model.columns()
    pf = pq.ParquetFile(path, pre_buffer=False, buffer_size=1 << 16)
    batches = pf.iter_batches(batch_size=batch_size, columns=cols, use_threads=False)
    yield from _prefetch(_ArrowBatch(b) for b in batches)


def _prefetch(items, depth: int = 2):
    """Iterate ``items`` in a background thread, ``depth`` ahead (Parquet decoding
    releases the GIL, so it overlaps with the statistics of the previous batch)."""
    import queue
    import threading

    q: queue.Queue = queue.Queue(maxsize=depth)
    done, stop = object(), threading.Event()

    def put(item) -> None:
        while not stop.is_set():
            try:
                q.put(item, timeout=0.05)
                return
            except queue.Full:
                continue

    def run() -> None:
        try:
            for item in items:
                if stop.is_set():
                    return
                put(item)
        except BaseException as exc:  # re-raised in the consumer
            put(exc)
        put(done)

    threading.Thread(target=run, daemon=True).start()
    try:
        while (item := q.get()) is not done:
            if isinstance(item, BaseException):
                raise item
            yield item
    finally:  # the consumer stopped (or failed): let the producer finish
        stop.set()


class _ArrowBatch:
    """A Parquet record batch as one float64 array of rows (one per column), with
    the part of the DataFrame interface the models use (``columns``, ``rows``),
    which avoids a pandas conversion per batch.

    Columns are copied straight from their Arrow value buffers (bool columns cast to
    float64 first; a column with nulls becomes NaN, refused by :func:`_checked`):
    ``Array.to_numpy`` would import pandas on its first call, 0.2 s of a CLI fit."""

    def __init__(self, batch) -> None:
        self.columns = list(batch.schema.names)
        self.arr = np.empty((batch.num_columns, batch.num_rows))
        for i in range(batch.num_columns):
            self.arr[i] = _float_values(batch.column(i))
        self._idx = {c: i for i, c in enumerate(self.columns)}
        self.finite = bool(np.isfinite(self.arr).all())  # checked in the decoding thread

    def __len__(self) -> int:
        return self.arr.shape[1]

    def rows(self, cols) -> np.ndarray:
        """The columns ``cols`` as rows (len(cols), N); a view when they are all, in order."""
        if list(cols) == self.columns:
            return self.arr
        return self.arr[[self._idx[c] for c in cols]]


def _float_values(column) -> np.ndarray:
    """An Arrow array's values as float64 (nulls as NaN), without pandas."""
    import pyarrow as pa
    import pyarrow.compute as pc

    if column.type != pa.float64():
        column = pc.cast(column, pa.float64())
    if column.null_count:
        column = pc.fill_null(column, np.nan)
    return np.frombuffer(column.buffers()[1], np.float64, len(column), 8 * column.offset)


def _checked(batches: Iterable[pd.DataFrame]):
    """Yield (first row, batch), refusing non-finite values as :meth:`Log.validate` does."""
    from invopt.errors import LogSchemaError

    start = 0
    for b in batches:
        if isinstance(b, _ArrowBatch):
            if b.finite:
                yield start, b
                start += len(b)
                continue
            names, values = b.columns, b.arr.T
        else:
            numeric = b.select_dtypes(include="number")
            names, values = list(numeric.columns), numeric.to_numpy(dtype=float)
        bad = ~np.isfinite(values)
        if bad.any():
            row, col = np.argwhere(bad)[0]
            raise LogSchemaError(
                f"column {names[col]!r} has a non-finite value at row {start + row}; "
                "drop or interpolate those rows before fitting",
                column=str(names[col]),
            )
        yield start, b
        start += len(b)
