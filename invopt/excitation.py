"""Excitation of a log: which state directions its samples move.

From :math:`\\sum_i z_i z_i^T`, :math:`z = (x, 1)` (the ``zz`` of the statistics in
:mod:`invopt.stats`): :func:`excitation_check` refuses a log that leaves a state (or a
combination of states) constant, naming them; :func:`excited_subspace` returns the
directions it does excite, for the fits that work on that subspace only.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from invopt.errors import InfeasibleFitError

__all__ = ["ExcitedSubspace", "excitation_check", "excited_subspace"]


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
    dead = [names[i] for i in np.flatnonzero(_constant(mean, var))]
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


def _constant(mean: np.ndarray, var: np.ndarray) -> np.ndarray:
    """Which states are constant: variance at most 1e-12 of the squared mean (the variance
    from the sums, :math:`\\overline{x^2} - \\bar x^2`, keeps a round-off of ~1e-16 of the
    squared mean: a state held at 0.7 has a "variance" of 1.7e-16) or at most 1e-24."""
    return ~(var > np.maximum(1e-24, 1e-12 * mean**2))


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
    live = ~_constant(mean, var)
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
