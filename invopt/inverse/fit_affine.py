"""The inverse LQR of a constant-B model (joint space, any linear system) from a log.

Steps of :class:`~invopt.inverse.estimator.InverseLQR` for affine statistics
:math:`F = -K x + k`: the free regression (on the excited subspace when a stand
leaves directions still), its residual covariance as the whitening, the pipeline of
:mod:`invopt.inverse.pipeline`, then the held-out verdict.
"""

from __future__ import annotations

import numpy as np

from invopt.errors import InfeasibleFitError
from invopt.excitation import excitation_check, excited_subspace
from invopt.inverse import sdp as _sdp
from invopt.inverse.iv import P_SWITCH, IVObjective, hausman
from invopt.inverse.objective import AffineObjective, GainFamily, whitening
from invopt.inverse.pipeline import Problem
from invopt.inverse.policy import complete_gain
from invopt.inverse.verdict import heldout_affine
from invopt.models import LinearModel
from invopt.rewards import RewardStructure

__all__ = ["fit_affine"]


def fit_affine(est, blocked, model: LinearModel):
    """Fit ``est`` (an InverseLQR) to per-block affine statistics; returns ``est``."""
    lagged = blocked if blocked.lag_n is not None else None
    blocked = blocked.plain()
    total = blocked.total()
    n = model.n
    if not np.all(np.isfinite(total.S)):
        raise InfeasibleFitError(
            "the statistics are not finite (NaN or Inf in the states or forces); drop the "
            "non-finite rows before fitting")
    if not total.sst() > 1e-24 * max(float(np.trace(total.S[n + 1 :, n + 1 :])), 1e-300):
        raise InfeasibleFitError(
            "no force variance: every logged force is constant over the log, so there is "
            "nothing to fit (a controller whose commands never change reveals no feedback); "
            "record a log with disturbances or commands")
    sub = _subspace(est, total, model)
    if sub is None:
        excitation_check(total.zz, total.count, model.state_names)
    proj = None if sub is None else sub.W @ sub.V.T
    est.state_noise_test_ = None
    use_iv = False
    if lagged is not None and sub is None:
        T, dof, p = hausman(lagged, n, model.m)
        use_iv = p < P_SWITCH
        est.state_noise_test_ = {"statistic": T, "dof": dof, "p": p, "iv": use_iv}

    def objective(whiten=None, data=None):
        if use_iv:
            return IVObjective(lagged if data is None else data, n, whiten)
        return AffineObjective(blocked if data is None else data, whiten, proj)

    raw = objective()
    cov = _residual_cov(raw)
    spread = np.sqrt(np.maximum(np.diag(_force_cov(total)), 1e-300))
    obj = objective(whitening(cov, spread))
    s = est._make_structure(model)
    K_seed = np.linalg.solve(obj.Wh, obj.K_ls)
    W = None
    if sub is not None:
        K_seed = complete_gain(model, K_seed, sub)
        W = sub.W
    obj.norm = _norm(model, s, K_seed, W, est)
    est._W = W
    sol = est._solve(Problem(model, s, obj, K_seed, np.zeros(0), W=W))
    est._finish(model, s, sol, n_data=total.count)
    # the least-squares constant at the fitted gain on the logged states (not projected):
    # F = -K x + k reproduces the forces with the states as logged
    est.k_ = total.S[n, n + 1 :] / total.count + sol.K @ (total.S[:n, n] / total.count)
    sst = total.sst()
    est.r2_ = float(1.0 - total.ssr(sol.K) / max(sst, 1e-300))
    fam = GainFamily(model, s, obj.p_rows)
    held = heldout_affine(lagged if use_iv else blocked,
                          lambda data: objective(obj.Wh, data), fam, sol.theta, sol.kappa,
                          obj.norm, est.folds, est.explained_tol)
    est.heldout_ = held
    est.r2_heldout_ = held.r2_class
    est.residual_ = held.rho
    est.explained_ = held.explained
    est.verdict_ = ("explained by the class: " if held.explained
                    else "not explained by the class: ") + held.describe()
    if use_iv:
        est.verdict_ += (
            "; the logged states carry measurement noise the controller did not see "
            f"(Hausman's test of least squares against lagged-state instruments, p = "
            f"{est.state_noise_test_['p']:.2g}): fitted by instrumental variables")
        est.interval_method_ += "; instrumental variables (previous sample) for the states"
    _saturation_words(est, model)
    if sub is not None:
        _subspace_attributes(est, model, s, sol, raw, sub, obj.norm)
    est._certify(model, K_seed, decide=False)
    return est


