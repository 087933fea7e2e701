"""Raibert-style footholds with MIT's velocity-error and centripetal terms.

For leg :math:`i` with hip position :math:`h_i` in the body frame (plus a
lateral offset :math:`\\pm 0.065` m outward, scaled to the robot), yaw rate
command :math:`\\dot\\psi_d`, stance time :math:`T_s` and remaining swing time
:math:`T_{sw}`, the foothold in the world frame is

.. math::

    p_i = p_{base} + R\\,(R_z(\\dot\\psi_d T_s / 2)\\, h_i + v_d^b\\, T_{sw})
          + \\mathrm{clip}(\\Delta, -\\Delta_{max}, \\Delta_{max}) ,

    \\Delta_x = \\tfrac12 v_x T_s + k_v (v_x - v_{d,x})
                + \\tfrac{z}{2 g}\\, v_y \\dot\\psi_d ,\\qquad
    \\Delta_y = \\tfrac12 v_y T_s + k_v (v_y - v_{d,y})
                - \\tfrac{z}{2 g}\\, v_x \\dot\\psi_d ,

with the measured world velocity :math:`v`, commanded world velocity
:math:`v_d`, base height :math:`z`, :math:`k_v = 0.03` s and
:math:`\\Delta_{max} = 0.3` m (MIT's numbers; MIT multiplies the lateral
stance term by an extra dtMPC factor, which this implementation does not copy).
The foothold height is the ground height (0 on flat ground).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from invopt.rotations import GRAVITY

__all__ = ["FootstepConfig", "raibert_footholds"]


@dataclasses.dataclass(frozen=True)
class FootstepConfig:
    """Foothold heuristic parameters.

    Attributes
    ----------
    lateral_offset : float
        Outward shift of the hip point, m. MIT adds 0.065 m to the ab/ad joint of the
        Mini Cheetah, which puts the foothold under the thigh (its ab/ad link is 0.062 m).
        The stack's hip points are the feet at the nominal stance, already under the
        thigh, so the default is 0.
    k_vel : float
        Velocity-error gain :math:`k_v`, s (MIT: 0.03).
    max_offset : float
        Clip :math:`\\Delta_{max}` of the Raibert correction, m (MIT: 0.3).
    ground_height : float
        Foothold height, m.
    """

    lateral_offset: float = 0.0
    k_vel: float = 0.03
    max_offset: float = 0.3
    ground_height: float = 0.0


def raibert_footholds(
    base_pos_w: np.ndarray,
    R_wb: np.ndarray,
    hips_b: np.ndarray,
    v_w: np.ndarray,
    v_des_w: np.ndarray,
    yaw_rate_des: float,
    stance_time: float,
    swing_remaining: np.ndarray,
    config: FootstepConfig | None = None,
) -> np.ndarray:
    """Footholds of the four legs, world frame, shape (4, 3), m.

    Parameters
    ----------
    base_pos_w : ndarray (3,)
        Base position, world, m.
    R_wb : ndarray (3, 3)
        Base orientation (body to world).
    hips_b : ndarray (4, 3)
        Hip positions in the body frame, m (legs FR, FL, HR, HL; y > 0 is left).
    v_w, v_des_w : ndarray (3,)
        Measured and commanded base velocity, world, m/s.
    yaw_rate_des : float
        Commanded yaw rate, rad/s.
    stance_time : float
        Stance duration :math:`T_s`, s.
    swing_remaining : ndarray (4,)
        Remaining swing time per leg, s.
    config : FootstepConfig, optional
        Gains and clip (default :class:`FootstepConfig`).
    """
    config = FootstepConfig() if config is None else config
    # Four legs in Python floats (a fraction of the cost of ~20 small array operations)
    (r00, r01, r02), (r10, r11, r12), (r20, r21, _) = np.asarray(R_wb, float).tolist()
    bx, by, bz = np.asarray(base_pos_w, float).tolist()
    vx, vy, _ = np.asarray(v_w, float).tolist()
    dvx, dvy, dvz = np.asarray(v_des_w, float).tolist()
    ub = dvx * r00 + dvy * r10 + dvz * r20  # v_des in the body frame (R^T v_des), z dropped
    vb = dvx * r01 + dvy * r11 + dvz * r21
    angle = 0.5 * yaw_rate_des * stance_time
    c, s = math.cos(angle), math.sin(angle)
    k, kv, w, m = 0.5 * bz / GRAVITY, config.k_vel, yaw_rate_des, config.max_offset
    dx = 0.5 * vx * stance_time + kv * (vx - dvx) + k * vy * w
    dy = 0.5 * vy * stance_time + kv * (vy - dvy) - k * vx * w
    dx, dy, off = min(max(dx, -m), m), min(max(dy, -m), m), config.lateral_offset
    out = []
    for (hx, hy, hz), t in zip(np.asarray(hips_b, float).tolist(),
                               np.asarray(swing_remaining, float).tolist(), strict=True):
        hy += off if hy > 0.0 else -off if hy < 0.0 else 0.0  # outward: sign of y
        lx, ly = c * hx - s * hy + t * ub, s * hx + c * hy + t * vb  # R_z h + v_des^b t
        out.append((bx + r00 * lx + r01 * ly + r02 * hz + dx,
                    by + r10 * lx + r11 * ly + r12 * hz + dy, config.ground_height))
    return np.array(out)
