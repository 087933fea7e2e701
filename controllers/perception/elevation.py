"""A robot-centred rolling elevation map, fused from scans with the base-pose estimate.

The map is a square grid of ``N x N`` cells of side :math:`r` (``map_resolution``) in
the world frame. World cell :math:`(i, j) = (\\lfloor x / r \\rfloor, \\lfloor y / r \\rfloor)`
is stored at :math:`(i \\bmod N, j \\bmod N)` together with its indices, so the map rolls
with the robot without copying: a stored cell whose indices differ from the queried ones
is unknown (it was left behind). Each cell holds a height :math:`h`, a variance
:math:`\\sigma^2` and the scan count of its last update.

A scan's points :math:`p_k` (body frame) are placed in the world with the controller's
pose estimate, :math:`w_k = \\hat p + \\hat R p_k`, and fused one by one into their cells
by a scalar Kalman filter (Fankhauser et al., "Robot-centric elevation mapping with
uncertainty estimates", CLAWAR 2014, simplified to the height alone):

.. math::

    \\sigma_-^2 = \\sigma^2 + q\\,\\Delta n ,\\qquad
    h \\leftarrow h + \\frac{\\sigma_-^2}{\\sigma_-^2 + \\sigma_m^2} (z_k - h) ,\\qquad
    \\sigma^2 \\leftarrow \\frac{\\sigma_-^2 \\sigma_m^2}{\\sigma_-^2 + \\sigma_m^2} ,

with :math:`q` the drift per scan (``map_drift``), :math:`\\Delta n` the scans since the
cell's last update and :math:`\\sigma_m` the range noise; a measurement more than three
standard deviations from the cell (:math:`(z_k - h)^2 > 9(\\sigma_-^2 + \\sigma_m^2)`:
the cell was seen before from a place where its surface was hidden, or the terrain
changed) replaces it. Unknown cells read NaN.

The kernels are compiled with Numba (:func:`invopt.jit.compiled`): a scan of a few
hundred points, and the map queries of the stepping, cost microseconds.
"""

from __future__ import annotations

import math

import numpy as np

from invopt.jit import compiled

__all__ = ["ElevationMap", "fuse_scan", "sample_heights"]

UNSEEN = -(2**62)  # cell index of a cell never written


@compiled
def fuse_scan(pts, R, p, h, var, ki, kj, stamp, scan, res, var_m, drift):
    """Fuse body-frame points ``pts`` (n, 3) placed by ``(R, p)`` into the map arrays
    (module docstring); NaN rows are skipped. Returns the number of points fused."""
    N = h.shape[0]
    used = 0
    for k in range(pts.shape[0]):
        bx, by, bz = pts[k, 0], pts[k, 1], pts[k, 2]
        if bx != bx:
            continue
        wx = p[0] + R[0, 0] * bx + R[0, 1] * by + R[0, 2] * bz
        wy = p[1] + R[1, 0] * bx + R[1, 1] * by + R[1, 2] * bz
        wz = p[2] + R[2, 0] * bx + R[2, 1] * by + R[2, 2] * bz
        i, j = math.floor(wx / res), math.floor(wy / res)
        a, b = i % N, j % N
        used += 1
        if ki[a, b] != i or kj[a, b] != j:
            h[a, b], var[a, b], ki[a, b], kj[a, b], stamp[a, b] = wz, var_m, i, j, scan
            continue
        prior = var[a, b] + drift * (scan - stamp[a, b])
        d = wz - h[a, b]
        s = prior + var_m
        stamp[a, b] = scan
        if d * d > 9.0 * s:
            h[a, b], var[a, b] = wz, var_m
        else:
            g = prior / s
            h[a, b] += g * d
            var[a, b] = (1.0 - g) * prior
    return used


@compiled
def sample_heights(h, ki, kj, res, xs, ys, out):
    """Heights of the cells under the world points ``(xs[k], ys[k])`` into ``out`` (NaN:
    unknown)."""
    N = h.shape[0]
    for k in range(xs.shape[0]):
        i, j = math.floor(xs[k] / res), math.floor(ys[k] / res)
        a, b = i % N, j % N
        out[k] = h[a, b] if (ki[a, b] == i and kj[a, b] == j) else np.nan
    return out


class ElevationMap:
    """The map's arrays and its Python-side calls (module docstring).

    Parameters
    ----------
    resolution, size : float
        Cell side and map side, m.
    noise : float
        Range noise of the scanner, m (the measurement standard deviation; at least 1 mm).
    drift : float
        Variance added per scan, m^2.
    """

    def __init__(self, resolution: float, size: float, noise: float, drift: float) -> None:
        self.res = float(resolution)
        self.N = math.ceil(size / resolution)
        n = self.N
        self.h = np.zeros((n, n))
        self.var = np.zeros((n, n))
        self.ki = np.full((n, n), UNSEEN, np.int64)
        self.kj = np.full((n, n), UNSEEN, np.int64)
        self.stamp = np.zeros((n, n), np.int64)
        self.var_m = max(float(noise), 1e-3) ** 2
        self.drift = float(drift)
        self.scans = 0
        self.version = 0  # changes with every fuse and reset (caches of map functions)

    def reset(self) -> None:
        """Forget every cell."""
        self.ki.fill(UNSEEN)
        self.kj.fill(UNSEEN)
        self.scans = 0
        self.version += 1

    def fuse(self, points_b: np.ndarray, R: np.ndarray, p: np.ndarray) -> int:
        """Fuse a scan (body frame, NaN rows skipped) with the pose estimate ``(R, p)``."""
        self.scans += 1
        self.version += 1
        return fuse_scan(points_b, R, p, self.h, self.var, self.ki, self.kj, self.stamp,
                         self.scans, self.res, self.var_m, self.drift)

    def heights(self, xs: np.ndarray, ys: np.ndarray, out: np.ndarray | None = None
                ) -> np.ndarray:
        """Map heights under the world points (NaN: unknown), m."""
        xs, ys = np.ascontiguousarray(xs, float), np.ascontiguousarray(ys, float)
        out = np.empty(xs.shape[0]) if out is None else out
        return sample_heights(self.h, self.ki, self.kj, self.res, xs, ys, out)
