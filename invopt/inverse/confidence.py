"""Confidence intervals of fitted weights: the one code path every estimator uses.

An output-error fit minimises a (whitened) residual sum of squares
:math:`S(\\theta) = \\sum_i \\lVert r_i(\\theta) \\rVert^2`. Its intervals are
**profile-likelihood intervals with a sandwich-adjusted threshold**:

.. math::

    C_j = \\{\\theta_j :\\; \\min_{\\theta_{-j}} S(\\theta) - S(\\hat\\theta)
    \\le c_j\\, t^2_{1-\\alpha/2,\\,\\nu}\\, \\hat\\sigma^2 \\} ,

computed on the Gauss-Newton quadratic
:math:`S(\\theta) - S(\\hat\\theta) \\approx (\\theta - \\hat\\theta)^T H (\\theta - \\hat\\theta)`,
:math:`H = J^T J`, with the constraints of the reward class (weights
:math:`\\ge 0`, the normalisation :math:`a^T \\theta = a^T \\hat\\theta`) kept exactly
(:func:`quadratic_intervals`). :math:`\\hat\\sigma^2` is 1 for residuals whitened by
the noise covariance estimated from the data.

Closed-loop residuals are correlated in time (a controller holding its solution for
several ticks, gait-periodic errors), so :math:`\\hat\\sigma^2 H^{-1}` overstates the
information. The factor :math:`c_j` is the ratio of the sandwich variance to the
Gauss-Newton one (Huber, White; for profiles: Chandler and Bate 2007),

.. math::

    c_j = \\frac{[H^{+} \\Omega H^{+}]_{jj}}{[H^{+}]_{jj}} , \\qquad
    \\Omega = \\frac{n_b}{n_b - 1} \\sum_b g_b g_b^T ,

with :math:`g_b = -\\tfrac12 \\partial S_b / \\partial \\theta` the score of time block
:math:`b` (blocks longer than the residual correlation; the statistics are
additive per block, so each score is exact). :math:`\\Omega` is computed for blocks
merged by 1, 2, 4, ... while at least :data:`MIN_BLOCKS` remain, and the largest
factor is kept (batch means are biased low when the blocks are too short; the
maximum is the conservative choice), never below 1. :math:`H^{+}` is taken in
Jacobi-scaled coordinates :math:`u = \\theta / d`,
:math:`d_j = \\sqrt{H_{jj}}` (an unscaled :math:`J^T J` of condition ~1e15 loses its
weakest direction and shrinks the intervals), on the subspace of the normalisation;
for the weights' own intervals the weights are scaled by their magnitudes instead
(:meth:`Quadratic.factors`), which is also what tells an exact-solution direction from
a weak one.

**Identified** (:func:`identified`): the interval is bounded and lies within a
factor ``factor`` of the estimate on both sides (default 1.5): a claim that the data
pin the weight, at the stated level. A weight touched by a direction along which
:math:`H` vanishes (an exact-solution family) has no quadratic interval: it gets
the bounds the reward class alone implies (the estimator's ``class_bounds``).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = [
    "IDENTIFIED_FACTOR",
    "LEVEL",
    "MIN_BLOCKS",
    "Quadratic",
    "identified",
    "quadratic_intervals",
    "sandwich_factors",
    "threshold",
]

LEVEL = 0.95
IDENTIFIED_FACTOR = 1.5
MIN_BLOCKS = 24
NULL_RTOL = 1e-10  # eigenvalues of the scaled H below this share of the largest: a family


def threshold(level: float = LEVEL, dof: float = math.inf) -> float:
    """:math:`t^2_{1 - \\alpha/2, \\nu}`: the profile threshold of a 1-D interval at
    ``level`` (:math:`\\chi^2_1` quantile for ``dof = inf``). ``scipy.special`` only:
    ``scipy.stats`` takes seconds to import."""
    from scipy import special

    if not 0.0 < level < 1.0:
        from invopt.errors import ConfigError

        raise ConfigError(f"expected a confidence level in (0, 1), found {level!r}; e.g. 0.95")
    q = 0.5 + 0.5 * level
    t = special.ndtri(q) if not math.isfinite(dof) else special.stdtrit(dof, q)
    return float(t**2)


@dataclasses.dataclass(frozen=True, eq=False)
class Quadratic:
    """:math:`S(\\theta) \\approx S_0 + (\\theta - \\hat\\theta)^T H (\\theta - \\hat\\theta)`
    on :math:`\\{a^T \\theta = a^T \\hat\\theta\\}`, in scaled coordinates.

    Attributes
    ----------
    theta : ndarray (p,)
        The centre (the estimate, or a point of the profile).
    H : ndarray (p, p)
        Gauss-Newton Hessian :math:`J^T J` of the whitened residual.
    a : ndarray (p,) or None
        Normalisation direction (None: no normalisation).
    """

    theta: np.ndarray
    H: np.ndarray
    a: np.ndarray | None = None
    n_weights: int | None = None

    def factors(self) -> np.ndarray:
        """:math:`g` with :math:`\\theta = g \\odot u`: the weights in units of their own
        magnitude (floored at 1e-6 of the largest), so that "a direction the data do not
        see" means a relative change that barely moves the fit; other parameters (and
        all of them when no centre is given) Jacobi-scaled, :math:`g_j = 1/\\sqrt{H_{jj}}`."""
        d = np.sqrt(np.clip(np.diag(self.H), 0.0, None))
        g = 1.0 / np.where(d > 1e-300, d, 1.0)
        th = np.abs(np.asarray(self.theta, float))
        p = len(th) if self.n_weights is None else self.n_weights
        if p and th[:p].max() > 0:
            g[:p] = np.maximum(th[:p], 1e-6 * th[:p].max())
        return g

    def scale(self) -> np.ndarray:
        """:math:`1/g` (kept for the conic end points: :math:`u = \\theta / g`)."""
        return 1.0 / self.factors()

    def inert(self) -> np.ndarray:
        """Parameters whose column barely moves the residual, :math:`\\sqrt{H_{jj}}
        |\\theta_j| < 10^{-9}` of the largest (magnitudes floored at 1e-6 of the
        largest): exact-family directions whatever the scaling."""
        th = np.abs(np.asarray(self.theta, float))
        mag = np.maximum(th, 1e-6 * th.max()) if th.max() > 0 else np.ones_like(th)
        eff = np.sqrt(np.clip(np.diag(self.H), 0.0, None)) * mag
        return eff <= 1e-9 * max(float(eff.max(initial=0.0)), 1e-300)

    def reduced(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Basis ``N`` (p, p-1) of the normalisation subspace in scaled coordinates,
        the reduced Hessian's eigenvalues ``lam`` and eigenvectors ``V``."""
        g = self.factors()
        Hs = self.H * np.outer(g, g)
        dead = self.inert()
        Hs[dead, :] = 0.0
        Hs[:, dead] = 0.0
        p = len(g)
        if self.a is None:
            N = np.eye(p)
        else:
            a = self.a * g  # a^T theta = (a g)^T u
            Q, _ = np.linalg.qr(np.column_stack([a, np.eye(p)]))
            N = Q[:, 1:p]
        M = N.T @ Hs @ N
        lam, V = np.linalg.eigh(0.5 * (M + M.T))
        return N, lam, V

    def null_mask(self) -> np.ndarray:
        """Weights moved by a direction of vanishing curvature (an exact family)."""
        N, lam, V = self.reduced()
        null = lam <= NULL_RTOL * max(lam.max(initial=0.0), 1e-300)
        if not null.any():
            return np.zeros(len(self.theta), bool)
        D = N @ V[:, null]
        return np.linalg.norm(D, axis=1) > 1e-6

    def covariance(self) -> np.ndarray:
        """:math:`H^{+}` on the normalisation subspace (theta coordinates), without
        the null directions."""
        g = self.factors()
        N, lam, V = self.reduced()
        keep = lam > NULL_RTOL * max(lam.max(initial=0.0), 1e-300)
        B = N @ V[:, keep]
        Cu = (B / lam[keep]) @ B.T
        return Cu * np.outer(g, g)


