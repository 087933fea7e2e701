"""``InverseLQR``: the reward weights, horizon and Q function a controller optimises.

Pipeline (theory.md sec. 4; never a per-sample HJB fit with measured forces,
which is biased under force noise):

1. **Policy regression** from sufficient statistics, forces as the dependent
   variable: the affine policy :math:`F = -K x + k` (constant :math:`B`: joint
   space, linear models) or the SRB Q-gradient policy
   :math:`F_i = H_F^{-1} B_i^T (g - G e_i)` on stance feet, :math:`G` the
   momentum rows of :math:`P` (:mod:`invopt.inverse.policy`).
2. **Weight SDP** on the regressed gain of the linearised model (nominal
   stance, average contact; :math:`\\bar K = H_F^{-1} \\bar B^T P`, whose
   stationarity block is :math:`G`), with a 1-D search over tau
   (:mod:`invopt.inverse.sdp`).
3. **Output-error refinement** (Levenberg-Marquardt) of the weights and tau
   with :math:`K(H)` from the CARE (:mod:`invopt.inverse.refine`).
4. **Identifiability**: family dimension and an interval per normalised weight.

**Unexcited directions** (joint space, e.g. a stand: with the feet planted the
joints of a leg move only together with the body). With ``excitation="auto"``
(joint-space models) or ``"subspace"``, a log whose state covariance is rank
deficient is fitted in its excited subspace (:func:`invopt.excitation.excited_subspace`,
correlation eigenvalues >= ``excitation_rtol`` of the largest, coordinates
:math:`z = V^T x`, basis :math:`W`): the policy is regressed on :math:`z`, the
weight SDP is seeded with that gain completed by a placeholder
(:func:`invopt.inverse.policy.complete_gain`), the refinement fits :math:`K(H) W`
only, and the intervals come from the linearised subspace output error
(:func:`invopt.inverse.policy.subspace_identifiability`): weights the data do not
touch get :math:`[0, \\infty)` and leave the normalisation. ``unexcited_`` names
the states that are not excited. This is a statistical reduction (what *this* log
excites), not the contact-constrained motion subspace, so it also covers states a
log leaves still for other reasons. ``"strict"`` (and the default for other
linear models) refuses such a log, naming the states.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from invopt.errors import NotFittedError, ShapeError
from invopt.excitation import ExcitedSubspace, excitation_check, excited_subspace
from invopt.inverse import sdp as _sdp
from invopt.inverse.policy import complete_gain, regress_srb, subspace_identifiability
from invopt.inverse.refine import AffineResidual, GainMap, SRBResidual, levenberg_marquardt
from invopt.lqr import care, check_shape
from invopt.models import MPC_STATE_NAMES, LinearModel, SRBModel
from invopt.rewards import STRUCTURES, RewardStructure, make_structure
from invopt.stats import AffineStats, SRBStats

__all__ = ["EXCITATION", "InverseLQR"]

#: Treatments of a log that does not excite every state direction.
EXCITATION = ("auto", "subspace", "strict")


@dataclasses.dataclass
class _Result:
    theta: np.ndarray
    tau: float | None
    P: np.ndarray
    K: np.ndarray
    extra: np.ndarray


class InverseLQR:
    """Inverse discounted LQR (scikit-learn style estimator).

    Parameters
    ----------
    structure : {"diagonal", "block", "full"}
        Reward structure (:mod:`invopt.rewards`).
    tau : "auto" or float
        Discount time constant, s, or ``"auto"`` for a 1-D search then joint refinement.
    model : {"srb", "joint"}
        Reduction used by :meth:`fit` on a log.
    pin_model : pinocchio.Model, optional
        Needed for ``model="joint"``.
    tau_bounds : (float, float)
        Search range of tau, s.
    interval_rtol, interval_atol : float
        Interval sublevel set: residual <= best (1 + rtol) + atol ||L diag(|theta|)||.
    refine : bool
        Run the output-error refinement.
    batch_size : int
        Rows per Parquet batch when streaming.
    excitation : {"auto", "subspace", "strict"}
        Logs that do not excite every state direction: fit in the excited subspace
        (``"subspace"``; ``"auto"``: for joint-space models) or refuse (``"strict"``).
    excitation_rtol : float
        Correlation eigenvalues below this share of the largest are not excited.

    Attributes
    ----------
    weights_ : dict
        Term -> normalised weight (reported coordinates).
    H_X_, H_F_ : ndarray
        Normalised weight matrices (reported coordinates).
    P_, K_ : ndarray
        Value matrix (:math:`Q(x) = -x^T P x`) and gain of the linear model (model coordinates).
    tau_ : float or None
    intervals_ : dict
        Term -> (low, high).
    family_dimension_ : int
    sdp_solves_ : dict
        Accepted conic solves by cvxpy status (``optimal``, ``optimal_inaccurate``).
    r2_ : float
        Share of force variance the fitted policy explains.
    residual_ : float
        Relative policy misfit of the best reward of the structure.
    explained_ : bool
        Whether the misfit is within noise (a reward of the structure explains the gain).
    model_ : LinearModel
        The linearised model (SRB: at the mean stance lever arms, contact
        fractions and yaw of the data).
    reduced_ : SRBModel or JointModel
        The reduction used to read the log.
    structure_ : RewardStructure
    normalisation_ : str
    g_ : ndarray (6,)
        SRB only: affine term of the policy, :math:`F_i = H_F^{-1} B_i^T (g - G e_i)`,
        :math:`G` = ``P_[6:]``.
    k_ : ndarray (m,)
        Constant-B models only: the policy's offset, :math:`F = -K x + k`.
    unexcited_ : list of str
        States the log does not excite (empty when it excites every direction).
    subspace_ : ExcitedSubspace or None
        The excited subspace of a subspace fit.
    K_regressed_ : ndarray (m, n)
        Subspace fits: the gain regressed on the excited directions, completed by the
        fitted gain along the unexcited ones (:math:`K_{ls} \\Pi + K (I - \\Pi)`).
    r2_excited_ : float
        Subspace fits: :math:`R^2` on the states projected onto the excited subspace
        (``r2_`` uses the logged states).
    """

    def __init__(
        self,
        structure: str = "diagonal",
        tau: str | float = "auto",
        model: str = "srb",
        pin_model: Any = None,
        tau_bounds: tuple[float, float] = (0.01, 100.0),
        interval_rtol: float = 0.25,
        interval_atol: float = 1e-9,
        refine: bool = True,
        batch_size: int = 8192,
        excitation: str = "auto",
        excitation_rtol: float = 1e-6,
    ) -> None:
        self.structure = structure
        self.tau = tau
        self.model = model
        self.pin_model = pin_model
        self.tau_bounds = tau_bounds
        self.interval_rtol = interval_rtol
        self.interval_atol = interval_atol
        self.refine = refine
        self.batch_size = batch_size
        self.excitation = excitation
        self.excitation_rtol = excitation_rtol

    # -- entry points ------------------------------------------------------------------
    def fit(self, log) -> InverseLQR:
        """Fit to a :class:`~invopt.log.Log` or a Parquet path (streamed)."""
        self._reset()
        _preload_solvers()
        stats, red = self._stats(log)
        return self.fit_stats(stats, red)

    def fit_stats(self, stats: SRBStats | AffineStats, model: SRBModel | LinearModel) -> InverseLQR:
        """Fit from sufficient statistics (sums of several logs add up)."""
        self._check_params()
        for name in ("k_", "g_", "subspace_", "K_regressed_", "r2_excited_"):
            self.__dict__.pop(name, None)
        self.unexcited_ = []
        if isinstance(stats, SRBStats):
            if not isinstance(model, SRBModel):
                raise ShapeError("SRB statistics need an SRBModel")
            return self._fit_srb(stats, model)
        if not isinstance(model, LinearModel):
            raise ShapeError("affine statistics need a LinearModel (e.g. JointModel.linearise())")
        if (stats.n, stats.m) != (model.n, model.m):
            raise ShapeError(
                f"expected statistics of (n, m) = ({model.n}, {model.m}) for the model, "
                f"found ({stats.n}, {stats.m})"
            )
        sub = self._subspace(stats, model)
        if sub is not None:
            return self._fit_subspace(stats, model, sub)
        excitation_check(stats.zz, stats.count, model.state_names)
        K_ls, _, ssr_ls = stats.regress()
        res = self._solve(model, K_ls, AffineResidual(stats))
        self.k_ = stats.S[model.n, model.n + 1 :] / stats.count + res.K @ (
            stats.S[: model.n, model.n] / stats.count
        )
        ssr = stats.ssr(res.K)
        beta = np.linalg.solve(stats.zz, stats.S[: model.n + 1, model.n + 1 :])
        per_channel = np.diag(stats.S[model.n + 1 :, model.n + 1 :]) - np.sum(
            beta * stats.S[: model.n + 1, model.n + 1 :], 0
        )
        sigma2 = float(per_channel.max()) / max(stats.count - model.n - 1, 1.0)
        return self._finish(model, res, K_ls, ssr, ssr_ls, stats.sst(), sigma2, K_ls.size)

    def fit_gain(
        self, K: np.ndarray, A: np.ndarray, B: np.ndarray, T: np.ndarray | None = None
    ) -> InverseLQR:
        """Fit weights to a known gain ``K`` of :math:`\\dot x = A x + B F`, :math:`F = -K x`."""
        self._reset()
        self._check_params()
        A = np.asarray(A, dtype=float)
        n = A.shape[0] if A.ndim == 2 else -1
        A = check_shape("A", A, (n, n))
        m = np.shape(B)[1] if np.ndim(B) == 2 else -1
        B = check_shape("B", B, (n, m))
        K = check_shape("K", K, (m, n))
        T = np.eye(n) if T is None else check_shape("T", T, (n, n))
        model = LinearModel(
            A, B, T, tuple(f"x{i}" for i in range(n)), tuple(f"u{i}" for i in range(m))
        )
        res_fun = AffineResidual.__new__(AffineResidual)
        res_fun.K_ls, res_fun.Lc, res_fun.ssr_ls, res_fun.n_extra = K, np.eye(n), 0.0, 0
        res_fun.Wb = np.eye(n)
        res = self._solve(model, K, res_fun)
        mis = float(np.linalg.norm(res.K - K) ** 2)
        return self._finish(model, res, K, mis, 0.0, float(np.linalg.norm(K) ** 2), 0.0, K.size)

    def score(self, log) -> float:
        """:math:`R^2` of the fitted policy's forces on ``log`` (higher is better)."""
        self._check_fitted()
        if not hasattr(self, "reduced_"):
            raise NotFittedError(
                "this InverseLQR was fitted with fit_gain or fit_stats, without a log model; "
                "fit it on a log to score logs"
            )
        stats, _ = self._stats(log, fitted=True)
        if isinstance(stats, SRBStats):
            D = np.linalg.inv(self.H_F_[:3, :3])
            ssr = SRBResidual(stats, self.g_).ssr(self.P_[6:], self.g_, D)
        else:
            C = np.hstack([self.K_, -self.k_[:, None], np.eye(self.K_.shape[0])])
            ssr = float(np.trace(C @ stats.S @ C.T))
        return 1.0 - ssr / max(stats.sst(), 1e-300)

    # -- internals ------------------------------------------------------------------
    def _reset(self) -> None:
        for name in [k for k in vars(self) if k.endswith("_") and not k.startswith("_")]:
            delattr(self, name)

    def _check_params(self) -> None:
        if self.structure not in STRUCTURES:
            from invopt.errors import UnknownNameError

            raise UnknownNameError("reward structure", str(self.structure), STRUCTURES)
        if self.tau != "auto" and not (isinstance(self.tau, int | float) and self.tau > 0):
            raise ShapeError(
                f"tau must be 'auto' or a positive number of seconds, found {self.tau!r}"
            )
        if self.excitation not in EXCITATION:
            from invopt.errors import UnknownNameError

            raise UnknownNameError("excitation", str(self.excitation), EXCITATION)
        if not 0 < self.excitation_rtol < 1:
            raise ShapeError(
                f"excitation_rtol must lie in (0, 1), found {self.excitation_rtol!r}; "
                "1e-6 keeps directions with at least 1e-3 of the largest standard deviation"
            )

    def _check_fitted(self) -> None:
        if not hasattr(self, "weights_"):
            raise NotFittedError("this InverseLQR is not fitted yet; call fit(log) first")

    def _stats(self, log, fitted: bool = False):
        from invopt.log import Log, read_meta
        from invopt.streaming import stream

        if isinstance(log, Log):
            meta, source = log.meta, log.frame
        elif isinstance(log, str | Path):
            meta, source = read_meta(log), log
        else:
            raise ShapeError(f"expected a Log or a Parquet path, found {type(log).__name__}")
        if self.model == "srb":
            red = self.reduced_ if fitted else SRBModel.from_meta(meta)
        elif self.model == "joint":
            red = self.reduced_ if fitted else self._joint_model(meta, source)
        else:
            from invopt.errors import UnknownNameError

            raise UnknownNameError("model", str(self.model), ("srb", "joint"))
        self.reduced_ = red
        stats = stream(source, red, self.batch_size)
        return stats, (red if self.model == "srb" else red.linearise())

    def _joint_model(self, meta, source):
        from invopt.log import iter_batches
        from invopt.models import JointModel

        if self.pin_model is None:
            raise ShapeError("model='joint' needs pin_model (a pinocchio.Model of the robot)")
        cols = [f"q.{j}" for j in meta.joint_names]
        first = (
            source.head(self.batch_size)
            if hasattr(source, "head")
            else next(iter_batches(source, columns=cols, batch_size=self.batch_size))
        )
        q0 = first[cols].to_numpy(float).mean(0)
        return JointModel.from_pinocchio(self.pin_model, q0, meta.joint_names)

    def _fit_srb(self, stats: SRBStats, srb: SRBModel) -> InverseLQR:
        excitation_check(stats.zz, stats.count, MPC_STATE_NAMES)
        self.reduced_ = srb
        r_bar, c_bar, yaw = stats.nominal()
        lm = srb.linearise(r_bar, c_bar, yaw)
        res_fun = SRBResidual(stats, np.zeros(6))
        G, g, h, ssr_ls = regress_srb(res_fun, search_h=self.structure == "diagonal")
        res_fun.g0 = g
        D = np.kron(np.eye(len(srb.feet)), np.diag(1.0 / h))
        K_bar = D @ lm.B[6:].T @ G
        seed = h if self.structure == "diagonal" else None
        res = self._solve(lm, K_bar, res_fun, force_seed=seed)
        self.g_ = res.extra
        H3 = self._struct.H_F(res.theta)[:3, :3]
        ssr = res_fun.ssr(res.P[6:], res.extra, np.linalg.inv(H3))
        n_reg = 6 * (stats.n + 1) + (2 if self.structure == "diagonal" else 0)
        axes = res_fun.ssr_axes(stats, G, g, np.diag(1.0 / h))
        sigma2 = float(axes.max()) / max(stats.n_stance.sum() - n_reg / 3, 1.0)
        return self._finish(lm, res, K_bar, ssr, ssr_ls, stats.sst(), sigma2, n_reg)

    def _subspace(self, stats: AffineStats, model: LinearModel) -> ExcitedSubspace | None:
        """The excited subspace when the log leaves some direction unexcited and the
        ``excitation`` setting fits such logs; ``None`` for the full-rank path."""
        if self.excitation == "strict" or (self.excitation == "auto" and model.name != "joint"):
            return None
        sub = excited_subspace(stats.zz, stats.count, model.state_names, self.excitation_rtol)
        return None if sub.full else sub

    def _fit_subspace(self, stats: AffineStats, model: LinearModel, sub) -> InverseLQR:
        """Fit on the excited subspace (module docstring): regression on :math:`z`, SDP on
        the completed gain, refinement of :math:`K(H) W`, intervals of the linearised
        subspace output error normalised over the weights the data touch."""
        res_fun = AffineResidual(stats, sub)
        res = self._solve(model, complete_gain(model, res_fun.K_ls, sub), res_fun, sub.W)
        s, n, r = self._struct, model.n, sub.rank
        T = np.zeros((n + 1, r + 1))
        T[:n, :r], T[n, r] = sub.V, 1.0
        Szz, SzF = T.T @ stats.zz @ T, T.T @ stats.S[: n + 1, n + 1 :]
        beta = np.linalg.solve(Szz, SzF)
        per_channel = np.diag(stats.S[n + 1 :, n + 1 :]) - np.sum(beta * SzF, 0)
        sigma2 = float(per_channel.max()) / max(stats.count - r - 1, 1.0)
        L, eps, inert = subspace_identifiability(
            GainMap(model, s), res_fun, res.theta, res.tau, sigma2, self.interval_rtol
        )
        pX = len(s.state_terms)
        norm = np.array([np.trace(E) for E in s.force_basis]) * ~inert[pX:]
        if not norm.any():  # no force weight touched: keep trace H_F = m
            norm = np.array([np.trace(E) for E in s.force_basis])
        theta = res.theta * (norm.sum() / (norm @ res.theta[pX:]))
        P, K = care(model.A, model.B, model.T.T @ s.H_X(theta) @ model.T, s.H_F(theta), res.tau)
        res = _Result(theta, res.tau, P, K, res.extra)
        sdp = _sdp.WeightSDP(s, L.shape[0], norm)
        Pi = sub.W @ sub.V.T
        self.subspace_, self.unexcited_ = sub, list(sub.unexcited)
        self.K_regressed_ = res_fun.K_ls @ Pi + K @ (np.eye(n) - Pi)
        mx = stats.S[:n, n] / stats.count
        self.k_ = stats.S[n, n + 1 :] / stats.count + K @ mx
        rr = res_fun.Lc.T @ ((K - res_fun.K_ls) @ sub.W).T
        ssr_sub = res_fun.ssr_ls + float(np.sum(rr**2))
        self._finish(model, res, K, ssr_sub, res_fun.ssr_ls, stats.sst(), sigma2,
                     model.m * (r + 1), (L, eps, sdp))
        self.r2_excited_ = self.r2_
        self.r2_ = float(1.0 - stats.ssr(K) / max(stats.sst(), 1e-300))
        dropped = [t for t, i in zip(s.force_terms, inert[pX:], strict=True) if i]
        if dropped and norm.sum() < s.m:
            self.normalisation_ = (
                f"weights scaled so that the {int(norm.sum())} force weights the data "
                f"identify have mean 1 ({', '.join(dropped)} left out: not excited); state "
                "weights in the reported coordinates (SI units), all ratios to it"
            )
        return self

    def _tau_search(self, model, K, sdp, W=None) -> tuple[float | None, np.ndarray, float]:
        from scipy.optimize import minimize_scalar

        s = self._struct
        if self.tau != "auto":
            theta, r = sdp.solve(_sdp.stationarity_matrix(model, s, K, float(self.tau), W))
            return float(self.tau), theta, r

        def resid(log_tau: float) -> float:
            L = _sdp.stationarity_matrix(model, s, K, float(np.exp(log_tau)), W)
            return sdp.solve(L)[1]

        lo, hi = np.log(self.tau_bounds)
        grid = np.linspace(lo, hi, 13)
        vals = [resid(v) for v in grid]
        i = int(np.argmin(vals))
        a, b = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
        opt = minimize_scalar(resid, bounds=(a, b), method="bounded", options={"xatol": 1e-5})
        tau = float(np.exp(opt.x if opt.fun <= vals[i] else grid[i]))
        theta, r = sdp.solve(_sdp.stationarity_matrix(model, s, K, tau, W))
        return tau, theta, r

    def _solve(self, model: LinearModel, K: np.ndarray, res_fun, W=None,
               force_seed: np.ndarray | None = None) -> _Result:
        """Weights, tau and value of the gain ``K``: tau search with the weight SDP, then the
        output-error refinement (``force_seed``: the policy regression's per-axis force
        weights, a second refinement seed where the SDP's disagree, :func:`_regression_seed`)."""
        sg = model.state_groups or None
        fg = model.force_groups or None
        # the SRB policy statistics need force weights shared by the feet: its "full"
        # structure is a full H_X with a full 3x3 force block shared by the feet
        fk = "block" if (model.name == "srb" and self.structure == "full") else None
        s = make_structure(self.structure, model.state_names, model.force_names, sg, fg, fk)
        self._struct = s
        norm = None if W is None else _seed_norm(model, s, K, W, self.tau, self.tau_bounds)
        sdp = _sdp.WeightSDP(s, model.m * (model.n if W is None else W.shape[1]), norm)
        self._sdp = sdp
        tau, theta, _ = self._tau_search(model, K, sdp, W)
        seeds = [theta]
        h = force_seed
        if h is not None and s.nonnegative and len(s.force_terms) == len(h):
            f = theta[len(s.state_terms):] / max(theta[len(s.state_terms):].mean(), 1e-300)
            if not np.all((f > 0.1 * h) & (f < 10.0 * h)):  # the SDP and the regression
                # disagree on H_F by more than 10x (measured: a fz weight 500x too small)
                L = _sdp.stationarity_matrix(model, s, K, tau, W)
                seeds.append(_regression_seed(L, s, h))
        if s.nonnegative:  # log-parameters need room to move
            seeds = [np.maximum(th, 1e-3 * th.max()) for th in seeds]
        extra = res_fun.initial_extra()
        if self.refine:  # from each seed; the lowest output error wins
            runs = [self._refine(model, s, th, tau, extra, res_fun) for th in seeds]
            theta, tau, extra = min(runs, key=lambda run: run[3])[:3]
        else:
            theta = seeds[0]
        normalised = s.normalise(theta)
        extra = extra * (normalised[0] / theta[0])  # the affine term scales with P
        theta = normalised
        T = model.T
        P, Kf = care(model.A, model.B, T.T @ s.H_X(theta) @ T, s.H_F(theta), tau)
        return _Result(theta, tau, P, Kf, extra)

    def _refine(self, model, s: RewardStructure, theta, tau, extra, res_fun):
        gm = GainMap(model, s)
        p = s.n_params
        auto = self.tau == "auto"
        log_par = s.nonnegative
        tied = not isinstance(res_fun, SRBResidual) or _tied(s, model)
        if not tied:
            return theta, tau, extra, 0.0

        def unpack(x):
            # log-weights are kept within 9 decades of the largest (the CARE needs H_F > 0)
            th = np.exp(np.clip(x[:p], x[:p].max() - 20.7, 700.0)) if log_par else x[:p]
            t = float(np.exp(min(x[p], 700.0))) if auto else tau
            return th, t, x[p + int(auto) :]

        def fun(x):
            th, t, ex = unpack(x)
            P, K, dK, dKk, dP, dPk = gm.gain(th, t)
            chain = th if log_par else np.ones(p)
            if isinstance(res_fun, SRBResidual):
                H3 = s.H_F(th)[:3, :3]
                D = np.linalg.inv(H3)
                pX = len(s.state_terms)
                dD = [np.zeros((3, 3))] * pX + [-D @ E[:3, :3] @ D for E in s.force_basis]
                r, J, Jx = res_fun(P[6:], dP[:, 6:], ex, D, dD)
                Jt = res_fun(P[6:], dPk[None, 6:], ex, D, [np.zeros((3, 3))])[1]
            else:
                r, J, Jx = res_fun(K, dK, ex)
                Jt = res_fun(K, dKk[None], ex)[1]
            cols = [J * chain]
            if auto:
                cols.append(Jt * (-1.0 / t))
            cols.append(Jx)
            return r, np.hstack(cols)

        x0 = np.concatenate(
            [np.log(theta) if log_par else theta, [np.log(tau)] if auto else [], extra]
        )
        x, cost = levenberg_marquardt(fun, x0)
        th, t, ex = unpack(x)
        return th, t, ex, cost

    def _finish(
        self, model, res: _Result, K_data, ssr, ssr_ls, sst, sigma2, n_reg, ident=None
    ) -> InverseLQR:
        """Set the learned attributes. ``explained_`` tests the excess output error of the
        structured policy over the free regression (``n_reg`` parameters) against
        :math:`\\sigma^2 \\chi^2_{dof}` (mean + 5 sd), :math:`\\sigma^2` the largest per-channel
        residual variance of the regression (conservative under unequal channel noise)."""
        s = self._struct
        theta = res.theta
        self.model_, self.structure_ = model, s
        self.tau_, self.P_, self.K_ = res.tau, res.P, res.K
        self.H_X_, self.H_F_ = s.H_X(theta), s.H_F(theta)
        self.weights_ = s.as_dict(theta)
        self.normalisation_ = s.normalisation
        scale = np.maximum(np.abs(theta), 1e-3 * np.abs(theta).max())
        if ident is None:
            self.family_dimension_ = _sdp.family_dimension(
                _sdp.stationarity_matrix(model, s, res.K, res.tau)
            )
            L, sdp = _sdp.stationarity_matrix(model, s, K_data, res.tau), self._sdp
            theta_best, best = sdp.solve(L, scale)
            best = min(best, float(np.linalg.norm(L @ theta)))
            eps = best * (1 + self.interval_rtol)
        else:  # subspace fit: the linearised output error (see _fit_subspace)
            L, eps, sdp = ident
            self.family_dimension_ = _sdp.family_dimension(L)
            theta_best = theta
        eps = eps + self.interval_atol * np.linalg.norm(L * scale)
        # the intervals fix their thin directions at a point of the set: the estimate when
        # it lies in it, else the SDP's minimiser (the refined estimate minimises the output
        # error, which need not bring its stationarity residual within eps)
        inside = float(np.linalg.norm(L @ theta)) <= eps
        iv = sdp.intervals(L, eps, scale, theta if inside else theta_best)
        self.sdp_solves_ = dict(sdp.status_counts)
        if sdp is not self._sdp:
            for k, v in self._sdp.status_counts.items():
                self.sdp_solves_[k] = self.sdp_solves_.get(k, 0) + v
        if s.nonnegative:  # the thin-direction slack must not cross the cone
            iv = np.maximum(iv, 0.0)
        self.intervals_ = {
            t: (float(lo), float(hi)) for t, (lo, hi) in zip(s.terms, iv, strict=True)
        }
        excess = max(ssr - ssr_ls, 0.0)
        self.residual_ = float(np.sqrt(excess / max(sst - ssr_ls, 1e-300)))
        self.r2_ = float(1.0 - ssr / max(sst, 1e-300))
        n_fit = s.n_params - 1 + int(self.tau == "auto") + len(res.extra)
        dof = max(n_reg - n_fit, 1)
        self.explained_ = bool(
            excess <= sigma2 * (dof + 5 * np.sqrt(2 * dof)) + 1e-12 * max(sst - ssr_ls, 1e-300)
        )
        return self


