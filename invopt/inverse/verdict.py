"""Whether a reward class explains a controller: held-out test and certificates.

**Held-out test** (data fits). The blocks of the log are split into ``k``
contiguous folds; on each, the reward class (weights refitted on the other folds at
the fitted discount) and the unconstrained affine regression (also fitted on the
other folds) predict the held-out forces. With :math:`d_f` the difference of their
whitened held-out errors and :math:`e_f` the regression's,

.. math::

    \\rho = \\frac{\\sum_f d_f}{\\sum_f e_f} ,\\qquad
    \\mathrm{se}(\\rho) = \\frac{\\sqrt{\\tfrac{k}{k-1} \\sum_f (d_f - \\bar d)^2}}{\\sum_f e_f} ,

(:math:`\\sum_f e_f` floored at :math:`10^{-10}` of the held-out force variance: below
that the errors are round-off), the class is **explained** when
:math:`\\rho - 1.645\\,\\mathrm{se}(\\rho) \\le \\rho_{tol}` (its held-out error is not
demonstrably more than :math:`\\rho_{tol}` = 5 % above that of a free linear policy) and
its held-out :math:`R^2` is at least 0.8 (else even a free linear policy leaves most of
the behaviour unexplained). The noise level is the data's own (the whitening), so
round-off or sensor noise does not reject a class, and a policy the class cannot
reproduce (a non-optimal gain, a different controller) fails for that reason.

**Known gain** (no data): explained when the best reward's gain matches to
``gain_rtol`` (relative Frobenius norm: the precision a gain is given with).

**Kalman's certificate** (one input). A stabilising single-input gain is optimal for
some :math:`Q \\succeq 0`, :math:`R > 0` at discount :math:`\\kappa` if and only if the
return difference of the shifted loop satisfies
:math:`|1 + K (j\\omega I - A + \\tfrac{\\kappa}{2} I)^{-1} B| \\ge 1` for all
:math:`\\omega` (Kalman 1964). :func:`return_difference` evaluates its minimum; below
1 at every discount of the search, no reward of the LQ class (any structure) explains
the gain.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np

__all__ = ["Heldout", "HeldoutR2", "certificate", "component_r2", "heldout_affine",
           "heldout_first_step", "heldout_srb", "return_difference", "time_folds"]

RHO_TOL = 0.05
R2_MIN = 0.8
Z_ONE_SIDED = 1.645


@dataclasses.dataclass(frozen=True)
class Heldout:
    """Result of the held-out test: excess error ratio, its standard error, the
    held-out :math:`R^2` of the class and of the free regression, the verdict."""

    rho: float
    se: float
    r2_class: float
    r2_free: float
    folds: int
    tol: float = RHO_TOL
    r2_min: float = R2_MIN

    @property
    def as_good_as_free(self) -> bool:
        """The class predicts held-out forces as well as the free linear policy."""
        return bool(self.rho - Z_ONE_SIDED * self.se <= self.tol)

    @property
    def explained(self) -> bool:
        """As good as the free policy, and that explains most of the force variance
        (``r2_min``): a quadratic class that only matches a linear policy explaining
        half the forces does not describe the controller."""
        enough = not math.isfinite(self.r2_class) or self.r2_class >= self.r2_min
        return self.as_good_as_free and enough

    def describe(self) -> str:
        text = self._describe()
        if self.as_good_as_free and math.isfinite(self.r2_class) and \
                self.r2_class < self.r2_min:
            text += (f"; but the class explains only {max(self.r2_class, 0.0):.0%} of the "
                     f"held-out force variance (below {self.r2_min:.0%}), and so does any "
                     "linear policy: the controller is not a linear feedback of this state "
                     "(a finite horizon, event-based switching or held commands)")
        return text

    def _describe(self) -> str:
        if self.folds == 0:
            return (f"in-sample force error {100 * self.rho:+.1f} % (se {100 * self.se:.1f} %) "
                    "relative to an unconstrained linear policy, less its extra parameters "
                    f"(no time blocks: no held-out test; tolerance {100 * self.tol:.0f} %)")
        return (f"held-out force error {100 * self.rho:+.1f} % (se {100 * self.se:.1f} %) "
                f"relative to an unconstrained linear policy over {self.folds} time folds "
                f"(tolerance {100 * self.tol:.0f} %); held-out r2 {self.r2_class:.3f} vs "
                f"{self.r2_free:.3f}")


def _ratio(d: np.ndarray, e: np.ndarray, sst: np.ndarray, ssr_c, ssr_f, tol) -> Heldout:
    k = len(d)
    # errors below 1e-10 of the force variance are round-off (noise-free data)
    base = max(float(e.sum()), 1e-10 * float(sst.sum()), 1e-300)
    se = math.sqrt(k / max(k - 1, 1) * float(np.sum((d - d.mean()) ** 2))) / base
    tot = max(float(sst.sum()), 1e-300)
    return Heldout(float(d.sum()) / base, se, 1.0 - float(np.sum(ssr_c)) / tot,
                   1.0 - float(np.sum(ssr_f)) / tot, k, tol)


def heldout_affine(blocked, make, fam, theta, kappa, norm=None, folds: int = 5,
                   tol: float = RHO_TOL) -> Heldout:
    """The held-out test of a constant-B fit. ``make(blocked)`` builds the objective
    (least squares or instrumental variables, with the fit's whitening) on a subset of
    the blocks; both policies are scored by that objective on the held-out fold (the
    intercept refitted there for both). With a single block (statistics without time
    blocks) the in-sample test of :func:`insample`."""
    from invopt.inverse.solve import fit_point

    if len(blocked) < 2:
        obj = make(blocked)
        fp = fit_point(obj, fam, theta, kappa, np.zeros(0), norm=norm)
        dof = obj.m * (obj.n + 1) - len(theta) + 1
        return insample(fp.ssr - obj.ssr_ls, obj.ssr_ls, dof, obj, tol)
    d, e, sst, sc, sf = [], [], [], [], []
    for train, held in blocked.folds(folds):
        tr = make(blocked.sub([train]))
        ho = make(blocked.sub([held]))
        fp = fit_point(tr, fam, theta, kappa, np.zeros(0), norm=norm)
        K_free = np.linalg.solve(tr.Wh, tr.K_ls)
        err_c = ho.value(None, fp.ev.K, None) + ho.const
        err_f = ho.value(None, K_free, None) + ho.const
        d.append(err_c - err_f)
        e.append(err_f)
        sc.append(err_c)
        sf.append(err_f)
        S, N, n = ho.stats.S, ho.stats.count, ho.n
        mF = S[n, n + 1 :] / N
        sst.append(float(np.trace(S[n + 1 :, n + 1 :]) - N * mF @ mF))
    return _ratio(np.array(d), np.array(e), np.array(sst), sc, sf, tol)


def heldout_srb(blocked, w, structure, fam, theta, kappa, extra, folds: int = 5,
                tol: float = RHO_TOL) -> Heldout:
    """The held-out test of an SRB fit (:class:`SRBObjective`; the free model is the
    policy regression with its per-axis force weights)."""
    from invopt.blocks import BlockedStats
    from invopt.inverse.objective import SRBObjective
    from invopt.inverse.policy import regress_srb
    from invopt.inverse.refine import SRBResidual
    from invopt.inverse.solve import fit_point

    w2 = np.asarray(w, float) ** 2
    if len(blocked) < 2:
        obj = SRBObjective(blocked, w, extra, structure)
        fp = fit_point(obj, fam, theta, kappa, extra)
        G0, g0, h, _ = regress_srb(obj.res, search_h=True)
        free = float(w2 @ obj.res.ssr_axes(obj.stats, G0, g0, np.diag(1.0 / h)))
        dof = 6 * (obj.stats.n + 1) + 2 - len(theta) + 1
        return insample(fp.ssr - free, free, dof, None, tol)
    d, e, sst, sc, sf = [], [], [], [], []
    for train, held in blocked.folds(folds):
        tr = SRBObjective(BlockedStats([train]), w, extra, structure)
        fp = fit_point(tr, fam, theta, kappa, extra)
        D = np.linalg.inv(structure.H_F(fp.theta)[:3, :3])
        G0, g0, h, _ = regress_srb(SRBResidual(train, np.zeros(6)), search_h=True)
        res_h = SRBResidual(held, np.zeros(6))
        err_c = float(w2 @ res_h.ssr_axes(held, fp.ev.P[6:], fp.extra, D))
        err_f = float(w2 @ res_h.ssr_axes(held, G0, g0, np.diag(1.0 / h)))
        d.append(err_c - err_f)
        e.append(err_f)
        cnt = np.maximum(held.n_stance, 1.0)[:, None]
        per_axis = np.sum(held.FF - held.SF**2 / cnt, 0)
        sst.append(float(w2 @ per_axis))
        sc.append(err_c)
        sf.append(err_f)
    return _ratio(np.array(d), np.array(e), np.array(sst), sc, sf, tol)


def insample(excess: float, free: float, dof: int, obj, tol: float = RHO_TOL) -> Heldout:
    """Without time blocks: the in-sample excess of the class over the free regression,
    whose standard error under the class is :math:`\\sqrt{2\\,\\nu}` (whitened
    :math:`\\chi^2_\\nu`, :math:`\\nu` the free regression's extra parameters), less
    its mean :math:`\\nu`."""
    dof = max(int(dof), 1)
    base = max(free, 1e-300)
    r2 = float("nan")
    return Heldout((excess - dof) / base, math.sqrt(2.0 * dof) / base, r2, r2, 0, tol)


def return_difference(A: np.ndarray, B: np.ndarray, K: np.ndarray, kappa: float) -> float:
    """:math:`\\min_\\omega |1 + K (j\\omega I - A_\\kappa)^{-1} B|` of a single-input
    loop, :math:`A_\\kappa = A - \\kappa I / 2` (0 when the discounted loop
    :math:`A_\\kappa - B K` is unstable: no reward at that discount gives the gain).
    Evaluated by linear solves on a log grid of frequencies (a defective :math:`A`, such
    as a double integrator's, has no eigenvector basis), then refined by a bounded
    scalar search around the grid's minimum; a pole of the loop on the axis
    (:math:`j\\omega I - A_\\kappa` singular) counts as an infinite return difference."""
    from scipy.optimize import minimize_scalar

    A, B, K = (np.asarray(M, float) for M in (A, B, K))
    n = len(A)
    Ak = A - 0.5 * kappa * np.eye(n)
    if np.linalg.eigvals(Ak - B @ K).real.max() >= 0:
        return 0.0

    def mag(w: float) -> float:
        M = 1j * w * np.eye(n) - Ak
        try:
            x = np.linalg.solve(M, B)
        except np.linalg.LinAlgError:
            return math.inf
        if np.linalg.cond(M) > 1e14:
            return math.inf
        return float(abs(1.0 + (K @ x).item()))

    scale = max(float(np.abs(np.linalg.eigvals(Ak - B @ K)).max()), 1e-3)
    ws = np.concatenate([[0.0], np.geomspace(1e-4 * scale, 1e4 * scale, 800)])
    vals = np.array([mag(w) for w in ws])
    i = int(np.argmin(vals))
    lo, hi = ws[max(i - 1, 0)], ws[min(i + 1, len(ws) - 1)]
    best = float(vals[i])
    if hi > lo:
        opt = minimize_scalar(mag, bounds=(lo, hi), method="bounded", options={"xatol": 1e-12})
        best = min(best, float(opt.fun))
    return best


def certificate(A, B, K, kappas: np.ndarray) -> dict:
    """Kalman's test over the discounts of the search: the minimum return difference at
    each, whether some discount passes it and the longest horizon that does."""
    mins = np.array([return_difference(A, B, K, k) for k in kappas])
    ok = mins >= 1.0 - 1e-6
    taus = [math.inf if k == 0 else 1.0 / k for k in kappas]
    return {
        "test": "Kalman's return difference |1 + K (jw I - A + kappa I / 2)^-1 B| >= 1",
        "tau": taus,
        "min_return_difference": [float(v) for v in mins],
        "optimal_for_some_reward": bool(ok.any()),
        "tau_max_optimal": max((t for t, o in zip(taus, ok, strict=True) if o), default=None),
        "undiscounted_min": float(mins[np.argmin(kappas)]),
    }


# -- held-out first-step forces: the same time folds for every class -----------------------

@dataclasses.dataclass(frozen=True)
class HeldoutR2:
    """Held-out :math:`R^2` of a class over ``folds`` contiguous time folds (each fold
    predicted by the class refitted on the others), and that of each fold."""

    r2: float
    folds: int
    per_fold: tuple[float, ...]

    def describe(self) -> str:
        lo = min(self.per_fold) if self.per_fold else math.nan
        return (f"held-out r2 {self.r2:.4f} over {self.folds} contiguous time folds (each "
                f"fold predicted by the class refitted on the others; worst fold {lo:.4f})")


def time_folds(ticks: np.ndarray, n_rows: int, k: int = 5) -> list[np.ndarray]:
    """Boolean masks of ``ticks`` (log rows) in each of ``k`` contiguous folds of a log of
    ``n_rows`` rows, edges at ``round(i * n_rows / k)``: the same folds for every class
    fitted to the log (:class:`~invopt.blocks.BlockedStats` splits its equal-length time
    blocks the same way)."""
    if k < 2:
        raise ValueError(f"time_folds: expected k >= 2 folds, found {k}")
    ticks = np.asarray(ticks)
    edges = [round(i * n_rows / k) for i in range(k + 1)]
    return [(ticks >= a) & (ticks < b) for a, b in itertools.pairwise(edges)]


def component_r2(y: np.ndarray, y_hat: np.ndarray, comp: np.ndarray) -> tuple[float, float]:
    """Residual and total sums of squares of forces ``y`` (stance entries) predicted by
    ``y_hat``, the total about each component's own mean (``comp``: foot and axis of each
    entry), as the SRB class's held-out test forms it."""
    ssr = float(np.sum((y - y_hat) ** 2))
    sst = 0.0
    for c in np.unique(comp):
        v = y[comp == c]
        sst += float(np.sum((v - v.mean()) ** 2))
    return ssr, sst


def heldout_first_step(inputs, refit, n_rows: int, folds: int = 5) -> HeldoutR2:
    """Held-out :math:`R^2` of the MPC class's first-step forces.

    For each of the ``folds`` contiguous time folds (:func:`time_folds` of the solve
    ticks), ``refit(train_mask)`` returns the weights ``w`` (12 state weights over the
    force weight) fitted without that fold; the MPC's QPs of the fold's solves are
    re-solved with them (:class:`~invopt.inverse.mpc_output.FirstStep`) and compared
    with the applied forces:
    :math:`R^2 = 1 - \\sum_f \\mathrm{SSR}_f / \\sum_f \\mathrm{SST}_f`, the totals about
    each fold's per-foot, per-axis means.
    """
    from invopt.inverse.mpc_output import FirstStep

    ssr_all, sst_all, per = 0.0, 0.0, []
    for held in time_folds(inputs.ticks, n_rows, folds):
        if held.all() or not held.any():
            continue
        w = refit(~held)
        fs = FirstStep(inputs.subset(held))
        comp = np.nonzero(fs.mask)[1]
        ssr, sst = component_r2(fs.y, fs.solved(w), comp)
        ssr_all, sst_all = ssr_all + ssr, sst_all + sst
        per.append(1.0 - ssr / sst if sst > 0 else math.nan)
    if not per:
        raise ValueError("heldout_first_step: no fold has solves on both sides")
    r2 = 1.0 - ssr_all / sst_all if sst_all > 0 else math.nan
    return HeldoutR2(float(r2), len(per), tuple(float(v) for v in per))