def sandwich_factors(
    quad: Quadratic, scores: np.ndarray, extra: int = 0, min_blocks: int = MIN_BLOCKS
) -> tuple[np.ndarray, int]:
    """Per-parameter sandwich factors :math:`c_j \\ge 1` (module docstring) and the
    degrees of freedom of the variance estimate (blocks of the coarsest level, less 1).

    Parameters
    ----------
    quad : Quadratic
        Over all parameters, the weights first (``H`` of shape (q, q)).
    scores : ndarray (n_blocks, q)
        Per-block scores :math:`g_b`, in time order.
    extra : int
        Trailing nuisance parameters (intercepts): their factors are not returned.
    min_blocks : int
        Coarsest level kept: at least this many merged blocks.
    """
    scores = np.asarray(scores, float)
    nb, q = scores.shape
    C = quad.covariance()
    base = np.diag(C)
    best = np.ones(q)
    L, coarsest = 1, nb
    while L == 1 or nb // L >= min_blocks:
        m = nb // L
        G = scores[: m * L].reshape(m, L, q).sum(1)
        if nb % L:  # the remainder joins the last block
            G[-1] += scores[m * L :].sum(0)
        G = G - G.mean(0)
        V = C @ (G.T @ G * (m / max(m - 1, 1))) @ C
        with np.errstate(divide="ignore", invalid="ignore"):
            c = np.where(base > 0, np.diag(V) / np.where(base > 0, base, 1.0), 1.0)
        best = np.maximum(best, np.nan_to_num(c, nan=1.0, posinf=1.0))
        coarsest = m
        L *= 2
    return best[: q - extra], max(coarsest - 1, 1)


