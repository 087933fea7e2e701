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

__all__ = ["SwingConfig", "smoothstep", "swing_point", "swing_trajectory"]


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
    p0 = np.asarray(p0, float)
    pf = np.asarray(pf, float)
    phase = np.asarray(phase, float)
    if p0.shape == pf.shape and p0.shape[:-1] == phase.shape and duration.ndim == 0:
        shape = p0.shape  # the stack's case: (4, 3), (4, 3), (4,), scalar
        T = duration.item()
        rows = [swing_point(a, b, phi, T, height) for a, b, phi in zip(
            p0.reshape(-1, 3).tolist(), pf.reshape(-1, 3).tolist(),
            phase.reshape(-1).tolist(), strict=True)]
    else:
        shape = np.broadcast_shapes(p0.shape, pf.shape, (*phase.shape, 3),
                                    (*duration.shape, 3))
        rows = [swing_point(a, b, phi, T, height) for a, b, phi, T in zip(
            np.broadcast_to(p0, shape).reshape(-1, 3).tolist(),
            np.broadcast_to(pf, shape).reshape(-1, 3).tolist(),
            np.broadcast_to(phase, shape[:-1]).reshape(-1).tolist(),
            np.broadcast_to(duration, shape[:-1]).reshape(-1).tolist(), strict=True)]
    # a few legs per call: Python floats per row beat whole-array NumPy operations
    out = np.array(rows).reshape(-1, 6)
    return out[:, :3].reshape(shape), out[:, 3:].reshape(shape)


def swing_point(p0: list[float], pf: list[float], phi: float, T: float, h: float
                ) -> tuple[float, float, float, float, float, float]:
    """:func:`swing_trajectory` of one foot in Python floats: ``(p_des, v_des)`` flattened.

    ``p0``, ``pf`` are 3 floats (m), ``phi`` the phase, ``T`` > 0 the duration (s, not
    checked here), ``h`` the apex height (m).
    """
    h = float(h)
    x = min(max(phi, 0.0), 1.0)  # smoothstep in Python floats, inlined (two per leg)
    s, ds = x * x * (3.0 - 2.0 * x), 6.0 * x * (1.0 - x)
    dx, dy, dz = pf[0] - p0[0], pf[1] - p0[1], pf[2] - p0[2]
    rate = ds / T
    # z: first half rises by h from p0_z, second half falls from p0_z + h to pf_z.
    if phi < 0.5:
        x = min(max(2.0 * phi, 0.0), 1.0)
        base, span = p0[2], h
    else:
        x = min(max(2.0 * phi - 1.0, 0.0), 1.0)
        base, span = p0[2] + h, dz - h
    sz, dsz = x * x * (3.0 - 2.0 * x), 6.0 * x * (1.0 - x)
    return (p0[0] + s * dx, p0[1] + s * dy, base + sz * span,
            rate * dx, rate * dy, 2.0 * dsz * span / T)
