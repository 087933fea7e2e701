"""Swing-foot trajectories: smoothstep in x, y and a two-piece smoothstep apex in z.

With swing phase :math:`\\phi \\in [0, 1]`, swing duration :math:`T`, lift-off
point :math:`p_0`, touchdown point :math:`p_f` and apex height :math:`h`:

.. math::

    s(\\phi) = 3\\phi^2 - 2\\phi^3 ,\\qquad s'(\\phi) = 6\\phi (1 - \\phi) ,

    p_{xy}(\\phi) = p_{0,xy} + s(\\phi)\\,(p_{f,xy} - p_{0,xy}) ,

    p_z(\\phi) = \\begin{cases}
        p_{0,z} + s(2\\phi)\\, h & \\phi < 1/2 \\\\
        (p_{0,z} + h) + s(2\\phi - 1)\\,(p_{f,z} - p_{0,z} - h) & \\phi \\ge 1/2
    \\end{cases}

Velocities are the time derivatives, :math:`\\dot p = (dp/d\\phi) / T` (the
z pieces carry the extra factor 2 of their doubled phase). Everything is
vectorised over legs: arrays of shape ``(4, 3)`` and ``(4,)``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from invopt.errors import ConfigError

__all__ = ["SwingConfig", "smoothstep", "swing_trajectory"]


@dataclasses.dataclass(frozen=True)
class SwingConfig:
    """Swing-leg trajectory and impedance.

    Attributes
    ----------
    height : float
        Apex height :math:`h` above the lift-off height, m (MIT: 0.06).
    kp : tuple of 3 floats
        Swing Cartesian stiffness in the body frame (x, y, z), N/m. MIT's
        Mini Cheetah uses (700, 700, 150); the defaults are these times about 1.7
        (rounded), close to the Go2/Mini-Cheetah mass ratio 16.1 / 9 = 1.79.
    kd : tuple of 3 floats
        Swing Cartesian damping, N s/m (MIT: 7 each; scaled likewise).
    stance_kd : tuple of 3 floats
        Stance damping on the foot velocity, N s/m (MIT: 7; scaled likewise).
    """

    height: float = 0.08
    kp: tuple[float, float, float] = (1200.0, 1200.0, 250.0)
    kd: tuple[float, float, float] = (12.0, 12.0, 12.0)
    stance_kd: tuple[float, float, float] = (12.0, 12.0, 12.0)


def smoothstep(phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:math:`s(\\phi) = 3\\phi^2 - 2\\phi^3` and :math:`s'(\\phi)` (``phi`` clipped to [0, 1])."""
    phi = np.minimum(np.maximum(phi, 0.0), 1.0)
    return phi * phi * (3.0 - 2.0 * phi), 6.0 * phi * (1.0 - phi)


def swing_trajectory(
    p0: np.ndarray, pf: np.ndarray, phase: np.ndarray, duration: float | np.ndarray,
    height: float,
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
    height : float
        Apex height :math:`h`, m.

    Returns
    -------
    p_des, v_des : ndarray (..., 3)
        Position (m) and velocity (m/s).

    Raises
    ------
    ConfigError
        If a duration is not positive.
    """
    duration = np.asarray(duration, dtype=float)
    if not (duration > 0).all():
        raise ConfigError(
            f"swing duration must be positive (s), found {duration}; check the gait's "
            "stance duration (a stance of 10 segments has no swing)",
            key="swing.duration",
        )
    shape = np.broadcast_shapes(np.shape(p0), np.shape(pf), (*np.shape(phase), 3),
                                (*duration.shape, 3))
    p0 = np.broadcast_to(np.asarray(p0, float), shape)
    d = np.broadcast_to(np.asarray(pf, float), shape) - p0
    phase = np.broadcast_to(np.asarray(phase, float), shape[:-1])
    T = np.broadcast_to(duration, shape[:-1])
    s, ds = smoothstep(phase)
    first = phase < 0.5  # z: rises by h from p0_z, then falls from p0_z + h to pf_z
    sz, dsz = smoothstep(np.where(first, 2.0 * phase, 2.0 * phase - 1.0))
    span = np.where(first, height, d[..., 2] - height)
    p = p0 + s[..., None] * d
    p[..., 2] = np.where(first, p0[..., 2], p0[..., 2] + height) + sz * span
    v = (ds / T)[..., None] * d
    v[..., 2] = 2.0 * dsz * span / T
    return p, v
