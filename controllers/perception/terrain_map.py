"""The perception of the locomotion stack: scans on their rate, the map, the logged height map.

:class:`TerrainMap` owns a :class:`~controllers.perception.scanner.HeightScanner` (given
the simulated world by :meth:`attach`, which :class:`controllers.sim.Simulator` calls
before a run) and an :class:`~controllers.perception.elevation.ElevationMap`. Every
``round(control_hz / update_hz)`` ticks (tick 0 included) it scans and fuses the scan
with the pose the controller sees. Every ``round(control_hz / log_hz)`` ticks it samples
the map on the log grid (heading frame around the base: ``log_x`` x ``log_y`` at
``log_resolution``), heights relative to the base: ``ctrl.hmap.<k>`` (x-major), with
``ctrl.hmap.t`` the time of the sample (the values hold in between). Cells the map has
not seen (logs hold no NaN) read the controller's ground-plane estimate there, and
``ctrl.hmap.unseen`` counts them. :meth:`footholds`,
:meth:`apex` and :meth:`plane` are the queries of terrain-aware stepping
(:mod:`controllers.perception.stepping`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from controllers.perception.config import PerceptionConfig
from controllers.perception.elevation import ElevationMap
from invopt.errors import ConfigError

__all__ = ["TerrainMap", "log_grid"]


def log_grid(config: PerceptionConfig) -> tuple[np.ndarray, np.ndarray]:
    """The log grid's points in the heading frame, x-major: ``(x, y)`` arrays, m."""
    c = config
    gx = np.arange(c.log_x[0], c.log_x[1] + 1e-9, c.log_resolution)
    gy = np.arange(c.log_y[0], c.log_y[1] + 1e-9, c.log_resolution)
    X, Y = np.meshgrid(gx, gy, indexing="ij")
    return X.ravel(), Y.ravel()


