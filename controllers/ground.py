"""Ground-plane estimate from the feet: blind terrain adaptation of the locomotion stack.

The ground under the robot is modelled as the plane :math:`z = a + b x + c y` (world)
through the points where the feet stand: the current position of a stance foot and the
lift-off point of a swing foot, minus the foot radius. Each update (every MPC solve)
takes the least-squares plane of those four points and moves the estimate a fraction
:math:`\\beta` towards it,

.. math::

    \\theta \\leftarrow \\theta + \\beta\\,(\\hat\\theta - \\theta) ,\\qquad
    \\hat\\theta = \\arg\\min_\\theta \\sum_i (a + b x_i + c y_i - z_i)^2 ,

with the slope :math:`(b, c)` clipped to ``max_slope_deg``. The stack uses it as MIT's
Cheetah 3 does (Bledt et al., "Cheetah 3: design and control of a robust, dynamic
quadruped robot", IROS 2018, terrain estimation): the height reference and the footholds
follow the plane, and the body's roll and pitch references align with it. In the heading
frame (yaw :math:`\\psi`) the slopes along and across the heading are
:math:`s_f = b\\cos\\psi + c\\sin\\psi`, :math:`s_l = -b\\sin\\psi + c\\cos\\psi`, and
the ZYX angles whose body z axis is the plane's normal :math:`(-b, -c, 1)` are
:math:`\\theta_{ref} = -\\arctan s_f` (positive pitch is nose down) and
:math:`\\phi_{ref} = \\arctan(s_l \\cos\\theta_{ref})`. On flat ground the estimate is
the floor.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from invopt.errors import ConfigError

__all__ = ["GroundConfig", "GroundPlane"]


@dataclasses.dataclass(frozen=True)
class GroundConfig:
    """Ground-plane estimate.

    Attributes
    ----------
    estimate : bool
        Estimate the plane from the feet; ``False``: the floor :math:`z = 0` throughout.
    filter : float
        :math:`\\beta` in (0, 1], the fraction of each new fit taken (per MPC solve;
        0.2: a time constant of about 5 MPC steps, 0.13 s). Measured with the standard
        evaluation (8 pushes, terrains): the MPC trot is the same for 0.2 to 0.5; leg-utility
        stepping survives all pushes at 0.2 (7 of 8 at 0.5) and tracks better than without
        the estimate (flat velocity error 0.09 vs 0.16 m/s).
    max_slope_deg : float
        Largest slope of the estimate, degrees, in (0, 60).
    align_body : bool
        Roll and pitch references along the plane (else level, MIT's flat-ground default).
    """

    estimate: bool = True
    filter: float = 0.2
    max_slope_deg: float = 30.0
    align_body: bool = True

    def check(self) -> None:
        """Raise :class:`ConfigError` naming the key on a value out of range."""
        if not 0.0 < self.filter <= 1.0:
            raise ConfigError(f"ground.filter: expected a fraction in (0, 1], found "
                              f"{self.filter}", key="ground.filter")
        if not 0.0 < self.max_slope_deg < 60.0:
            raise ConfigError(f"ground.max_slope_deg: expected degrees in (0, 60), found "
                              f"{self.max_slope_deg}", key="ground.max_slope_deg")


class GroundPlane:
    """The estimate :math:`(a, b, c)` of :math:`z = a + b x + c y` (module docstring).

    Parameters
    ----------
    config : GroundConfig
    foot_radius : float
        Foot sphere radius, m: the feet's frames are their centres.
    """

    def __init__(self, config: GroundConfig, foot_radius: float) -> None:
        config.check()
        self.config = config
        self.foot_radius = float(foot_radius)
        self._max_slope = math.tan(math.radians(config.max_slope_deg))
        self.coef = (0.0, 0.0, 0.0)

    def reset(self, points_w: np.ndarray | None = None) -> None:
        """Start from the floor, or from the plane of ``points_w`` (4, 3) foot centres."""
        self.coef = (0.0, 0.0, 0.0)
        if points_w is not None and self.config.estimate:
            self.coef = self._fit(points_w)

    def update(self, points_w: np.ndarray) -> None:
        """Move the estimate towards the plane of ``points_w`` (4, 3), foot centres, world."""
        if not self.config.estimate:
            return
        beta = self.config.filter
        self.coef = tuple(c + beta * (f - c) for c, f in zip(self.coef, self._fit(points_w),
                                                              strict=True))

    def update_plane(self, coef: tuple[float, float, float]) -> None:
        """Move the estimate towards the plane ``coef`` = (a, b, c) (a plane measured by other
        means, e.g. the elevation map of :mod:`controllers.perception`), slope clipped as
        :meth:`update`'s fits."""
        if not self.config.estimate:
            return
        a, b, c = coef
        s, m = math.hypot(b, c), self._max_slope
        if s > m:
            b, c = b * m / s, c * m / s
        beta = self.config.filter
        self.coef = tuple(x + beta * (f - x) for x, f in zip(self.coef, (a, b, c), strict=True))

    def _fit(self, points_w: np.ndarray) -> tuple[float, float, float]:
        """Least-squares plane of the points by its normal equations, in Python floats (four
        points: a fraction of ``numpy.linalg.lstsq``'s call cost); the current estimate when
        the points' ground projections are collinear."""
        pts = np.asarray(points_w, float).tolist()
        n = float(len(pts))
        sx = sy = sz = sxx = sxy = syy = sxz = syz = 0.0
        for x, y, z in pts:
            z -= self.foot_radius
            sx, sy, sz = sx + x, sy + y, sz + z
            sxx, sxy, syy = sxx + x * x, sxy + x * y, syy + y * y
            sxz, syz = sxz + x * z, syz + y * z
        # centred second moments: the slope solves a 2 x 2 system, the offset follows
        cx, cy, cz = sx / n, sy / n, sz / n
        vxx, vxy, vyy = sxx - n * cx * cx, sxy - n * cx * cy, syy - n * cy * cy
        vxz, vyz = sxz - n * cx * cz, syz - n * cy * cz
        det = vxx * vyy - vxy * vxy
        if not det > 1e-12 * max(vxx * vyy, 1e-300):
            return self.coef
        b, c = (vyy * vxz - vxy * vyz) / det, (vxx * vyz - vxy * vxz) / det
        s, m = math.hypot(b, c), self._max_slope
        if s > m:  # clip the slope, keeping the plane through the points' centroid
            b, c = b * m / s, c * m / s
        return cz - b * cx - c * cy, b, c

    def height(self, x: float | np.ndarray, y: float | np.ndarray) -> float | np.ndarray:
        """Ground height :math:`a + b x + c y` at ``(x, y)``, m."""
        a, b, c = self.coef
        return a + b * x + c * y

    def roll_pitch(self, yaw: float) -> tuple[float, float]:
        """Roll and pitch references of a body aligned with the plane, heading ``yaw``."""
        if not self.config.align_body:
            return 0.0, 0.0
        _, b, c = self.coef
        cy, sy = math.cos(yaw), math.sin(yaw)
        pitch = -math.atan(b * cy + c * sy)
        return math.atan((-b * sy + c * cy) * math.cos(pitch)), pitch
