"""Course terrains built from level boxes, inclines and height-field patches: gaps, a mix.

Both are profiles along :math:`+x` (the same across the width, except the rough patches),
made of *pieces*: a level box from the floor up to a tread height, an incline from one
height to another (a tilted box over a filler box), or a :class:`~controllers.sim.terrain.Rough`
height field lifted onto a tread. :meth:`Course.height` is the collision surface.

=========  ===================================================================
``gaps``   ``count`` gaps of width ``gap`` between platforms ``depth`` high; the robot
           starts on the first platform, the gaps go down to the floor
``mix``    ``segments`` pieces drawn from ``seed``: flights of 2-4 steps up or down
           (rise up to ``max_rise``), inclines up or down (up to ``max_angle_deg``),
           gaps (up to ``max_gap``) and rough patches (``rough_amplitude``), separated by
           level runs; never below the floor
=========  ===================================================================
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any

import numpy as np

from controllers.sim.terrain_shapes import (
    Rough,
    RoughConfig,
    Terrain,
    _add_box,
    _add_column,
    _non_negative,
    _positive,
)
from invopt.errors import ConfigError

__all__ = ["Course", "Gaps", "GapsConfig", "Mix", "MixConfig", "Piece"]


@dataclasses.dataclass(frozen=True)
class Piece:
    """One piece of a course over :math:`x_0 < x \\le x_1`: level (``z0 == z1``), an
    incline from ``z0`` to ``z1``, or a rough patch on ``z0`` (``rough``: its config)."""

    x0: float
    x1: float
    z0: float
    z1: float
    rough: RoughConfig | None = None


@dataclasses.dataclass(frozen=True)
class GapsConfig:
    """Platforms with gaps.

    Attributes
    ----------
    gap : float
        Width of each gap, m.
    count : int
        Number of gaps.
    platform : float
        Length of the platforms between gaps, m.
    depth : float
        Height of the platforms above the floor (the gaps' depth), m.
    start_x : float
        x of the first gap's near edge, m (the robot starts on the platform before it).
    landing, width : float
        Length of the last platform and width of the course, m.
    """

    gap: float = 0.10
    count: int = 4
    platform: float = 0.5
    depth: float = 0.2
    start_x: float = 0.5
    landing: float = 1.5
    width: float = 3.0


@dataclasses.dataclass(frozen=True)
class MixConfig:
    """A seeded random course (module docstring).

    Attributes
    ----------
    seed : int
        Seed of the draw (``numpy.random.default_rng``).
    segments : int
        Number of features.
    start_x : float
        x where the first feature begins, m.
    run : float
        Level run between features (and tread depth of the steps), m.
    max_rise, max_angle_deg, max_gap, rough_amplitude : float
        Largest step rise (m), incline (degrees), gap (m); rough patches' amplitude (m).
    width : float
        Width of the course, m.
    """

    seed: int = 0
    segments: int = 6
    start_x: float = 0.5
    run: float = 0.3
    max_rise: float = 0.10
    max_angle_deg: float = 15.0
    max_gap: float = 0.10
    rough_amplitude: float = 0.03
    width: float = 3.0


class Course(Terrain):
    """A terrain made of :class:`Piece` objects (subclasses define :meth:`pieces`)."""

    tilt_to_ground = False  # every course starts level

    @functools.cached_property
    def profile(self) -> tuple[Piece, ...]:
        """The pieces, in x order."""
        return tuple(self.pieces())

    def pieces(self) -> list[Piece]:
        """The pieces of the course."""
        raise NotImplementedError

    def _roughs(self) -> list[Rough]:
        out = []
        for i, p in enumerate(self.profile):
            if p.rough is not None:
                r = Rough(p.rough)
                r.hfield_name, r.level = f"terrain_rough{i}", p.z0
                out.append(r)
        return out

    def _add(self, ms: Any) -> None:
        """Level boxes from the floor, inclines over filler boxes, lifted height fields."""
        width = self.config.width
        for i, p in enumerate(self.profile):
            low = min(p.z0, p.z1)
            if low > 0:
                _add_column(ms, f"terrain_piece{i}", p.x0, p.x1, low, width)
            if p.z1 != p.z0:
                _add_incline(ms, f"terrain_incline{i}", p, width)
        for r in self._roughs():
            r._add(ms)

    def height(self, x: Any, y: Any) -> np.ndarray:
        """The pieces' surface under ``(x, y)``, 0 off the course."""
        x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
        out = np.zeros(x.shape)
        wide = np.abs(y) <= self.config.width / 2
        roughs = iter(self._roughs())
        for p in self.profile:
            on = (x > p.x0) & (x <= p.x1) & wide
            if p.rough is not None:
                z = next(roughs).height(x, y)
            else:
                z = p.z0 + (p.z1 - p.z0) * (x - p.x0) / (p.x1 - p.x0)
            out = np.where(on, z, out)
        return out

    def normal(self, x: float, y: float) -> np.ndarray:
        """Vertical (the robot is placed level)."""
        return np.array([0.0, 0.0, 1.0])


def _add_incline(ms: Any, name: str, p: Piece, width: float, thickness: float = 0.2) -> None:
    """A tilted box whose top face runs from ``(x0, z0)`` to ``(x1, z1)``."""
    a = math.atan2(p.z1 - p.z0, p.x1 - p.x0)
    n = np.array([-math.sin(a), 0.0, math.cos(a)])
    top_mid = np.array([(p.x0 + p.x1) / 2, 0.0, (p.z0 + p.z1) / 2])
    half = (math.hypot(p.x1 - p.x0, p.z1 - p.z0) / 2, width / 2, thickness / 2)
    _add_box(ms, name, top_mid - half[2] * n, half, (math.cos(-a / 2), 0.0, math.sin(-a / 2), 0.0))


class Gaps(Course):
    """Platforms ``depth`` high with ``count`` gaps of width ``gap`` (module docstring)."""

    name = "gaps"
    config_class = GapsConfig

    def check(self) -> None:
        """Positive sizes and at least one gap."""
        c = self.config
        _positive(c, "gap", "platform", "depth", "landing", "width")
        if not (isinstance(c.count, int) and c.count >= 1):
            raise ConfigError(
                f"terrain key 'count': expected an integer >= 1, found {c.count!r}", key="count")

    def pieces(self) -> list[Piece]:
        """A start platform from 1.5 m behind the origin, then gap, platform, ... landing."""
        c = self.config
        out = [Piece(min(-1.5, c.start_x - 1.0), c.start_x, c.depth, c.depth)]
        x = c.start_x + c.gap
        for k in range(c.count):
            length = c.landing if k == c.count - 1 else c.platform
            out.append(Piece(x, x + length, c.depth, c.depth))
            x += length + c.gap
        return out

    def feature(self) -> tuple[float, float]:
        """From the first gap's near edge to the last gap's far edge."""
        c = self.config
        return (c.start_x, c.start_x + c.count * c.gap + (c.count - 1) * c.platform)

    def stand_check(self, feet_xy: np.ndarray) -> str | None:
        """A stand is on the gaps when its feet stand on two platforms."""
        x = np.asarray(feet_xy, float)[:, 0]
        edges = [p.x1 for p in self.profile[:-1]]
        if not any(x.min() < e < x.max() for e in edges):
            return "the feet stand on one platform, not across a gap"
        return None


class Mix(Course):
    """A seeded random course (module docstring)."""

    name = "mix"
    config_class = MixConfig
    KINDS = ("up", "down", "ramp_up", "ramp_down", "gap", "rough")

    def check(self) -> None:
        """Positive sizes and at least one segment."""
        c = self.config
        _positive(c, "run", "max_rise", "max_angle_deg", "max_gap", "rough_amplitude", "width")
        _non_negative(c, "seed")
        if not (isinstance(c.segments, int) and c.segments >= 1):
            raise ConfigError(f"terrain key 'segments': expected an integer >= 1, found "
                              f"{c.segments!r}", key="segments")
        if not c.max_angle_deg < 45:
            raise ConfigError(f"terrain key 'max_angle_deg': expected < 45 degrees, found "
                              f"{c.max_angle_deg!r}", key="max_angle_deg")

    def pieces(self) -> list[Piece]:
        """Draw the segments; a kind that would go below the floor (down, a gap on the floor)
        is replaced by a climb."""
        c = self.config
        rng = np.random.default_rng(c.seed)
        out = [Piece(-1.5, c.start_x, 0.0, 0.0)]
        x, z = c.start_x, 0.0
        for _ in range(c.segments):
            kind = str(rng.choice(self.KINDS))
            if kind in ("down", "ramp_down", "gap") and z < 0.1:
                kind = "up" if kind == "down" else "ramp_up"
            new, x, z = self._segment(kind, x, z, rng)
            out += new
            out.append(Piece(x, x + 2 * c.run, z, z))  # a level run after each feature
            x += 2 * c.run
        out.append(Piece(x, x + 4.0, z, z))  # level ground to walk on past the course
        return out

    def _segment(self, kind: str, x: float, z: float, rng: np.random.Generator
                 ) -> tuple[list[Piece], float, float]:
        c = self.config
        if kind in ("up", "down"):
            n, rise = int(rng.integers(2, 5)), float(rng.uniform(0.05, c.max_rise))
            if kind == "down":
                n = min(n, int(z / rise))
            sign = 1.0 if kind == "up" else -1.0
            pieces = [Piece(x + i * c.run, x + (i + 1) * c.run, z + sign * (i + 1) * rise,
                            z + sign * (i + 1) * rise) for i in range(n)]
            return pieces, x + n * c.run, z + sign * n * rise
        if kind in ("ramp_up", "ramp_down"):
            a = math.radians(float(rng.uniform(0.5 * c.max_angle_deg, c.max_angle_deg)))
            length = float(rng.uniform(0.6, 1.0))
            dz = math.tan(a) * length
            if kind == "ramp_down":
                dz = -min(dz, z)
            return [Piece(x, x + length, z, z + dz)], x + length, z + dz
        if kind == "gap":
            gap = float(rng.uniform(0.5 * c.max_gap, c.max_gap))
            return [Piece(x, x + gap, 0.0, 0.0)], x + gap, z
        amp, length = c.rough_amplitude, 1.2
        rough = RoughConfig(amplitude=amp, seed=int(rng.integers(2**31)), size=(length, c.width),
                            center_x=x + length / 2, margin=0.2)
        return [Piece(x, x + length, z, z, rough)], x + length, z

    def feature(self) -> tuple[float, float]:
        """From the first segment to the last level run."""
        return (self.config.start_x, self.profile[-1].x0)
