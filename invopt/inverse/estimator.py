"""``InverseLQR``: the reward weights, horizon and Q function a controller optimises.

Pipeline (theory.md sec. 4 and 8; never a per-sample HJB fit with measured forces,
which is biased under force noise):

1. **Statistics per time block** (:mod:`invopt.blocks`), forces on a limit left out
   and reported (:mod:`invopt.saturation`).
2. **Free regression** of the policy (affine :math:`F = -K x + k` for constant-B
   models; the SRB Q-gradient policy with per-axis force weights,
   :mod:`invopt.inverse.policy`); its residuals give the force-noise covariance that
   whitens the output error (:mod:`invopt.inverse.objective`).
3. **Weight SDP seeds, discount profile, output-error fit** inside the reward class
   (:mod:`invopt.inverse.pipeline`, :mod:`invopt.inverse.solve`): the discount
   :math:`\\tau \\in` ``tau_bounds`` (default :math:`[0.01\\,s, \\infty]`, the
   undiscounted CARE included) is profiled, never left.
4. **Confidence intervals** at ``level`` (95 %): profile intervals with
   sandwich-adjusted thresholds (:mod:`invopt.inverse.confidence`), over the
   discount's confidence set; ``identified_`` when bounded and within
   ``identified_factor`` of the estimate.
5. **Verdict** (:mod:`invopt.inverse.verdict`): a time-blocked held-out test
   against the free regression (``explained_``); for a known gain its precision
   ``gain_rtol``, and for one input Kalman's return-difference certificate.

**Unexcited directions** (joint space, e.g. a stand): with ``excitation="auto"``
(joint-space models) or ``"subspace"``, a log whose state covariance is rank
deficient is fitted on its excited subspace (states projected by
:math:`\\Pi = W V^T`, :func:`invopt.excitation.excited_subspace`); weights that do not
act there get the class bounds and leave the normalisation. ``"strict"`` (the
default for other models) refuses such a log, naming the states.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from invopt.errors import (
    ConfigError,
    InfeasibleFitError,
    NotFittedError,
    ShapeError,
    UnknownNameError,
)
from invopt.inverse import confidence as conf
from invopt.inverse import sdp as _sdp
from invopt.inverse.params import Estimator
from invopt.inverse.pipeline import Problem, Solution, solve
from invopt.lqr import check_shape
from invopt.models import LinearModel, SRBModel
from invopt.rewards import STRUCTURES, RewardStructure, make_structure

__all__ = ["EXCITATION", "InverseLQR"]

#: Treatments of a log that does not excite every state direction.
EXCITATION = ("auto", "subspace", "strict")


class InverseLQR(Estimator):
    """Inverse discounted LQR (scikit-learn style estimator).

    Parameters
    ----------
    structure : {"diagonal", "block", "full"}
        Reward structure (:mod:`invopt.rewards`).
    tau : "auto" or float
        Discount time constant, s (``inf``: undiscounted), or ``"auto"``: profiled.
    model : {"srb", "joint", "linear"}
        Reduction used by :meth:`fit` on a log.
    pin_model : pinocchio.Model, optional
        Needed for ``model="joint"``.
    system : invopt.linear_system.SystemModel, optional
        Needed for ``model="linear"``.
    tau_bounds : (float, float)
        Range of tau, s; an infinite upper end admits the undiscounted problem.
    level : float
        Confidence level of every interval.
    identified_factor : float
        Identified: the interval lies within this factor of the estimate.
    batch_size : int
        Rows per Parquet batch when streaming.
    excitation : {"auto", "subspace", "strict"}
    excitation_rtol : float
        Correlation eigenvalues below this share of the largest are not excited.
    gain_rtol : float
        :meth:`fit_gain`: relative precision of the given gain (explained within it).
    explained_tol : float
        Held-out error excess over the free regression tolerated by ``explained_``.
    folds : int
        Time folds of the held-out test.
    saturation : bool
        Detect forces on a limit and leave those samples out (constant-B models).

    Attributes
    ----------
    weights_, intervals_, identified_ : dict
        Term -> normalised weight, ``(low, high)`` at ``level`` (a tuple of two floats, as
        every estimator's), bool.
    tau_, tau_interval_, tau_identified_ : float, (float, float), bool
        Discount time constant (``inf``: undiscounted), its interval, whether bounded
        and within ``identified_factor`` of the estimate.
    H_X_, H_F_ : ndarray
        Normalised weight matrices (reported coordinates).
    P_, K_ : ndarray
        Value matrix (:math:`Q(x) = -x^T P x`) and gain (model coordinates).
    r2_, r2_heldout_ : float
        Share of the force variance the fitted policy explains, in sample and held out.
    residual_ : float
        Held-out error excess over the free regression (data); relative gain misfit
        (:meth:`fit_gain`).
    explained_ : bool
    verdict_ : str
        Why (not) explained, in words.
    family_dimension_ : int
        Dimension of the rewards of the class giving exactly the fitted gain (scale,
        and the discount when it is free, included).
    saturation_ : float
        Share of samples with a force on a limit (left out of the fit).
    certificate_ : dict or None
        One input: Kalman's return difference, its minimum over frequency at each
        discount of the search.
    sdp_solves_ : dict
        Accepted conic solves of the seeds by status.
    level_, interval_method_ : float, str
    model_, reduced_, structure_, normalisation_
    g_ (SRB), k_ (constant B) : ndarray
        Affine terms: :math:`F_f = H_F^{-1} B_f^T (g - G e)`, :math:`F = -K x + k`.
    unexcited_, subspace_, K_regressed_, r2_excited_
        Subspace fits (see the module docstring).
    """

    _PARAMS = ("structure", "tau", "model", "pin_model", "system", "tau_bounds", "level",
               "identified_factor", "batch_size", "excitation", "excitation_rtol", "gain_rtol",
               "explained_tol", "folds", "saturation")

    def __init__(
        self,
        structure: str = "diagonal",
        tau: str | float = "auto",
        model: str = "srb",
        pin_model: Any = None,
        system: Any = None,
        tau_bounds: tuple[float, float] = (0.01, math.inf),
        level: float = conf.LEVEL,
        identified_factor: float = conf.IDENTIFIED_FACTOR,
        batch_size: int = 8192,
        excitation: str = "auto",
        excitation_rtol: float = 1e-6,
        gain_rtol: float = 1e-3,
        explained_tol: float = 0.05,
        folds: int = 5,
        saturation: bool = True,
    ) -> None:
        self.structure = structure
        self.tau = tau
        self.model = model
        self.pin_model = pin_model
        self.system = system
        self.tau_bounds = tau_bounds
        self.level = level
        self.identified_factor = identified_factor
        self.batch_size = batch_size
        self.excitation = excitation
        self.excitation_rtol = excitation_rtol
        self.gain_rtol = gain_rtol
        self.explained_tol = explained_tol
        self.folds = folds
        self.saturation = saturation

    # -- entry points ------------------------------------------------------------------
    def fit(self, log) -> InverseLQR:
        """Fit to a :class:`~invopt.log.Log` or a Parquet path (streamed)."""
        from invopt.inverse.data import read_blocks

        self._reset()
        self._check_params()
        _preload_solvers(self.structure)
        meta, red, blocked, limits = read_blocks(log, self.model, self.pin_model, self.system,
                                                 self.batch_size, self.saturation)
        self.reduced_ = red
        self.meta_ = meta
        return self._fit_blocked(blocked, red, limits)

    def fit_stats(self, stats, model: SRBModel | LinearModel) -> InverseLQR:
        """Fit from sufficient statistics (:class:`~invopt.stats.AffineStats`,
        :class:`~invopt.stats.SRBStats`, or their :class:`~invopt.blocks.BlockedStats`;
        statistics of several logs add up). Without blocks the intervals assume
        independent residuals."""
        from invopt.blocks import BlockedStats

        self._reset()
        self._check_params()
        blocked = stats if isinstance(stats, BlockedStats) else BlockedStats([stats])
        return self._fit_blocked(blocked, model, None)

    def fit_arrays(self, x: np.ndarray, F: np.ndarray, model: LinearModel) -> InverseLQR:
        """Fit to time-ordered samples of states ``x`` (N, n) and forces ``F`` (N, m) of a
        linear model: the same statistics as :meth:`fit` makes of a log (time blocks,
        the previous sample for the state-noise test, forces on a limit left out)."""
        from invopt.blocks import BlockedStats
        from invopt.saturation import ForceExtremes, detect

        self._reset()
        self._check_params()
        x, F = np.atleast_2d(np.asarray(x, float)), np.atleast_2d(np.asarray(F, float))
        if len(x) != len(F):
            raise ShapeError(f"expected as many force rows as states, found {len(F)} and "
                             f"{len(x)}")
        limits = detect(ForceExtremes.zeros(F.shape[1]).update(F)) if self.saturation else None
        blocked = BlockedStats.from_arrays(x, F, lagged=True, exclude=limits)
        return self._fit_blocked(blocked, model, limits)

    def fit_gain(
        self, K: np.ndarray, A: np.ndarray, B: np.ndarray, T: np.ndarray | None = None
    ) -> InverseLQR:
        """Fit weights to a known gain ``K`` of :math:`\\dot x = A x + B F`, :math:`F = -K x`
        (its entries known to ``gain_rtol``, relative)."""
        from invopt.inverse.objective import GainObjective

        self._reset()
        self._check_params()
        A = np.asarray(A, dtype=float)
        n = A.shape[0] if A.ndim == 2 else -1
        A = check_shape("A", A, (n, n))
        m = np.shape(B)[1] if np.ndim(B) == 2 else -1
        B = check_shape("B", B, (n, m))
        K = check_shape("K", np.asarray(K, float), (m, n))
        T = np.eye(n) if T is None else check_shape("T", T, (n, n))
        for name, M in (("A", A), ("B", B), ("K", K), ("T", T)):
            if not np.all(np.isfinite(M)):
                raise ShapeError(f"{name} has non-finite entries; expected finite numbers")
        model = LinearModel(A, B, T, tuple(f"x{i}" for i in range(n)),
                            tuple(f"u{i}" for i in range(m)))
        s = self._make_structure(model)
        obj = GainObjective(K)
        p = s.n_params
        dof = K.size - (p - 1) - int(self.tau == "auto")
        sol = self._solve(Problem(model, s, obj, K, np.zeros(0), sigma2=_gain_sigma2(dof),
                                  dof=math.inf, blocks=False))
        self._finish(model, s, sol, n_data=None)
        mis = math.sqrt(obj.ssr_of(sol.K) / max(obj.ssr_of(np.zeros_like(K)), 1e-300))
        self.residual_ = mis
        self.r2_ = 1.0 - mis**2
        self.r2_heldout_ = float("nan")
        self.explained_ = bool(mis <= self.gain_rtol)
        self.verdict_ = (
            f"the best reward of the {s.kind} class reproduces the gain to {mis:.2g} "
            f"(relative), {'within' if self.explained_ else 'outside'} the gain's stated "
            f"precision {self.gain_rtol:g}")
        self._certify(model, K)
        return self

    def predict(self, log) -> np.ndarray:
        """Forces the fitted policy gives for a log's samples: (N, 4, 3) ground reaction
        forces on stance feet (SRB), (N, m) otherwise."""
        self._check_fitted()
        if not hasattr(self, "reduced_"):
            raise NotFittedError(
                "this InverseLQR was fitted with fit_gain or fit_stats, without a log model; "
                "fit it on a log to predict forces of logs")
        from invopt.inverse.predict import policy_forces

        return policy_forces(self, log)

    def predict_samples(self, e: np.ndarray, rho: np.ndarray | None = None,
                        contact: np.ndarray | None = None) -> np.ndarray:
        """:meth:`predict` for samples already in the model's coordinates (SRB: errors
        ``e`` (N, 12), foot offsets ``rho`` (N, 4, 4), ``contact`` (N, 4); else states
        ``e`` (N, n))."""
        self._check_fitted()
        from invopt.inverse.predict import sample_forces

        return sample_forces(self, np.asarray(e, float), rho, contact)

    def regressed_gain(self, log) -> np.ndarray:
        """The logged controller's own least-squares gain :math:`K` (m, n) on the fitted
        model (what the fitted reward's gain is compared with)."""
        self._check_fitted()
        if not hasattr(self, "reduced_"):
            raise NotFittedError(
                "this InverseLQR was fitted with fit_gain or fit_stats, without a log model; "
                "fit it on a log to regress the gain of logs")
        from invopt.inverse.predict import regressed_gain

        return regressed_gain(self, log)

    def score(self, log) -> float:
        """:math:`R^2` of the fitted policy's forces on ``log`` (higher is better)."""
        from invopt.inverse.predict import logged_forces

        F_hat = self.predict(log)
        F, mask = logged_forces(self, log)
        resid = (F - F_hat)[mask]
        mean = F[mask].mean(0) if F.ndim == 2 else None
        if F.ndim == 2:
            sst = float(np.sum((F[mask] - mean) ** 2))
        else:  # SRB: per foot and axis means over stance samples
            sst = 0.0
            for f in range(F.shape[1]):
                rows = mask[:, f]
                if rows.any():
                    sst += float(np.sum((F[rows, f] - F[rows, f].mean(0)) ** 2))
        return 1.0 - float(np.sum(resid**2)) / max(sst, 1e-300)

    # -- internals ------------------------------------------------------------------
    def _check_params(self) -> None:
        if self.structure not in STRUCTURES:
            raise UnknownNameError("reward structure", str(self.structure), STRUCTURES)
        if self.tau != "auto" and not (isinstance(self.tau, int | float) and self.tau > 0):
            raise ConfigError(
                f"tau must be 'auto' or a positive number of seconds, found {self.tau!r}"
            )
        lo, hi = (float(v) for v in self.tau_bounds)
        if not (0 < lo < hi):
            raise ConfigError(
                f"tau_bounds must be (low, high) with 0 < low < high (high may be inf), "
                f"found {self.tau_bounds!r}")
        if self.excitation not in EXCITATION:
            raise UnknownNameError("excitation", str(self.excitation), EXCITATION)
        if not 0 < self.excitation_rtol < 1:
            raise ConfigError(
                f"excitation_rtol must lie in (0, 1), found {self.excitation_rtol!r}; "
                "1e-6 keeps directions with at least 1e-3 of the largest standard deviation"
            )
        if not self.identified_factor > 1:
            raise ConfigError(
                f"identified_factor must exceed 1, found {self.identified_factor!r}; e.g. 1.5")
        conf.threshold(self.level)

    def _check_fitted(self) -> None:
        if not hasattr(self, "weights_"):
            raise NotFittedError("this InverseLQR is not fitted yet; call fit(log) first")

    def _make_structure(self, model: LinearModel) -> RewardStructure:
        # the SRB policy statistics need force weights shared by the feet: its "full"
        # structure is a full H_X with a full 3x3 force block shared by the feet
        fk = "block" if (model.name == "srb" and self.structure == "full") else None
        return make_structure(self.structure, model.state_names, model.force_names,
                              model.state_groups or None, model.force_groups or None, fk)

    def _solve(self, problem: Problem) -> Solution:
        return solve(problem, self.tau, tuple(float(v) for v in self.tau_bounds), self.level)

    def _fit_blocked(self, blocked, model, limits) -> InverseLQR:
        from invopt.stats import SRBStats

        first = blocked.blocks[0]
        self.saturation_ = 0.0 if limits is None else float(limits.share)
        self.saturation_limits_ = limits
        self.unexcited_ = []
        if isinstance(first, SRBStats):
            if not isinstance(model, SRBModel):
                raise ShapeError("SRB statistics need an SRBModel")
            from invopt.inverse.fit_srb import fit_srb

            return fit_srb(self, blocked, model)
        if not isinstance(model, LinearModel):
            if hasattr(model, "linearise"):
                self.reduced_ = model
                model = model.linearise()
            else:
                raise ShapeError(
                    "affine statistics need a LinearModel (e.g. JointModel.linearise())")
        n_data = first.n if blocked.lag_n is None else blocked.lag_n
        if (n_data, first.m) != (model.n, model.m):
            raise ShapeError(
                f"expected statistics of (n, m) = ({model.n}, {model.m}) for the model, "
                f"found ({n_data}, {first.m})"
            )
        from invopt.inverse.fit_affine import fit_affine

        return fit_affine(self, blocked, model)

    def _finish(self, model: LinearModel, s: RewardStructure, sol: Solution,
                n_data: float | None) -> None:
        """Set the learned attributes common to every fit."""
        self.model_, self.structure_ = model, s
        theta = sol.theta
        self.tau_ = sol.tau
        self.P_, self.K_ = sol.P, sol.K
        self.H_X_, self.H_F_ = s.H_X(theta), s.H_F(theta)
        self.weights_ = s.as_dict(theta)
        self.normalisation_ = s.normalisation
        self.level_ = self.level
        f = self.identified_factor
        self.intervals_ = {t: (float(lo), float(hi))
                           for t, (lo, hi) in zip(s.terms, sol.intervals, strict=True)}
        self.identified_ = {t: conf.identified(v, *self.intervals_[t], f)
                            for t, v in self.weights_.items()}
        lo, hi = sol.tau_interval
        self.tau_interval_ = (float(lo), float(hi))
        self.tau_identified_ = bool(
            math.isfinite(hi) and math.isfinite(self.tau_) and lo >= self.tau_ / f
            and hi <= self.tau_ * f)
        self.sdp_solves_ = dict(sol.sdp_solves)
        self.family_dimension_ = _family_dimension(model, s, theta, sol.kappa,
                                                   free_kappa=self.tau == "auto",
                                                   W=getattr(self, "_W", None))
        blocks = "time-block sandwich" if n_data is not None else "the gain's residual"
        self.interval_method_ = (
            f"profile likelihood of the whitened output error at {100 * self.level:g} %, "
            f"thresholds adjusted by a {blocks} variance (factors "
            f"{float(np.min(sol.factors)):.2g}-{float(np.max(sol.factors)):.2g}), over the "
            "discount's confidence set; identified = bounded and within a factor "
            f"{f:g} of the estimate")
        self.solution_ = sol

    def _certify(self, model: LinearModel, K: np.ndarray, decide: bool = True) -> None:
        """Kalman's return difference for a single-input gain (``decide``: a failed
        test makes the verdict; for a regressed gain it only accompanies it), then the
        check of :meth:`_boundary`."""
        self.certificate_ = None
        if model.m == 1:
            from invopt.inverse.profile import kappa_grid
            from invopt.inverse.verdict import certificate

            if self.tau == "auto":
                grid = kappa_grid(tuple(float(v) for v in self.tau_bounds), 41)
            else:
                grid = np.array([0.0 if math.isinf(float(self.tau)) else 1.0 / float(self.tau)])
            cert = certificate(model.A, model.B, K, grid)
            self.certificate_ = cert
            if not cert["optimal_for_some_reward"] and decide:
                self.explained_ = False
                self.verdict_ = (
                    f"not explained by any reward of the LQ class: the return difference "
                    f"|1 + L(jw)| stays below 1 at every discount searched (down to "
                    f"{min(cert['min_return_difference']):.3g}; Kalman 1964: a single-input "
                    "gain is LQ-optimal only where it stays >= 1)")
            elif cert["tau_max_optimal"] is not None and cert["undiscounted_min"] < 1 - 1e-6:
                self.verdict_ += (
                    f"; Kalman's test: LQ-optimal only for tau <= {cert['tau_max_optimal']:.3g}"
                    f" s (undiscounted, the return difference falls to "
                    f"{cert['undiscounted_min']:.3g} < 1)")
        self._boundary()

    def _boundary(self) -> None:
        """A class that explains the controller only at the lower end of ``tau_bounds``
        says little: as tau -> 0 the reward stops looking ahead and nearly every
        stabilising gain becomes optimal. Then ``explained_`` is False and the verdict
        says so."""
        if self.tau != "auto" or not self.explained_:
            return
        lo_b = float(self.tau_bounds[0])
        if self.tau_interval_[1] <= 1.5 * lo_b:
            self.explained_ = False
            self.verdict_ = (
                f"not explained: only a reward discounted at the lower bound of the search "
                f"(tau {self.tau_:.3g} s, bound {lo_b:g} s) reproduces the controller, and as "
                "tau -> 0 nearly every stabilising gain becomes optimal; no reward that looks "
                f"further ahead explains it ({self.verdict_})")

def _gain_sigma2(dof: int):
    """Residual variance of a known gain: the best fit's misfit per degree of
    freedom, floored at the resolution of the fit (a relative 1e-8 per gain entry: the
    local fits of :mod:`invopt.inverse.solve` end at 1e-10 to 1e-9 relative from an
    arbitrary start, so a tighter floor would call points of an exact family outside
    their own set)."""

    def sigma2(ssr: float) -> tuple[float, float]:
        floor = (1e-8) ** 2
        if dof > 0:
            return max(ssr / dof, floor), float(dof)
        return floor, math.inf

    return sigma2


def _family_dimension(model, s, theta, kappa, free_kappa: bool, W=None, rtol=1e-7) -> int:
    """Null dimension of the scaled Jacobian of :math:`(\\theta, \\kappa) \\mapsto K W`."""
    from invopt.inverse.objective import GainFamily

    try:
        ev = GainFamily(model, s, slice(0, 0))(theta, kappa)
    except InfeasibleFitError:
        return 0
    th = np.abs(np.asarray(theta, float))
    mag = list(np.maximum(th, 1e-6 * th.max())) + ([max(kappa, 1e-3)] if free_kappa else [])
    cols = list(ev.dK) + ([ev.dK_kappa] if free_kappa else [])
    J = np.array([((c if W is None else c @ W) * g).ravel()
                  for c, g in zip(cols, mag, strict=True)]).T
    return _sdp.family_dimension(J, rtol)


def _preload_solvers(structure: str) -> None:
    """Import the solvers' modules (scipy.linalg, scipy.optimize, and cvxpy for the block
    and full structures, whose weight fits are semidefinite programs) in a background
    thread while the log streams: about 0.8 s of imports off a CLI fit's critical path.
    The diagonal structure's seeds are a nonnegative least squares: cvxpy is imported
    only if a fit on an excited subspace needs its conic program."""
    import sys
    import threading

    names = ("scipy.linalg", "scipy.optimize") + (("cvxpy",) if structure != "diagonal"
                                                  else ())
    if all(name in sys.modules for name in names):
        return  # nothing to import: no thread (a process that may fork keeps none)

    def load() -> None:
        for name in names:
            if name not in sys.modules:
                __import__(name)

    threading.Thread(target=load, daemon=True).start()
