"""Static ground reactions: the foot forces that hold a robot still.

Shared by the joint PD stand-up (:mod:`controllers.joint_pd`) and the leg controller
(:mod:`controllers.leg`) as their gravity feed-forward.
"""

from __future__ import annotations

import numpy as np

from invopt.rotations import GRAVITY

__all__ = ["static_foot_forces"]


def static_foot_forces(
    foot_pos_w: np.ndarray, com_w: np.ndarray, mass: float, contact: np.ndarray | None = None
) -> np.ndarray:
    """Vertical ground reactions that hold the robot still, world frame, (4, 3).

    The least-norm :math:`f_z` with :math:`\\sum_i f_{z,i} = m g` and zero moment about
    the CoM, :math:`\\sum_i f_{z,i} (x_i - c_x) = \\sum_i f_{z,i} (y_i - c_y) = 0`, over the
    feet in contact (all by default):
    :math:`f_z = A^T (A A^T)^{+} b` with :math:`A = [1; x - c_x; y - c_y]`, :math:`b = (m g, 0, 0)`.
    With fewer than three feet the moment rows are dropped (equal shares).
    """
    contact = np.ones(4, bool) if contact is None else np.asarray(contact, bool)
    out = np.zeros((4, 3))
    idx = np.flatnonzero(contact)
    if idx.size == 0:
        return out
    d = foot_pos_w[idx, :2] - np.asarray(com_w)[:2]
    A = np.vstack([np.ones(idx.size), d.T]) if idx.size >= 3 else np.ones((1, idx.size))
    b = np.zeros(A.shape[0])
    b[0] = mass * GRAVITY
    G = A @ A.T
    try:
        y = np.linalg.solve(G, b)
    except np.linalg.LinAlgError:  # feet collinear with the CoM projection
        y = np.linalg.lstsq(G, b, rcond=None)[0]
    out[idx, 2] = A.T @ y
    return out
