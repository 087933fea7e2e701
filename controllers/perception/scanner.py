"""Ray-cast height scanner: a depth sensor on the robot, simulated with ``mujoco.mj_multiRay``.

The sensor sits at ``sensor_pos`` in the body frame and casts one ray towards each target
of a grid in the body frame: :math:`(x_i, y_j, -h_{nom})` for :math:`x_i` in ``scan_x``,
:math:`y_j` in ``scan_y`` at ``resolution`` (the ground under a level robot at its nominal
height). The ray directions are fixed in the body frame (the sensor is rigidly mounted),

.. math::

    d_k = \\frac{t_k - s}{\\lVert t_k - s \\rVert} ,\\qquad
    p_k = s + (\\rho_k + \\epsilon_k)\\, d_k ,\\quad \\epsilon_k \\sim N(0, \\sigma^2) ,

where :math:`\\rho_k` is MuJoCo's distance along the ray to the first terrain surface
(cast from the true sensor pose in the simulated world; the robot's own geoms, MuJoCo
group 3, are not seen; nothing beyond ``range``) and :math:`p_k` the hit point in the
body frame: the scan is in the robot's frame, and the controller places it in the world
with its own pose estimate (:mod:`controllers.perception.elevation`). Misses are NaN.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from controllers.perception.config import PerceptionConfig

__all__ = ["HeightScanner", "scan_directions"]

ROBOT_GROUP = 3  # MuJoCo geom group of the robot's geoms (controllers.robots.mjcf)


def scan_directions(config: PerceptionConfig, nominal_height: float) -> np.ndarray:
    """Unit ray directions in the body frame, shape (n, 3), x-major over the target grid."""
    c = config
    gx = np.arange(c.scan_x[0], c.scan_x[1] + 1e-9, c.resolution)
    gy = np.arange(c.scan_y[0], c.scan_y[1] + 1e-9, c.resolution)
    X, Y = np.meshgrid(gx, gy, indexing="ij")
    targets = np.stack([X.ravel(), Y.ravel(), np.full(X.size, -float(nominal_height))], axis=1)
    d = targets - np.asarray(c.sensor_pos, float)
    return d / np.linalg.norm(d, axis=1)[:, None]


class HeightScanner:
    """Casts the scan's rays in a MuJoCo world (module docstring).

    Parameters
    ----------
    model, data : mujoco.MjModel, mujoco.MjData
        The simulated world (``data`` at the current tick's positions).
    base_body : int
        MuJoCo body id of the robot's base (the sensor's mount).
    config : PerceptionConfig
    nominal_height : float
        Base height of the nominal stance, m (where the targets lie).
    seed : int
        Seed of the range noise.
    """

    def __init__(self, model: Any, data: Any, base_body: int, config: PerceptionConfig,
                 nominal_height: float, seed: int = 0) -> None:
        import mujoco

        self._ray = mujoco.mj_multiRay
        self.model, self.data, self.base_body = model, data, int(base_body)
        self.config = config
        self.directions = scan_directions(config, nominal_height)
        n = len(self.directions)
        self.n = n
        self._sensor = np.asarray(config.sensor_pos, float)
        self._vec = np.empty((n, 3))
        self._dist = np.empty(n)
        self._geomid = np.empty(n, np.int32)
        self._groups = np.ones(6, np.uint8)
        self._groups[ROBOT_GROUP] = 0
        self._rng = np.random.default_rng([int(seed), 17])
        self.points = np.full((n, 3), np.nan)

    def scan(self) -> np.ndarray:
        """Cast the rays from the sensor's true pose; the hit points in the body frame
        (n, 3), m, NaN rows for rays that met nothing within ``range``. The array is
        reused by the next scan."""
        d = self.data
        R = d.xmat[self.base_body].reshape(3, 3)
        origin = d.xpos[self.base_body] + R @ self._sensor
        np.matmul(self.directions, R.T, out=self._vec)
        self._ray(self.model, d, origin, self._vec.reshape(-1), self._groups, 1, -1,
                  self._geomid, self._dist, None, self.n, float(self.config.range))
        dist = self._dist
        miss = (self._geomid < 0) | (dist > self.config.range)  # MuJoCo's cutoff culls by
        if self.config.noise > 0:  # bounding spheres: a plane is met at any distance
            dist = dist + self.config.noise * self._rng.standard_normal(self.n)
        dist[miss] = np.nan
        np.multiply(self.directions, dist[:, None], out=self.points)
        self.points += self._sensor
        return self.points
