"""The inverse LQR of the single rigid body from a log (ground-reaction forces).

Steps of :class:`~invopt.inverse.estimator.InverseLQR` for
:class:`~invopt.stats.SRBStats`: the policy regression
(:func:`invopt.inverse.policy.regress_srb`) gives the free Q-gradient policy, its
per-axis residual variances (the whitening) and the linearised gain that seeds the
weight SDP; then the pipeline of :mod:`invopt.inverse.pipeline` and the held-out
verdict, whose free model is that regression.
"""

from __future__ import annotations

import numpy as np

from invopt.excitation import excitation_check
from invopt.inverse.objective import NOISE_FLOOR, GainFamily, SRBObjective
from invopt.inverse.pipeline import Problem
from invopt.inverse.policy import regress_srb
from invopt.inverse.refine import SRBResidual
from invopt.inverse.verdict import heldout_srb
from invopt.models import MPC_STATE_NAMES, SRBModel

__all__ = ["fit_srb"]


def fit_srb(est, blocked, srb: SRBModel):
    """Fit ``est`` (an InverseLQR) to per-block SRB statistics; returns ``est``."""
    stats = blocked.total()
    excitation_check(stats.zz, stats.count, MPC_STATE_NAMES)
    est.reduced_ = srb
    r_bar, c_bar, yaw = stats.nominal()
    lm = srb.linearise(r_bar, c_bar, yaw)
    res = SRBResidual(stats, np.zeros(6))
    G, g, h, _ = regress_srb(res, search_h=est.structure == "diagonal")
    n_reg = 6 * (stats.n + 1) + (2 if est.structure == "diagonal" else 0)
    axes = res.ssr_axes(stats, G, g, np.diag(1.0 / h))
    var = axes / max(float(stats.n_stance.sum()) - n_reg / 3, 1.0)
    spread = np.sum(stats.FF - stats.SF**2 / np.maximum(stats.n_stance, 1.0)[:, None], 0)
    sig = spread / max(float(stats.n_stance.sum()), 1.0)  # per-axis force variance
    sig = np.maximum(sig, 1e-12 * max(float(sig.max()), 1e-300))
    sigma2 = max(float(np.mean(var / sig)), NOISE_FLOOR)  # as objective.whitening
    w = 1.0 / np.sqrt(sig * sigma2)
    D = np.kron(np.eye(len(srb.feet)), np.diag(1.0 / h))
    K_bar = D @ lm.B[6:].T @ G
    s = est._make_structure(lm)
    obj = SRBObjective(blocked, w, g, s)
    seed = h if est.structure == "diagonal" else None
    sol = est._solve(Problem(lm, s, obj, K_bar, g, force_seed=seed))
    est._finish(lm, s, sol, n_data=stats.count)
    est.g_ = sol.extra
    D3 = np.linalg.inv(s.H_F(sol.theta)[:3, :3])
    est.r2_ = float(1.0 - res.ssr(sol.P[6:], sol.extra, D3) / max(stats.sst(), 1e-300))
    held = heldout_srb(blocked, w, s, GainFamily(lm, s, obj.p_rows), sol.theta, sol.kappa,
                       sol.extra, est.folds, est.explained_tol)
    est.heldout_ = held
    est.r2_heldout_ = held.r2_class
    est.residual_ = held.rho
    est.explained_ = held.explained
    est.verdict_ = ("explained by the class: " if held.explained
                    else "not explained by the class: ") + held.describe()
    est.certificate_ = None
    est._boundary()
    return est
