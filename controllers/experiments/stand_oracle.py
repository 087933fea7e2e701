"""The stands' configured gains as an oracle for the joint-space fit.

A stand's feedback is known: the position stand (:mod:`controllers.joint_pd`) applies
:math:`\\tau = K_p (q_s - q) - K_d \\dot q + \\tau_{ff}`; the impedance stand
(:mod:`controllers.leg`) a Cartesian law whose joint-space linearisation at the stand
pose is, per leg with foot Jacobian :math:`J`,

.. math::

    K_q = J^T K_{p,c} J + K_{p,j} ,\\qquad K_{\\dot q} = J^T K_{d,c} J + K_{d,j} .

In the joint model's coordinates :math:`x = (q - q_0,\\; p = M \\dot q)`
(:class:`invopt.models.JointModel`) the configured gain is
:math:`K = [K_q,\\; K_{\\dot q} M^{-1}]`. Two checks follow (:func:`gain_oracle`):

* the gain regressed from the log against :math:`K` on the directions the log excites
  (:math:`W`, the excited subspace's basis): :math:`\\lVert (\\hat K - K) W \\rVert_F /
  \\lVert K W \\rVert_F`;
* ``fit_gain`` of :math:`K` (:meth:`invopt.inverse.estimator.InverseLQR.fit_gain`): whether
  the configured gain is an LQR gain of the class at all, and its misfit.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["STANDS", "configured_gain", "gain_oracle", "standing_rows"]

STANDS = ("position", "impedance")


def configured_gain(robot: Any, controller: str, config: Any,
                    joint_names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """``(K_q, K_dq)`` (12, 12) of a stand's configured feedback, in ``joint_names`` order."""
    from invopt.errors import ConfigError

    if controller not in STANDS:
        raise ConfigError(f"configured_gain: expected a stand ({', '.join(STANDS)}), found "
                          f"{controller!r}", key="controller")
    n = len(robot.joint_names)
    Kq, Kd = np.zeros((n, n)), np.zeros((n, n))
    if controller == "position":
        Kq[:] = np.diag([config.kp[i % 3] for i in range(n)])
        Kd[:] = np.diag([config.kd[i % 3] for i in range(n)])
    else:
        J = robot.leg_jacobians(robot.standing_state())
        for leg in range(len(J)):
            s = slice(3 * leg, 3 * leg + 3)
            Kq[s, s] = J[leg].T @ np.diag(config.kp_cart) @ J[leg] + np.diag(config.kp_joint)
            Kd[s, s] = J[leg].T @ np.diag(config.kd_cart) @ J[leg] + np.diag(config.kd_joint)
    order = [list(robot.joint_names).index(j) for j in joint_names]
    return Kq[np.ix_(order, order)], Kd[np.ix_(order, order)]


def standing_rows(log: Any, config: Any, margin: float = 0.5) -> np.ndarray:
    """Rows of a stand's log after its timed stand-up (``stand_up_time + margin``): the
    stand-up follows a moving target, not a feedback of the state."""
    t = log.t
    return t >= t[0] + float(getattr(config, "stand_up_time", 0.0)) + margin


def gain_oracle(est: Any, robot: Any, controller: str, config: Any) -> dict[str, Any]:
    """The two checks of the module docstring for a fitted joint-space ``est``."""
    from invopt.inverse.estimator import InverseLQR

    jm = est.reduced_
    Kq, Kd = configured_gain(robot, controller, config, tuple(jm.joint_names))
    K = np.hstack([Kq, Kd @ np.linalg.inv(jm.M)])
    K_fit = getattr(est, "K_regressed_", None)
    K_fit = est.K_ if K_fit is None else K_fit
    sub = getattr(est, "subspace_", None)
    W = np.eye(K.shape[1]) if sub is None else sub.W
    err = float(np.linalg.norm((K_fit - K) @ W) / max(np.linalg.norm(K @ W), 1e-300))
    oracle = InverseLQR(structure=est.structure).fit_gain(K, est.model_.A, est.model_.B)
    return {"gain_error_excited": err, "excited_rank": int(W.shape[1]),
            "oracle_misfit": float(oracle.residual_), "oracle_explained": bool(oracle.explained_),
            "oracle_verdict": oracle.verdict_,
            "kp_diag": np.diag(Kq).tolist(), "kd_diag": np.diag(Kd).tolist()}


def oracle_sentence(g: dict[str, Any], controller: str) -> str:
    """The verdict's sentence on the configured gain."""
    within = "matches" if g["gain_error_excited"] <= 0.1 else "differs from"
    return (f"Configured gain as oracle: the gain regressed from the log {within} the "
            f"{controller} stand's configured joint-space gain by "
            f"{100 * g['gain_error_excited']:.1f} % (relative, on the {g['excited_rank']} state "
            f"directions the log excites); the configured gain itself is "
            f"{'an' if g['oracle_explained'] else 'not exactly an'} LQR gain of the class "
            f"(fit_gain misfit {100 * g['oracle_misfit']:.1f} %).")
