"""``[perception]``: the height scanner and the elevation map of the locomotion stack."""

from __future__ import annotations

import dataclasses
import math

from invopt.errors import ConfigError

__all__ = ["PerceptionConfig"]


@dataclasses.dataclass(frozen=True)
class PerceptionConfig:
    """Height scanner, elevation map and terrain-aware stepping.

    Attributes
    ----------
    enabled : bool
        Scan, map and step on the map (else the blind stack, bit for bit).
    sensor_pos : tuple of 3 float
        Ray origin in the body frame, m (a depth sensor at the head).
    scan_x, scan_y : tuple of 2 float
        Extent of the ray targets in the body frame, m: a grid over
        ``scan_x`` x ``scan_y`` at ``resolution`` on the plane of the feet at the nominal
        stance (the rays go on to whatever they meet first).
    resolution : float
        Spacing of the ray targets, m.
    range : float
        Longest ray, m (farther surfaces are not seen).
    noise : float
        Standard deviation of the range noise along each ray, m.
    update_hz : float
        Scans per second (rounded to a whole number of control ticks).
    map_resolution, map_size : float
        Cell size and side of the square robot-centred elevation map, m.
    map_drift : float
        Variance added to every cell per scan, m^2 (old cells become uncertain, so new
        measurements take over).
    log_hz : float
        Rate of the logged height map, Hz (``ctrl.hmap.*``, sampled on ``log_x`` x
        ``log_y`` at ``log_resolution`` in the heading frame, heights relative to the base).
    log_x, log_y : tuple of 2 float
        Extent of the logged height map ahead of and beside the base, m (heading frame).
    log_resolution : float
        Cell size of the logged height map, m.
    footholds : bool
        Move footholds to safe cells (:mod:`controllers.perception.stepping`).
    search_radius, edge_margin, max_roughness, hold_weight, roughness_weight : float
        Foothold search radius around the Raibert point (m), half-width of the patch under
        the foot (m), the height spread of a level patch (m), the weight of the previous
        choice and of the spread above the level one (m^-2 ... see
        :mod:`controllers.perception.stepping`).
    freeze_phase : float
        Swing phase after which a leg's foothold is kept (no late jumps before touchdown;
        0.8: the foothold follows the body longer, measured better than 0.6 on the 15 cm
        stairs, bench/terrain.py).
    touchdown_depth : float
        How far below the perceived surface the swing ends, m: a foot lagging its descent
        still lands on time instead of hovering into its stance.
    apex : bool
        Raise each swing's apex over the map heights on its path.
    clearance, taper, max_apex, hip_clearance : float
        Height of the foot sphere above the path's highest cell, the distance from the
        lift-off and touchdown points over which it tapers (to the end points' offsets
        below the map), the largest apex above the lift-off point, and the least distance
        of the apex below the leg's hip (its reach: the Go2's folded leg reaches 0.09 m;
        0.12 capped the apex below what a 15 cm riser needs), m.
    plane : bool
        Body height and attitude from the plane of the map around the base (``plane_x`` x
        ``plane_y``, heading frame, m) instead of the feet's plane.
    plane_x, plane_y : tuple of 2 float
        Extent of the map patch the body plane is fitted on, ahead of and beside the
        base, m (heading frame).
    """

    enabled: bool = False
    sensor_pos: tuple[float, float, float] = (0.30, 0.0, 0.05)
    scan_x: tuple[float, float] = (0.05, 0.95)
    scan_y: tuple[float, float] = (-0.33, 0.33)
    resolution: float = 0.06
    range: float = 2.0
    noise: float = 0.004
    update_hz: float = 25.0
    map_resolution: float = 0.02
    map_size: float = 3.2
    map_drift: float = 1e-6
    log_hz: float = 10.0
    log_x: tuple[float, float] = (-0.4, 0.8)
    log_y: tuple[float, float] = (-0.3, 0.3)
    log_resolution: float = 0.1
    footholds: bool = True
    search_radius: float = 0.10
    edge_margin: float = 0.06
    max_roughness: float = 0.02
    hold_weight: float = 1.0
    roughness_weight: float = 4.0
    freeze_phase: float = 0.8
    touchdown_depth: float = 0.02
    apex: bool = True
    clearance: float = 0.04
    taper: float = 0.06
    max_apex: float = 0.22
    hip_clearance: float = 0.09
    plane: bool = True
    plane_x: tuple[float, float] = (-0.35, 0.45)
    plane_y: tuple[float, float] = (-0.15, 0.15)

    def check(self) -> None:
        """Raise :class:`ConfigError` naming the key on a value out of range (the rates
        against the control rate are the containing config's check:
        :meth:`controllers.stack.LocomotionConfig.check`)."""
        for key in ("resolution", "range", "update_hz", "map_resolution", "map_size",
                    "log_hz", "log_resolution", "search_radius", "edge_margin",
                    "max_roughness", "max_apex", "taper", "hip_clearance"):
            value = getattr(self, key)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ConfigError(f"perception.{key}: expected a positive number, found "
                                  f"{value!r}", key=f"perception.{key}")
        for key in ("noise", "map_drift", "hold_weight", "clearance", "touchdown_depth",
                    "roughness_weight"):
            value = getattr(self, key)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise ConfigError(f"perception.{key}: expected a number >= 0, found {value!r}",
                                  key=f"perception.{key}")
        if not 0.0 <= self.freeze_phase <= 1.0:
            raise ConfigError(f"perception.freeze_phase: expected a swing phase in [0, 1], "
                              f"found {self.freeze_phase!r}", key="perception.freeze_phase")
        for key in ("scan_x", "scan_y", "log_x", "log_y", "plane_x", "plane_y"):
            lo, hi = getattr(self, key)
            if not lo < hi:
                raise ConfigError(f"perception.{key}: expected (low, high) with low < high, "
                                  f"found {(lo, hi)!r}", key=f"perception.{key}")
        reach = max(abs(v) for v in (*self.scan_x, *self.scan_y, *self.log_x, *self.log_y))
        if not self.map_size > 2 * reach + 4 * self.map_resolution:
            raise ConfigError(f"perception.map_size: expected more than twice the scan and log "
                              f"extent ({2 * reach:g} m), found {self.map_size:g} m",
                              key="perception.map_size")