def _residual_cov(obj) -> np.ndarray:
    """Force residual covariance of the free fit of an objective (dof-corrected): the
    least-squares residuals, or the IV ones."""
    S, N, n = obj.stats.S, obj.stats.count, obj.n
    C = np.hstack([obj.K_ls, -(S[n, n + 1 :] / N + obj.K_ls @ (S[:n, n] / N))[:, None],
                   np.eye(obj.m)])
    R = C @ S @ C.T
    return 0.5 * (R + R.T) / max(N - n - 1, 1.0)


def _force_cov(stats) -> np.ndarray:
    n = stats.n
    mF = stats.S[n, n + 1 :] / stats.count
    return stats.S[n + 1 :, n + 1 :] / stats.count - np.outer(mF, mF)


def _subspace(est, stats, model: LinearModel):
    """The excited subspace when the log leaves some direction unexcited and the
    ``excitation`` setting fits such logs; ``None`` for the full-rank path."""
    if est.excitation == "strict" or (est.excitation == "auto" and model.name != "joint"):
        return None
    sub = excited_subspace(stats.zz, stats.count, model.state_names, est.excitation_rtol)
    return None if sub.full else sub


def _norm(model, s: RewardStructure, K, W, est) -> np.ndarray:
    """Normalisation over the force terms: their traces, less the force weights whose
    stationarity columns along ``W`` vanish (a subspace fit: the data never see them,
    and a normalisation on them would put the scale where nothing fixes it)."""
    trace = np.array([np.trace(E) for E in s.force_basis])
    if W is None:
        return trace
    bounds = tuple(float(v) for v in est.tau_bounds)
    t = float(est.tau) if est.tau != "auto" else float(np.sqrt(bounds[0] * min(bounds[1], 1e3)))
    col = np.linalg.norm(_sdp.stationarity_matrix(model, s, K, t, W), axis=0)
    live = col[len(s.state_terms):] > 1e-9 * max(col.max(), 1e-300)
    return trace * live if live.any() else trace


def _saturation_words(est, model: LinearModel) -> None:
    lim = est.saturation_limits_
    if lim is None:
        return
    est.verdict_ += (
        f"; {100 * lim.share:.1f} % of the samples have a force on a limit "
        f"({lim.describe(model.force_names)}): the quadratic class does not describe that "
        "saturated part, which was left out of the fit")


def _subspace_attributes(est, model, s, sol, raw, sub, norm) -> None:
    """Subspace fit: the regressed gain completed along the unexcited directions, and
    ``r2_`` on the excited directions (``r2_logged_``: on the logged states, which also
    counts the gain along directions the log leaves still, where the weights acting only
    there take arbitrary values); the normalisation names the force weights left out."""
    n = model.n
    Pi = sub.W @ sub.V.T
    est.subspace_, est.unexcited_ = sub, list(sub.unexcited)
    est.K_regressed_ = raw.K_ls @ Pi + sol.K @ (np.eye(n) - Pi)
    est.r2_logged_ = est.r2_
    est.r2_excited_ = float(1.0 - raw.ssr(sol.K) / max(_whitened_sst(raw), 1e-300))
    est.r2_ = est.r2_excited_
    inert = np.asarray(norm) == 0
    if inert.any():
        dropped = [t for t, i in zip(s.force_terms, inert, strict=True) if i]
        est.normalisation_ = (
            f"weights scaled so that the {int((~inert).sum())} force weights the data "
            f"identify have mean 1 ({', '.join(dropped)} left out: not excited); state "
            "weights in the reported coordinates (SI units), all ratios to it")


def _whitened_sst(obj) -> float:
    n, S, N = obj.n, obj.stats.S, obj.stats.count
    mF = S[n, n + 1 :] / N
    return float(np.trace(S[n + 1 :, n + 1 :]) - N * mF @ mF)
