"""Inverse KKT: the weights of a condensed MPC QP from its logged solutions.

An MPC of MIT's form solves at every call :math:`i`

.. math::

    \\min_U \\; \\sum_{k=1}^{N} \\lVert x_k - x_{ref,k} \\rVert^2_{\\mathrm{diag}(w)}
    + \\alpha \\lVert U \\rVert^2
    \\quad \\text{s.t.} \\quad X = A_{qp} x_0 + B_{qp} U ,\\; G U \\le h ,

with :math:`w \\in \\mathbb{R}^{12}_{\\ge 0}` on the 12 physical states (the
gravity state carries no weight). Its KKT conditions at the logged solution
:math:`U^\\star`,

.. math::

    2 B_{qp}^T S(w) \\, e + 2 \\alpha U^\\star + G_a^T \\lambda_a = 0 ,\\quad
    \\lambda_a \\ge 0 ,\\quad e = A_{qp} x_0 + B_{qp} U^\\star - X_{ref} ,

(:math:`G_a` the rows active at :math:`U^\\star`, inactive rows have zero
multipliers) are *linear* in :math:`\\theta = (w, \\alpha)` and :math:`\\lambda`:
:math:`D_i \\theta + G_a^T \\lambda_a = 0` with
:math:`D_i = [\\,2 B_{qp}^T \\mathrm{diag}(e) T ,\\; 2 U^\\star]`, where
:math:`T` repeats each weight over the horizon. Minimising over :math:`\\lambda_a`
projects the residual onto the complement of the active normals,
:math:`P_i = I - G_a^T (G_a^T)^+`, so the whole fit needs only the sufficient
statistic

.. math::

    \\Sigma = \\sum_i D_i^T P_i D_i \\in \\mathbb{R}^{13 \\times 13},

and the weights solve the small QP :math:`\\min_\\theta \\theta^T \\Sigma \\theta`
subject to :math:`\\theta \\ge 0` and the normalisation :math:`\\sum_j w_j = 1`.
Multipliers are recovered per solve afterwards and their signs checked.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from invopt.errors import InfeasibleFitError, NotFittedError, ShapeError
from invopt.inverse.kkt_matrix import (
    KKT_TERMS,
    N_W,
    KKTPlan,
    KKTStatistics,
    _project_out,
    kkt_matrix,
)
from invopt.inverse.kkt_qp import intervals as _intervals
from invopt.inverse.kkt_qp import min_quadratic as _min_quadratic
from invopt.inverse.kkt_qp import scaling as _scaling
from invopt.inverse.params import Estimator

__all__ = [
    "KKT_TERMS",
    "InverseKKT",
    "KKTPlan",
    "KKTStatistics",
    "kkt_matrix",
]


class InverseKKT(Estimator):
    """Recover an MPC's ``state_weights`` and ``force_weight`` from its plans.

    Parameters
    ----------
    active_tol : float
        Slack (N) below which a constraint counts as active at the logged plan.
        Raise it to the noise level when the plans are noisy.
    interval_tol : float
        Relative tolerance :math:`\\epsilon` of the identifiability intervals:
        each weight is minimised and maximised over
        :math:`\\theta^T \\Sigma \\theta \\le (1 + \\epsilon) f^\\star + f_0`.
    residual_floor : float
        :math:`f_0 = \\rho^2 \\sum_i (\\lVert D_{i,w} w \\rVert^2
        + \\lVert D_{i,\\alpha} \\alpha \\rVert^2)`: residuals below a relative KKT
        residual :math:`\\rho` (relative to the state- and
        force-cost gradients) count as exact.
    identified_width : float
        A weight is reported as identified when its interval is narrower than
        this fraction of its value (for a weight of about zero: of a thousandth
        of the largest state weight).
    residual_tol : float
        Median relative KKT residual at or below which the plans are exact
        solutions of a QP of this class.
    refine : bool
        When the KKT residual is above ``residual_tol`` (noisy plans, or another
        controller), refine by output error (:mod:`invopt.inverse.kkt_refine`):
        re-solve the QPs and match the logged plans; intervals then are 95 % confidence
        intervals (:mod:`invopt.inverse.mpc_intervals`, the toolkit's
        :mod:`invopt.inverse.confidence`) and a weight is identified when its interval lies
        within a factor ``1 + identified_width`` of the estimate.
    r2_explained : float
        After refinement, the log counts as explained by this class when the
        re-solved plans reproduce this share of the logged plans' variance.
    intervals : bool
        Compute the exact-plan intervals (one conic problem per weight end). False: the
        point estimate alone, every interval ``[0, inf)`` and no weight identified, for
        refits whose weights only predict (the held-out folds of
        :func:`invopt.inverse.classes.kkt_candidate`).

    Attributes
    ----------
    weights_ : dict
        Term -> normalised weight (state weights sum to one; the force weight
        on the same scale).
    intervals_ : dict
        Term -> ``(low, high)``, a tuple of two floats (as every estimator's).
    identified_ : dict
        Term -> bool.
    residuals_ : ndarray (n_solves,)
        Relative KKT residual per solve: :math:`\\lVert P_i D_i \\theta \\rVert` over the
        sum of the norms of the state-cost and force-cost gradients (which cancel,
        up to the active constraints, at an optimum).
    residual_ : float
        Their median (the one relative misfit every estimator of :mod:`invopt.inverse`
        reports as ``residual_``).
    explained_ : bool
        Whether the median residual is at most ``residual_tol``.
    multipliers_min_ : float
        Smallest recovered multiplier (negative values mean a constraint was
        wrongly taken as active).
    """

    normalisation = "state weights sum to 1; force weight on the same scale"

    _PARAMS = ("active_tol", "interval_tol", "residual_floor", "identified_width",
               "residual_tol", "refine", "r2_explained")

    def __init__(
        self,
        active_tol: float = 1e-6,
        interval_tol: float = 1e-3,
        residual_floor: float = 1e-6,
        identified_width: float = 0.05,
        residual_tol: float = 1e-3,
        refine: bool = True,
        r2_explained: float = 0.95,
        intervals: bool = True,
    ) -> None:
        self.active_tol = active_tol
        self.interval_tol = interval_tol
        self.residual_floor = residual_floor
        self.identified_width = identified_width
        self.residual_tol = residual_tol
        self.refine = refine
        self.r2_explained = r2_explained
        self.intervals = intervals


    # -- fitting ---------------------------------------------------------------------
    def fit(self, log) -> InverseKKT:
        """Fit to a :class:`~invopt.log.Log` (or a Parquet path).

        Uses the logged MPC plans when the log has them, else pseudo-plans of the
        realised trajectory (:mod:`invopt.inverse.kkt_log`); :attr:`source_` says which.
        """
        from invopt.inverse.kkt_log import has_plans, plans_from_log, plans_from_trajectory
        from invopt.log import Log

        if not isinstance(log, Log):
            log = Log.read(log)
        if has_plans(log):
            plans, forces, info = plans_from_log(log)
            source = "logged plans"
            self.fit_plans(plans, forces)
        else:
            # What happened after a tick is not what was planned at it: judge these
            # pseudo-plans by the exact KKT conditions only (no output-error refit).
            plans, forces, info = plans_from_trajectory(log)
            source = "realised trajectory (the log carries no MPC plans)"
            self.fit_plans(plans, forces, refine=False)
        from invopt.inverse.kkt_refine import resolve_r2

        self.r2_ = resolve_r2(plans, forces, self.theta_)
        self.source_ = source
        self.source_info_ = info
        self.meta_ = log.meta
        return self

    def fit_plans(
        self, plans: Sequence[KKTPlan], forces: Sequence[np.ndarray], refine: bool | None = None
    ) -> InverseKKT:
        """Fit from QP data and logged solutions (stance-reduced variables).

        ``refine`` overrides the estimator's ``refine`` for this fit.
        """
        plans, forces = list(plans), [np.asarray(u, float) for u in forces]
        if len(plans) != len(forces):
            raise ShapeError(
                f"expected one force vector per plan, found {len(forces)} for {len(plans)} plans"
            )
        if not plans:
            raise InfeasibleFitError("no MPC solves to fit: the log carries no plans")
        stats = KKTStatistics()
        blocks = []
        for plan, u in zip(plans, forces, strict=True):
            D, Ga = kkt_matrix(plan, u, self.active_tol)
            stats.add(D, Ga)
            blocks.append((D, Ga))
        self.fit_stats(stats)
        self._residuals(blocks)
        self.method_ = "inverse KKT (exact plans)"
        if (self.refine if refine is None else refine) and not self.explained_:
            self._refine(plans, forces)
        return self

    def _refine(self, plans: Sequence[KKTPlan], forces: Sequence[np.ndarray]) -> None:
        """Output-error refinement (noisy plans); 95 % confidence intervals."""
        from invopt.inverse.confidence import identified
        from invopt.inverse.kkt_refine import refine_weights

        theta, r2, intervals = refine_weights(plans, forces, self.theta_)
        self.theta_ = theta
        self.r2_refit_ = r2
        for j, k in enumerate(KKT_TERMS):
            if k in self.unexcited_:
                continue
            low, high = (float(v) for v in intervals[j])
            self.weights_[k] = float(theta[j])
            self.intervals_[k] = (low, high)
            # the 95 % interval within +-identified_width of the estimate
            ident = identified(float(theta[j]), low, high, 1.0 + self.identified_width)
            self.identified_[k] = bool(ident)
        self.explained_ = bool(r2 >= self.r2_explained)
        self.method_ = "inverse KKT, then output error (re-solved plans match the logged ones)"

    def fit_stats(self, stats: KKTStatistics) -> InverseKKT:
        """Fit from accumulated :class:`KKTStatistics` (no per-solve residuals).

        Terms whose column of :math:`D` vanishes on every solve (a state that
        never deviates from its reference, or a plan with zero forces) are not
        excited: they are left out of the normalisation, their interval is
        :math:`[0, \\infty)` and :attr:`unexcited_` names them.
        """
        self._reset()
        g = np.diag(stats.gram)
        excited = g > 1e-20 * max(g.max(), 1e-300)
        if not excited[:N_W].any():
            raise InfeasibleFitError(
                "no state deviates from its reference in any logged plan, so no state weight "
                "can be identified; log a run with tracking error (a push, a velocity change)"
            )
        idx = np.flatnonzero(excited)
        is_w = idx < N_W
        sub = stats.sigma[np.ix_(idx, idx)]
        th_sub, fstar = _min_quadratic(sub, is_w)
        theta = np.zeros(N_W + 1)
        theta[idx] = th_sub
        self.stats_ = stats
        self.theta_ = theta
        self.objective_ = fstar
        # Scale: the sizes of the state-cost and force-cost gradients, which cancel at
        # an optimum (theta^T gram theta itself vanishes when no constraint is active).
        w, a = theta[:N_W], theta[N_W]
        scale = float(w @ stats.gram[:N_W, :N_W] @ w) + a * a * float(stats.gram[N_W, N_W])
        floor = self.residual_floor**2 * scale
        if self.intervals:
            lo_sub, hi_sub = _intervals(sub, fstar, self.interval_tol, floor, is_w)
        else:  # a point estimate only: uninformative intervals, nothing identified
            lo_sub, hi_sub = np.zeros(idx.size), np.full(idx.size, np.inf)
        low, high = np.zeros(N_W + 1), np.full(N_W + 1, np.inf)
        low[idx], high[idx] = lo_sub, hi_sub
        self.unexcited_ = [KKT_TERMS[j] for j in np.flatnonzero(~excited)]
        self.weights_ = {k: float(v) for k, v in zip(KKT_TERMS, theta, strict=True)}
        self.intervals_ = {
            k: (float(a), float(b)) for k, a, b in zip(KKT_TERMS, low, high, strict=True)
        }
        self.identified_ = {
            k: self._is_identified(v, a, b, theta)
            for k, v, a, b in zip(KKT_TERMS, theta, low, high, strict=True)
        }
        d = _scaling(sub)
        ev = np.linalg.eigvalsh(sub / np.outer(d, d))
        # Directions (in scaled coordinates) as flat as the best one, less the scale.
        flat = int(np.sum(ev <= ev[0] + 1e-9 * ev[-1])) - 1
        self.family_dimension_ = max(flat, 0) + len(self.unexcited_)
        self.residuals_ = None
        self.residual_ = None
        self.explained_ = None
        self.multipliers_min_ = None
        return self

    def _is_identified(self, value: float, low: float, high: float, theta: np.ndarray) -> bool:
        """Interval narrower than ``identified_width`` of the value (or, for a weight of
        about zero, of the largest state weight)."""
        floor = 1e-3 * float(theta[:N_W].max())
        return bool(high - low <= self.identified_width * max(abs(value), floor))

    def _residuals(self, blocks: Iterable[tuple[np.ndarray, np.ndarray]]) -> None:
        theta = self.theta_
        res, lam_min = [], np.inf
        for D, Ga in blocks:
            r = D @ theta
            pr = _project_out(r[:, None], Ga)[:, 0]
            # Relative to the size of the two cost terms (which cancel at an optimum).
            scale = np.linalg.norm(D[:, :N_W] @ theta[:N_W]) + np.linalg.norm(
                D[:, N_W] * theta[N_W]
            )
            res.append(np.linalg.norm(pr) / max(scale, 1e-300))
            if Ga.shape[0]:
                lam = np.linalg.lstsq(Ga.T, -(r - pr), rcond=None)[0]
                lam_min = min(lam_min, float(lam.min()))
        self.residuals_ = np.asarray(res)
        self.residual_ = float(np.median(self.residuals_))
        self.explained_ = bool(self.residual_ <= self.residual_tol)
        self.multipliers_min_ = None if not np.isfinite(lam_min) else lam_min

    # -- results ---------------------------------------------------------------------
    def _check(self) -> None:
        if not hasattr(self, "theta_"):
            raise NotFittedError("this InverseKKT is not fitted yet; call fit_plans() first")

    def predict(self, log) -> np.ndarray:
        """First-step forces (n_solves, 4, 3) of the log's MPC solves re-solved with the
        fitted weights (zero on swing feet): the QPs of the logged plans (or of the
        realised trajectory's pseudo-plans, as :meth:`fit` used) solved again."""
        self._check()
        from invopt.inverse.kkt_log import has_plans, plans_from_log, plans_from_trajectory
        from invopt.inverse.kkt_refine import resolve
        from invopt.log import Log

        if not isinstance(log, Log):
            log = Log.read(log)
        plans = (plans_from_log if has_plans(log) else plans_from_trajectory)(log)[0]
        out = np.zeros((len(plans), 12))
        for i, plan in enumerate(plans):
            first = plan.columns < 12
            out[i, plan.columns[first]] = resolve(plan, self.theta_)[first]
        return out.reshape(-1, 4, 3)

    def state_weights(self) -> np.ndarray:
        """Normalised state weights (12,), MIT order."""
        self._check()
        return self.theta_[:N_W].copy()

    def summary(self) -> dict[str, Any]:
        """FIT.json-ready results."""
        self._check()
        res = self.residuals_
        meta = getattr(self, "meta_", None)
        provenance = {} if meta is None else {
            "robot": meta.robot, "controller": meta.controller,
            "source_format": meta.source_format, "seed": meta.seed,
            "invopt_version": meta.invopt_version,
        }  # fmt: skip
        return {
            "model": "mpc",
            "structure": "diagonal",
            "weights": self.weights_,
            "intervals": {k: [lo, hi] for k, (lo, hi) in self.intervals_.items()},
            "identified": self.identified_,
            "normalisation": self.normalisation,
            "family_dimension": self.family_dimension_,
            "kkt_residual_median": None if res is None else float(np.median(res)),
            "kkt_residual_max": None if res is None else float(np.max(res)),
            "explained": self.explained_,
            "method": self.method_,
            "n_solves": self.stats_.n_solves,
            "unexcited": list(self.unexcited_),
            "source": getattr(self, "source_", "plans"),
            "r2": getattr(self, "r2_", None),
            "tau": None,
            "horizon_s": (self.source_info_["horizon"] * self.source_info_.get("dt", 0.0))
            if hasattr(self, "source_info_") and "dt" in self.source_info_
            else None,
            "residual": self.residual_,
            "provenance": provenance,
        }