def _preload_solvers() -> None:
    """Import the solvers' modules (cvxpy, scipy.linalg) in a background thread while
    the log streams: about 0.8 s of imports off a CLI fit's critical path."""
    import sys
    import threading

    def load() -> None:
        for name in ("scipy.linalg", "cvxpy"):
            if name not in sys.modules:
                __import__(name)

    threading.Thread(target=load, daemon=True).start()


def _regression_seed(L: np.ndarray, s: RewardStructure, h: np.ndarray) -> np.ndarray:
    """Second seed of the SRB refinement: the force weights of the policy regression
    (:func:`~invopt.inverse.policy.regress_srb`'s per-axis ``h``) and the state weights
    minimising the stationarity residual for them, a non-negative least squares
    :math:`\\min_{\\theta_X \\ge 0} \\|\\mathcal{L}_X \\theta_X + \\mathcal{L}_F h\\|`.

    The weight SDP alone can drift to a nearly singular :math:`H_F` when no reward of
    the class explains the gain well (an MPC's forces on base-state samples: its seed
    then gave a policy with r2 of -7 after refinement, this one 0.03); fixing the force
    weights at the regression's keeps :math:`H_F` where the data put it."""
    from scipy.optimize import nnls

    pX = len(s.state_terms)
    theta_x, _ = nnls(L[:, :pX], -L[:, pX:] @ h)
    return np.concatenate([theta_x, h])


def _seed_norm(model, s: RewardStructure, K, W, tau, bounds) -> np.ndarray:
    """Normalisation of the subspace SDP seed: force weights whose stationarity columns
    along ``W`` vanish (at the fixed tau, else the geometric mean of ``bounds``) are left
    out, or the SDP could put the whole trace on a weight the data never see."""
    t = float(tau) if tau != "auto" else float(np.sqrt(bounds[0] * bounds[1]))
    col = np.linalg.norm(_sdp.stationarity_matrix(model, s, K, t, W), axis=0)
    live = col[len(s.state_terms) :] > 1e-9 * max(col.max(), 1e-300)
    trace = np.array([np.trace(E) for E in s.force_basis])
    return trace * live if live.any() else trace


def _tied(s: RewardStructure, model: LinearModel) -> bool:
    """Whether :math:`H_F = I \\otimes H_3` for every basis term (SRB refinement valid)."""
    k = model.m // 3
    return all(np.allclose(E, np.kron(np.eye(k), E[:3, :3])) for E in s.force_basis)