def quadratic_intervals(
    quad: Quadratic,
    budget: np.ndarray,
    lower: np.ndarray | None = None,
) -> np.ndarray:
    """(p, 2): min and max of each :math:`\\theta_j` over
    :math:`\\{(\\theta - \\hat\\theta)^T H (\\theta - \\hat\\theta) \\le b_j ,\\;
    a^T \\theta = a^T \\hat\\theta ,\\; \\theta \\ge l\\}`.

    Closed form on the normalisation subspace (:math:`\\hat\\theta_j \\pm
    \\sqrt{b_j [H^+]_{jj}}`); where that extreme point leaves the bounds, the
    second-order cone program is solved (Clarabel). A weight moved by a null
    direction of :math:`H` gets ``(-inf, inf)`` (the caller replaces that by the
    class bounds). A negative budget gives an empty interval ``(nan, nan)``.

    Parameters
    ----------
    quad : Quadratic
    budget : ndarray (p,)
        :math:`b_j`: the threshold less the profile's rise at this centre.
    lower : ndarray (p,), optional
        Lower bounds (``-inf`` where none).
    """
    theta = np.asarray(quad.theta, float)
    p = len(theta)
    lower = np.full(p, -np.inf) if lower is None else np.asarray(lower, float)
    budget = np.broadcast_to(np.asarray(budget, float), (p,))
    C = quad.covariance()
    null = quad.null_mask()
    half = np.sqrt(np.clip(budget, 0.0, None) * np.clip(np.diag(C), 0.0, None))
    out = np.column_stack([theta - half, theta + half])
    out[null] = [-np.inf, np.inf]
    out[budget < 0] = np.nan
    for j in range(p):
        if null[j] or budget[j] < 0:
            continue
        for col, sign in ((0, -1.0), (1, 1.0)):
            # extreme point of the ellipsoid along e_j: theta + sign * b C e_j / half
            if half[j] > 0:
                point = theta + sign * C[:, j] * (np.sqrt(budget[j]) / np.sqrt(C[j, j]))
            else:
                point = theta
            if np.all(point >= lower - 1e-12 * np.maximum(np.abs(lower), 1.0)):
                continue
            out[j, col] = _socp_end(quad, budget[j], lower, j, sign)
    # the class bounds hold for every point of the set
    out[:, 0] = np.where(np.isfinite(lower), np.maximum(out[:, 0], lower), out[:, 0])
    return out


def _socp_end(quad: Quadratic, budget: float, lower: np.ndarray, j: int, sign: float) -> float:
    """One end of an interval with active bounds: a second-order cone program in the
    scaled coordinates, solved by Clarabel (no modelling layer: it is solved 2p times)."""
    import clarabel
    import scipy.sparse as sp

    theta = np.asarray(quad.theta, float)
    d = quad.scale()
    p = len(theta)
    Hs = quad.H / np.outer(d, d)
    lam, V = np.linalg.eigh(0.5 * (Hs + Hs.T))
    keep = lam > NULL_RTOL * max(lam.max(), 1e-300)
    R = np.sqrt(lam[keep])[:, None] * V[:, keep].T  # ||R (u - u0)||^2 = (u-u0)^T Hs (u-u0)
    u0 = theta * d
    rows, rhs, cones = [], [], []
    if quad.a is not None:  # a^T theta = a^T theta0, in u: (a/d)^T u
        a = quad.a / d
        rows.append(a[None, :])
        rhs.append([float(a @ u0)])
        cones.append(clarabel.ZeroConeT(1))
    fin = np.flatnonzero(np.isfinite(lower))
    if fin.size:  # -u_k <= -l_k d_k
        rows.append(-np.eye(p)[fin])
        rhs.append(-lower[fin] * d[fin])
        cones.append(clarabel.NonnegativeConeT(fin.size))
    # (t, R u - R u0) in SOC with t = sqrt(budget): [0; -R] u + s = [sqrt(b); -R u0]
    rows.append(np.vstack([np.zeros((1, p)), -R]))
    rhs.append(np.concatenate([[math.sqrt(max(budget, 0.0))], -R @ u0]))
    cones.append(clarabel.SecondOrderConeT(1 + R.shape[0]))
    A = sp.csc_matrix(np.vstack(rows))
    b = np.concatenate([np.ravel(r) for r in rhs])
    q = np.zeros(p)
    q[j] = -sign  # minimise -sign * u_j
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    solver = clarabel.DefaultSolver(sp.csc_matrix((p, p)), q, A, b, cones, settings)
    sol = solver.solve()
    status = str(sol.status)
    if "Solved" in status:
        return float(sol.x[j] / d[j])
    if "DualInfeasible" in status:
        return sign * math.inf
    # primal infeasible (the centre itself violates a bound by round-off): the centre
    return float(theta[j])


def identified(value: float, low: float, high: float, factor: float = IDENTIFIED_FACTOR) -> bool:
    """Whether a weight is identified: its interval is bounded and lies within
    ``factor`` of the estimate on both sides, :math:`\\hat\\theta / f \\le l` and
    :math:`h \\le f \\hat\\theta` (a weight estimated at zero is never identified:
    the data only bound it above)."""
    if not (math.isfinite(low) and math.isfinite(high)) or not value > 0:
        return False
    return bool(low >= value / factor and high <= value * factor)
