"""What a fitted ``InverseLQR`` says about a log: reproduced forces, returns, gains.

Helpers of :mod:`controllers.experiments.scoring` that need the fitted estimator and a log but no
simulation (``invopt.inverse`` is used as it is, not changed):

* :func:`samples`: per-tick state errors :math:`e` and forces :math:`F` in the model's
  coordinates, exactly as the fit forms them (:meth:`invopt.models.SRBModel.samples`,
  :meth:`invopt.models.JointModel.samples`);
* :func:`reproduced`: the fitted policy's forces, SRB
  :math:`f_f = H_3^{-1} B_f^T (g - G e)` on stance feet, joint space
  :math:`\\tau = -K e + k`;
* :func:`recovered_return`: the discounted return of a log under the recovered reward
  (:func:`invopt.score.discounted_return` with :math:`H_X = T^T W T` in model
  coordinates);
* :func:`regressed_gain`: the logged controller's own linear gain on the linearised
  model, the least-squares policy of the fit's first step (SRB:
  :math:`\\bar K = D \\bar B^T G` from :func:`invopt.inverse.policy.regress_srb`; joint
  space: the affine regression :math:`F = -K x + k`), for the analytic optimality gap.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from invopt.log import Log

__all__ = ["Samples", "recovered_return", "regressed_gain", "reproduced", "samples"]


@dataclasses.dataclass(frozen=True, eq=False)
class Samples:
    """``t`` (N,), ``e`` (N, n) model-coordinate errors, ``F`` (N, m) forces (swing rows
    zero), ``rho`` (N, 4, 4) contact-masked lever arms (SRB only), ``contact`` (N, 4)."""

    t: np.ndarray
    e: np.ndarray
    F: np.ndarray
    rho: np.ndarray | None = None
    contact: np.ndarray | None = None


def samples(est: Any, log: Log) -> Samples:
    """Errors and forces of ``log`` in the coordinates of the fitted model of ``est``."""
    red = est.reduced_
    if est.model_.name == "srb":
        s = red.samples(log.frame)
        return Samples(log.t, s.e, s.F.reshape(len(log), -1), s.rho, s.contact)
    e, tau = red.samples(log.frame)
    return Samples(log.t, e, tau)


def reproduced(est: Any, s: Samples) -> np.ndarray:
    """The fitted policy's forces for the samples ``s``: (N, 4, 3) SRB, (N, n_j) joints."""
    return est.predict_samples(s.e, s.rho, s.contact)


def reward_matrices(est: Any) -> tuple[np.ndarray, np.ndarray]:
    """:math:`H_X` in model coordinates (:math:`T^T W T`) and :math:`H_F`."""
    T = est.model_.T
    return T.T @ np.asarray(est.H_X_) @ T, np.asarray(est.H_F_)


def recovered_return(est: Any, s: Samples, t_end: float | None = None) -> float:
    """Discounted return of the samples under the recovered reward, up to ``t_end``."""
    from invopt.score import discounted_return

    keep = np.ones(len(s.t), bool) if t_end is None else s.t <= t_end + 1e-9
    H_X, H_F = reward_matrices(est)
    return discounted_return(s.t[keep], s.e[keep], s.F[keep], H_X, H_F, est.tau_)


def regressed_gain(est: Any, log: Log) -> np.ndarray:
    """The least-squares gain :math:`K` (m, n) of the logged controller on ``est.model_``."""
    return est.regressed_gain(log)
