"""Forces of a fitted inverse LQR on a log's samples (``InverseLQR.predict``).

SRB: the Q-gradient policy on stance feet, :math:`f_f = H_3^{-1} B_f^T (g - G e)`,
:math:`B_f^T w = (w_L \\times r_f, w_P)`; constant B: :math:`F = -K x + k`, states in
the model's coordinates exactly as the fit forms them.
"""

from __future__ import annotations

import numpy as np

__all__ = ["logged_forces", "policy_forces", "regressed_gain", "sample_forces", "samples_of"]


def samples_of(est, log):
    """``(e, F, rho, contact)`` of a log in the fitted model's coordinates (SRB), or
    ``(x, F, None, None)`` (constant B)."""
    from invopt.log import Log

    if not isinstance(log, Log):
        log = Log.read(log)
    red = est.reduced_
    if est.model_.name == "srb":
        s = red.samples(log.frame)
        return s.e, s.F, s.rho, s.contact
    x, F = red.samples(log.frame)
    return x, F, None, None


def policy_forces(est, log) -> np.ndarray:
    """(N, n_feet, 3) ground-reaction forces (SRB), else (N, m)."""
    e, _, rho, contact = samples_of(est, log)
    return sample_forces(est, e, rho, contact)


def sample_forces(est, e: np.ndarray, rho: np.ndarray | None = None,
                  contact: np.ndarray | None = None) -> np.ndarray:
    """The fitted policy's forces for samples in the model's coordinates: errors ``e``
    (N, 12), foot offsets ``rho`` (N, n_feet, 4) and ``contact`` (N, n_feet) for the SRB
    (-> (N, n_feet, 3)); states ``e`` (N, n) otherwise (-> (N, m))."""
    if est.model_.name == "srb":
        if rho is None or contact is None:
            from invopt.errors import ShapeError

            raise ShapeError("the SRB policy needs the samples' foot offsets rho and contact")
        G, g = np.asarray(est.P_)[6:], np.asarray(est.g_)
        D = np.linalg.inv(np.asarray(est.H_F_)[:3, :3])
        w = g - e @ G.T  # (N, 6)
        r = rho[..., :3]
        f = np.cross(w[:, None, :3], r) + w[:, None, 3:]
        return (f @ D.T) * contact[..., None]
    return -e @ np.asarray(est.K_).T + np.asarray(est.k_)


def logged_forces(est, log) -> tuple[np.ndarray, np.ndarray]:
    """The logged forces in the same shape and the mask of the samples that count
    (stance feet for the SRB, every row otherwise)."""
    _, F, _, contact = samples_of(est, log)
    if est.model_.name == "srb":
        return F.reshape(len(F), -1, 3), np.asarray(contact, bool)
    return F, np.ones(len(F), bool)


def regressed_gain(est, log) -> np.ndarray:
    """The least-squares gain :math:`K` (m, n) of the logged controller on the fitted
    model (``est.model_``): the plain policy regression the fit's weights explain."""
    from invopt.log import Log
    from invopt.streaming import stream

    if not isinstance(log, Log):
        log = Log.read(log)
    stats = stream(log.frame, est.reduced_)
    if est.model_.name == "srb":
        from invopt.inverse.policy import regress_srb
        from invopt.inverse.refine import SRBResidual

        G, _, h, _ = regress_srb(SRBResidual(stats, np.zeros(6)), search_h=True)
        D = np.kron(np.eye(len(est.reduced_.feet)), np.diag(1.0 / h))
        return D @ est.model_.B[6:].T @ G
    K, _, _ = stats.regress()
    return np.asarray(K)
