"""Swing-foot trajectories: smoothstep in x, y and a two-piece smoothstep apex in z.

With swing phase :math:`\\phi \\in [0, 1]`, swing duration :math:`T`, lift-off
point :math:`p_0`, touchdown point :math:`p_f`, apex height :math:`h` and lift fraction
:math:`\\lambda \\in [0, 1)` (the foot rises before it moves forward; 0: MIT's swing):

.. math::

    s(\\phi) = 3\\phi^2 - 2\\phi^3 ,\\qquad s'(\\phi) = 6\\phi (1 - \\phi) ,
    \\qquad u = \\mathrm{clip}\\left(\\frac{\\phi - \\lambda}{1 - \\lambda}, 0, 1\\right) ,

    p_{xy}(\\phi) = p_{0,xy} + s(u)\\,(p_{f,xy} - p_{0,xy}) ,

    p_z(\\phi) = \\begin{cases}
        p_{0,z} + s(2\\phi)\\, h & \\phi < 1/2 \\\\
        (p_{0,z} + h) + s(2\\phi - 1)\\,(p_{f,z} - p_{0,z} - h) & \\phi \\ge 1/2
    \\end{cases}

Velocities are the time derivatives, :math:`\\dot p = (dp/d\\phi) / T` (the
z pieces carry the extra factor 2 of their doubled phase, x and y the factor
:math:`1 / (1 - \\lambda)`). Everything is vectorised over legs: arrays of shape
``(4, 3)`` and ``(4,)`` (the apex height too).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from invopt.errors import ConfigError

__all__ = ["SwingConfig", "check_lift", "leg_inertias", "smoothstep", "swing_trajectory"]


@dataclasses.dataclass(frozen=True)
class SwingConfig:
    """Swing-leg trajectory and impedance.

    Attributes
    ----------
    height : float
        Apex height :math:`h` above the lift-off height, m (MIT: 0.06).
    lift : float
        Lift fraction :math:`\\lambda` in [0, 1): the share of the swing before the foot
        moves in x, y (0: x, y and z together, MIT's).
    kp : tuple of 3 floats
        Swing Cartesian stiffness in the body frame (x, y, z), N/m. MIT's
        Mini Cheetah uses (700, 700, 150); the defaults are these times about 1.7
        (rounded), close to the Go2/Mini-Cheetah mass ratio 16.1 / 9 = 1.79.
    kd : tuple of 3 floats
        Swing Cartesian damping, N s/m (MIT: 7 each; scaled likewise).
    stance_kd : tuple of 3 floats
        Stance damping on the foot velocity, N s/m (MIT: 7; scaled likewise).
    feedforward : bool
        Add the trajectory's acceleration times the leg's operational-space inertia at the
        nominal stance, :math:`\\Lambda = (J M_{leg}^{-1} J^T)^{-1}` (body frame, fixed
        base), to the swing force (Cheetah 3's swing feedforward; MIT's Mini Cheetah has
        none). Without it the soft z stiffness leaves the foot 4-7 cm off a fast swing.
    """

    height: float = 0.08
    lift: float = 0.0
    kp: tuple[float, float, float] = (1200.0, 1200.0, 250.0)
    kd: tuple[float, float, float] = (12.0, 12.0, 12.0)
    stance_kd: tuple[float, float, float] = (12.0, 12.0, 12.0)
    feedforward: bool = False


def check_lift(lift: float) -> float:
    """``lift`` as a float, or :class:`ConfigError` unless it lies in [0, 1)."""
    if not (isinstance(lift, int | float) and 0.0 <= lift < 1.0):
        raise ConfigError(f"swing.lift: expected a fraction in [0, 1), found {lift!r}",
                          key="swing.lift")
    return float(lift)


def smoothstep(phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:math:`s(\\phi) = 3\\phi^2 - 2\\phi^3` and :math:`s'(\\phi)` (``phi`` clipped to [0, 1])."""
    phi = np.minimum(np.maximum(phi, 0.0), 1.0)
    return phi * phi * (3.0 - 2.0 * phi), 6.0 * phi * (1.0 - phi)


def swing_trajectory(
    p0: np.ndarray, pf: np.ndarray, phase: np.ndarray, duration: float | np.ndarray,
    height: float | np.ndarray, lift: float | np.ndarray = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Desired foot position and velocity along the swing.

    Parameters
    ----------
    p0, pf : ndarray (..., 3)
        Lift-off and touchdown points, m.
    phase : ndarray (...)
        Swing phase in [0, 1] (clipped).
    duration : float or ndarray (...)
        Swing duration :math:`T`, s, positive.
    height : float or ndarray (...)
        Apex height :math:`h`, m.
    lift : float or ndarray (...)
        Lift fraction :math:`\\lambda` in [0, 1).

    Returns
    -------
    p_des, v_des : ndarray (..., 3)
        Position (m) and velocity (m/s).

    Raises
    ------
    ConfigError
        If a duration is not positive or the lift fraction not in [0, 1).
    """
    duration = np.asarray(duration, dtype=float)
    if not (duration > 0).all():
        raise ConfigError(
            f"swing duration must be positive (s), found {duration}; check the gait's "
            "stance duration (a stance of 10 segments has no swing)",
            key="swing.duration",
        )
    lift = np.asarray(lift, float)
    if not ((lift >= 0.0) & (lift < 1.0)).all():
        check_lift(float(lift.ravel()[np.argmax((lift < 0) | (lift >= 1))]))
    shape = np.broadcast_shapes(np.shape(p0), np.shape(pf), (*np.shape(phase), 3),
                                (*duration.shape, 3))
    p0 = np.broadcast_to(np.asarray(p0, float), shape)
    d = np.broadcast_to(np.asarray(pf, float), shape) - p0
    phase = np.broadcast_to(np.asarray(phase, float), shape[:-1])
    T = np.broadcast_to(duration, shape[:-1])
    height = np.broadcast_to(np.asarray(height, float), shape[:-1])
    lift = np.broadcast_to(lift, shape[:-1])
    s, ds = smoothstep((phase - lift) / (1.0 - lift))
    first = phase < 0.5  # z: rises by h from p0_z, then falls from p0_z + h to pf_z
    sz, dsz = smoothstep(np.where(first, 2.0 * phase, 2.0 * phase - 1.0))
    span = np.where(first, height, d[..., 2] - height)
    p = p0 + s[..., None] * d
    p[..., 2] = np.where(first, p0[..., 2], p0[..., 2] + height) + sz * span
    v = (ds / ((1.0 - lift) * T))[..., None] * d
    v[..., 2] = 2.0 * dsz * span / T
    return p, v


def leg_inertias(robot: Any) -> np.ndarray:
    """Operational-space inertias of the feet at the nominal stance, body frame, (4, 3, 3),
    kg: :math:`\\Lambda_i = (J_i M_{ii}^{-1} J_i^T)^{-1}` with :math:`M_{ii}` leg ``i``'s
    joint block of Pinocchio's mass matrix and :math:`J_i` its foot Jacobian (the base
    fixed; at the standing state the body frame is the world's)."""
    import pinocchio

    rest = robot.standing_state()
    kin = robot.kinematics(rest)
    M = pinocchio.crba(robot.pin_model, robot.pin_model.createData(), kin.q_pin)
    M = 0.5 * (M + M.T)
    v = np.asarray(robot.pin_v_idx).reshape(4, 3)
    out = np.empty((4, 3, 3))
    for i in range(4):
        J = kin.J_leg_w[i]
        out[i] = np.linalg.inv(J @ np.linalg.solve(M[np.ix_(v[i], v[i])], J.T))
    return out
