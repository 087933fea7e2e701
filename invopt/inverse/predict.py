"""Forces of a fitted inverse LQR on a log's samples (``InverseLQR.predict``).

SRB: the Q-gradient policy on stance feet, :math:`f_f = H_3^{-1} B_f^T (g - G e)`,
:math:`B_f^T w = (w_L \\times r_f, w_P)`; constant B: :math:`F = -K x + k`, states in
the model's coordinates exactly as the fit forms them.
"""

from __future__ import annotations

import numpy as np

__all__ = ["logged_forces", "policy_forces", "samples_of"]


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
    if est.model_.name == "srb":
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