class TerrainMap:
    """Scanner, elevation map and logged height map (module docstring).

    Parameters
    ----------
    config : PerceptionConfig
    control_hz : float
    nominal_height : float
        Base height of the robot's nominal stance, m.
    """

    def __init__(self, config: PerceptionConfig, control_hz: float,
                 nominal_height: float) -> None:
        config.check()  # its rates against control_hz: LocomotionConfig.check
        self.config = config
        self.every = max(1, round(control_hz / config.update_hz))
        self.log_every = max(1, round(control_hz / config.log_hz))
        self.dt = 1.0 / control_hz
        self.nominal_height = float(nominal_height)
        self.map = ElevationMap(config.map_resolution, config.map_size, config.noise,
                                config.map_drift)
        self._gx, self._gy = log_grid(config)
        self.log_names = (*(f"ctrl.hmap.{k}" for k in range(self._gx.size)), "ctrl.hmap.unseen",
                          "ctrl.hmap.t")
        self._xs, self._ys = np.empty(self._gx.size), np.empty(self._gx.size)
        self.scanner: Any = None
        self.log_values = self._blank()
        self._chosen = [(math.nan, math.nan, math.nan)] * 4  # footholds of the swings
        self._apex = np.empty(4)
        self._spreads: Any = None  # stepping.SpreadCache, made at the first foothold

    def attach(self, model: Any, data: Any, base_body: int, seed: int = 0) -> None:
        """Scan in this MuJoCo world (the simulator's; ``base_body`` the robot's base)."""
        from controllers.perception.scanner import HeightScanner

        self.scanner = HeightScanner(model, data, base_body, self.config, self.nominal_height,
                                     seed)

    def reset(self) -> None:
        """Forget the map and the logged sample."""
        self.map.reset()
        self.log_values = self._blank()
        self._chosen = [(math.nan, math.nan, math.nan)] * 4

    def _blank(self) -> np.ndarray:
        """The logged values before the first sample: nothing seen, at the base's height."""
        values = np.zeros(len(self.log_names))
        values[-2] = self._gx.size
        return values

    def tick(self, k: int, base_pos: np.ndarray, R: np.ndarray,
             ground: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> bool:
        """Scan and fuse on scan ticks; sample the log grid on log ticks (then a new
        :attr:`log_values` array, and ``True``). ``base_pos``, ``R``: the pose estimate;
        ``ground``: the ground-plane estimate ``(a, b, c)`` for the cells not seen."""
        if k % self.every == 0:
            if self.scanner is None:
                raise ConfigError(
                    "perception.enabled: the height scanner has no world to scan; run the "
                    "controller in controllers.sim.Simulator (which attaches its MuJoCo "
                    "world), or set perception.enabled = false", key="perception.enabled")
            self.map.fuse(self.scanner.scan(), R, base_pos)
        if k % self.log_every:
            return False
        yaw = math.atan2(R[1, 0], R[0, 0])
        c, s = math.cos(yaw), math.sin(yaw)
        bx, by, bz = base_pos.tolist()
        np.multiply(self._gx, c, out=self._xs)
        self._xs += bx - s * self._gy
        np.multiply(self._gx, s, out=self._ys)
        self._ys += by + c * self._gy
        values = np.empty(len(self.log_names))
        z = self.map.heights(self._xs, self._ys, values[:-2])
        unseen = np.isnan(z)
        a, b, c = ground
        z[unseen] = a + b * self._xs[unseen] + c * self._ys[unseen]
        z -= bz
        values[-2], values[-1] = unseen.sum(), k * self.dt
        self.log_values = values
        return True

    def footholds(self, pf: np.ndarray, swing: list[bool], phase: list[float],
                  foot_radius: float) -> None:
        """Move the swing legs' footholds ``pf`` (4, 3, Raibert points on the ground
        estimate) to safe cells, in place (:func:`~controllers.perception.stepping.
        select_foothold`); a leg past ``freeze_phase`` keeps the foothold it had."""
        from controllers.perception.stepping import select_foothold_cached

        c, m = self.config, self.map
        if self._spreads is None:
            from controllers.perception.stepping import SpreadCache

            self._spreads = SpreadCache(m.N)
        sc = self._spreads
        for i in range(4):
            if not swing[i]:
                self._chosen[i] = (math.nan, math.nan, math.nan)
                continue
            px, py, pz = self._chosen[i]
            if phase[i] >= c.freeze_phase and px == px:
                pf[i] = (px, py, pz)
                continue
            x, y, z, _ = select_foothold_cached(
                m.h, m.ki, m.kj, m.res, float(pf[i, 0]), float(pf[i, 1]), px, py,
                c.search_radius, c.edge_margin, c.max_roughness, c.hold_weight,
                c.roughness_weight, foot_radius, sc.spread, sc.i, sc.j, sc.version, m.version)
            if z == z:
                z += foot_radius - c.touchdown_depth
                pf[i] = (x, y, z)
                self._chosen[i] = (x, y, z)

    def apex(self, p0: np.ndarray, pf: np.ndarray, swing: list[bool], phase: list[float],
             h_nom: float, lift: float, foot_radius: float, hip_z: list[float],
             out: np.ndarray) -> None:
        """Raise the swing legs' apex heights ``out`` (this swing's so far) over the map, in
        place: only upwards and only in the first half of a swing (the descent keeps its
        apex), capped at ``max_apex`` above the lift-off point and ``hip_clearance`` below
        the leg's hip (at height ``hip_z``, world)."""
        from controllers.perception.stepping import apex_heights

        rising = [s and f < 0.5 for s, f in zip(swing, phase, strict=True)]
        if not any(rising):  # the descents keep their apex: nothing to compute
            return
        c, m = self.config, self.map
        need = apex_heights(m.h, m.ki, m.kj, m.res, p0, pf, np.array(rising), h_nom, lift,
                            foot_radius, c.clearance, c.taper, c.max_apex, 16, self._apex)
        for i in range(4):
            if rising[i]:
                cap = max(hip_z[i] - c.hip_clearance - float(p0[i, 2]), h_nom)
                out[i] = max(out[i], min(float(need[i]), cap))

    def plane(self, bx: float, by: float, yaw: float) -> tuple[float, float, float] | None:
        """The map's plane around the base (``None`` with fewer than 10 known cells)."""
        from controllers.perception.stepping import ground_plane

        c, m = self.config, self.map
        a, b, cc, _ = ground_plane(m.h, m.ki, m.kj, m.res, bx, by, yaw, c.plane_x[0],
                                   c.plane_x[1], c.plane_y[0], c.plane_y[1])
        return None if a != a else (a, b, cc)
