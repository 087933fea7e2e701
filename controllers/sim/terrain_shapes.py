"""The terrain shapes: the :class:`Terrain` base and the flat, slope, stairs and rough terrains.

The catalogue of terrains by name (with the courses of :mod:`controllers.sim.terrain_course`),
and the conventions they share, are in :mod:`controllers.sim.terrain`.
"""
from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any, ClassVar

import numpy as np

from controllers.base import RobotState
from controllers.robots.mjcf import FLOOR
from invopt.errors import ConfigError
from invopt.rotations import quat_between, quat_mul, quat_to_rot

__all__ = ["NOSLIP_ITERATIONS", "Flat", "FlatConfig", "Rough", "RoughConfig", "Slope",
           "SlopeConfig", "Stairs", "StairsConfig", "Terrain"]

_HFIELD = "terrain_rough"
NOSLIP_ITERATIONS = 5  # MuJoCo no-slip solver passes every terrain world uses (see Terrain)


@dataclasses.dataclass(frozen=True)
class FlatConfig:
    """The floor only (no parameters)."""


@dataclasses.dataclass(frozen=True)
class SlopeConfig:
    """An inclined plane rising along +x.

    Attributes
    ----------
    angle_deg : float
        Inclination :math:`a`, degrees, in (0, 45).
    start_x, length, width : float
        Where it leaves the floor (negative: the robot starts on it), its horizontal
        length and its width (centred on y = 0), m.
    top : float
        Length of a level plateau at the upper end, m (0: none; the incline ends in a drop).
    """

    angle_deg: float = 10.0
    start_x: float = -1.0
    length: float = 6.0
    width: float = 3.0
    top: float = 0.0


@dataclasses.dataclass(frozen=True)
class StairsConfig:
    """A flight of steps up along +x, ending in a landing.

    Attributes
    ----------
    rise, run : float
        Step height and depth, m.
    steps : int
        Number of steps.
    start_x, landing, width : float
        x of the first edge (ahead of the front feet), depth of the top step and
        width (centred on y = 0), m.
    descend : bool
        After the landing, ``steps`` steps of the same rise and run down to the floor.
    """

    rise: float = 0.08
    run: float = 0.30
    steps: int = 3
    start_x: float = 0.5
    landing: float = 2.0
    width: float = 3.0
    descend: bool = False


@dataclasses.dataclass(frozen=True)
class RoughConfig:
    """A smoothed random height field.

    Attributes
    ----------
    amplitude : float
        Peak-to-peak height of the bumps, m (heights lie in [0, amplitude]).
    seed : int
        Seed of the white noise (``numpy.random.default_rng``).
    size : tuple of 2 float
        Extent along x and y, m; ``center_x``: x of its centre (y centre 0), m.
    resolution, smoothing, margin : float
        Grid spacing, standard deviation of the Gaussian smoothing kernel, and width of
        the border over which heights taper to the floor, m.
    contact_timeconst : float
        MuJoCo ``solref`` time constant of the height field's contacts, s (the floor's is
        MuJoCo's default 0.02). Small spheres landing fast on a height field with the
        default sink into its prisms and are then held by the prisms' side walls
        (MuJoCo issue 2883: a 0.02 m sphere "sucked into" a height field): measured with
        the Go2's 0.022 m feet trotting at 0.5 m/s, feet 37 mm below the surface (1st
        percentile) and a fall within 1.3 s at 0.02; 14 mm and no fall at 0.005.
    """

    amplitude: float = 0.025
    seed: int = 0
    size: tuple[float, float] = (6.0, 3.0)
    center_x: float = 1.5
    resolution: float = 0.04
    smoothing: float = 0.08
    margin: float = 0.3
    contact_timeconst: float = 0.005


def _positive(config: Any, *keys: str) -> None:
    for key in keys:
        value = getattr(config, key)
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise ConfigError(
                f"terrain key {key!r}: expected a positive finite number, found {value!r}",
                key=key,
            )


def _non_negative(config: Any, *keys: str) -> None:
    for key in keys:
        value = getattr(config, key)
        if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
            raise ConfigError(
                f"terrain key {key!r}: expected a finite number >= 0, found {value!r}", key=key)


class Terrain:
    """Base class: a callable adding geoms to an ``MjSpec``, and its ground height.

    Parameters
    ----------
    config : frozen dataclass
        The terrain's config (:class:`SlopeConfig`...).
    """

    name: ClassVar[str] = "flat"
    config_class: ClassVar[type] = FlatConfig
    tilt_to_ground: ClassVar[bool] = True  # place: rotate the robot to the normal under it

    def __init__(self, config: Any = None) -> None:
        config = self.config_class() if config is None else config
        if not isinstance(config, self.config_class):
            raise ConfigError(
                f"terrain {self.name!r}: expected a {self.config_class.__name__}, found "
                f"{type(config).__name__}",
                key="terrain",
            )
        self.config = config
        self.check()

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.config!r})"

    def check(self) -> None:
        """Raise :class:`ConfigError` naming the key on a bad value."""

    def __call__(self, ms: Any) -> None:
        """Add the terrain's geoms to the world body of ``ms`` (an ``mujoco.MjSpec``).

        Also sets ``noslip_iterations`` (:data:`NOSLIP_ITERATIONS`): MuJoCo's soft
        friction constraints otherwise let a body creep down a slope it should stick to
        (measured: a Go2 holding a stand on the 10 degree slope, friction 0.9, crept
        downhill at 13 mm/s; with 5 no-slip iterations at 0.15 mm/s). Every terrain, the
        flat one included, sets the same options, so terrains compare like for like.
        """
        ms.option.noslip_iterations = max(ms.option.noslip_iterations, NOSLIP_ITERATIONS)
        self._add(ms)

    def _add(self, ms: Any) -> None:
        """Add the geoms (none for the flat floor)."""

    def height(self, x: Any, y: Any) -> np.ndarray:
        """Ground height :math:`h(x, y)`, m (arrays broadcast)."""
        return np.zeros(np.broadcast(np.asarray(x), np.asarray(y)).shape)

    def normal(self, x: float, y: float) -> np.ndarray:
        """Upward unit normal of the ground at ``(x, y)`` (central differences of ``h``)."""
        d = 1e-4
        hx = (self.height(x + d, y) - self.height(x - d, y)) / (2 * d)
        hy = (self.height(x, y + d) - self.height(x, y - d)) / (2 * d)
        n = np.array([-float(hx), -float(hy), 1.0])
        return n / np.linalg.norm(n)

    def feature(self) -> tuple[float, float] | None:
        """The x range of the terrain's feature, m (``None``: no feature, the flat floor).

        A locomotion trial has *reached* the feature when its front-most foot passes the
        first value and *crossed* it when its rear-most foot passes the second.
        """
        return None

    def stand_check(self, feet_xy: np.ndarray) -> str | None:
        """Why feet at ``feet_xy`` (4, 2) do not stand on the feature (``None``: they do):
        by default, all four feet within its x range."""
        span = self.feature()
        if span is None:
            return "the terrain has no feature"
        x = np.asarray(feet_xy, float)[:, 0]
        if x.min() < span[0] or x.max() > span[1]:
            return (f"the feet stand at x = {x.min():.2f}..{x.max():.2f} m, not all within "
                    f"the {self.name}'s {span[0]:.2f}..{span[1]:.2f} m")
        return None

    def up(self, robot: Any, state: RobotState) -> np.ndarray:
        """The direction :meth:`place` turns the base's z axis to: the normal under the
        base (vertical unless :attr:`tilt_to_ground`)."""
        if not self.tilt_to_ground:
            return np.array([0.0, 0.0, 1.0])
        return self.normal(float(state.base_pos[0]), float(state.base_pos[1]))

    def place(self, robot: Any, state: RobotState) -> RobotState:
        """Move a standing state (feet on :math:`z = 0`) onto this terrain.

        The configuration is rotated about the point under the base by the smallest
        rotation taking :math:`e_z` to :meth:`up` (the ground normal :math:`n` there,
        unless :attr:`tilt_to_ground` is false), then lifted by

        .. math::

            \\Delta z = \\max_i \\left(h(x_i, y_i) + \\frac{\\rho}{n_z(x_i, y_i)} - z_i\\right)

        (:math:`(x_i, y_i, z_i)` the foot sphere centres, :math:`\\rho` their radius),
        so the foot over the highest ground just touches it.
        """
        s = state.copy()
        x, y = float(s.base_pos[0]), float(s.base_pos[1])
        tilt = quat_between(np.array([0.0, 0.0, 1.0]), self.up(robot, state))
        pivot = np.array([x, y, 0.0])
        s.base_pos = pivot + quat_to_rot(tilt) @ (s.base_pos - pivot)
        s.base_quat = quat_mul(tilt, s.base_quat)
        feet = robot.foot_positions(s)
        nz = np.array([self.normal(fx, fy)[2] for fx, fy in feet[:, :2]])
        lift = np.max(self.height(feet[:, 0], feet[:, 1]) + robot.foot_radius / nz - feet[:, 2])
        s.base_pos = s.base_pos + np.array([0.0, 0.0, lift])
        return s


class Flat(Terrain):
    """The floor only: :math:`h = 0`."""

    name = "flat"
    config_class = FlatConfig

    def place(self, robot: Any, state: RobotState) -> RobotState:
        """The state unchanged (it already rests on the floor)."""
        return state.copy()


def _floor_props(ms: Any) -> dict[str, Any]:
    floor = ms.geom(FLOOR)
    if floor is None:
        raise ConfigError(
            f"terrain: the world has no geom named {FLOOR!r} to copy friction and contact "
            "classes from; build the world with controllers.robots.mjcf.build_mj_model",
            key="terrain",
        )
    return {"friction": list(floor.friction), "condim": int(floor.condim),
            "contype": int(floor.contype), "conaffinity": int(floor.conaffinity)}


def _add_box(ms: Any, name: str, centre: Any, half: Any, quat: Any = (1.0, 0, 0, 0)) -> None:
    import mujoco

    ms.worldbody.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX, pos=list(centre),
                          size=list(half), quat=list(quat), **_floor_props(ms))


BURY = 0.05  # m: level boxes reach this far below the floor


def _add_column(ms: Any, name: str, x0: float, x1: float, top: float, width: float) -> None:
    """A level box over ``x0 <= x <= x1`` (centred on y = 0) from ``BURY`` below the floor
    up to ``top``. A box resting on the floor would share its bottom face with it: a foot
    pressed into the floor at a riser is then pushed down out of that face while the floor
    pushes it up, and wedges under the step (measured: 5 cm into the floor); buried, the
    box's side pushes it back out."""
    _add_box(ms, name, ((x0 + x1) / 2, 0.0, (top - BURY) / 2),
             ((x1 - x0) / 2, width / 2, (top + BURY) / 2))


class Slope(Terrain):
    """An inclined box whose top face is :math:`z = \\tan(a)(x - x_0)`, normal
    :math:`(-\\sin a, 0, \\cos a)`."""

    name = "slope"
    config_class = SlopeConfig
    THICKNESS = 0.2  # m, of the box under the inclined face

    def check(self) -> None:
        """Angle in (0, 45) degrees, positive length and width."""
        c = self.config
        _positive(c, "length", "width")
        _non_negative(c, "top")
        if not 0 < c.angle_deg < 45:
            raise ConfigError(
                f"terrain key 'angle_deg': expected an angle in (0, 45) degrees, found "
                f"{c.angle_deg!r}", key="angle_deg")

    def _add(self, ms: Any) -> None:
        """Add the inclined box (and the plateau's box)."""
        c, a = self.config, math.radians(self.config.angle_deg)
        n = np.array([-math.sin(a), 0.0, math.cos(a)])
        top_mid = np.array([c.start_x + c.length / 2, 0.0, math.tan(a) * c.length / 2])
        half = (c.length / (2 * math.cos(a)), c.width / 2, self.THICKNESS / 2)
        _add_box(ms, "terrain_slope", top_mid - half[2] * n, half,
                 (math.cos(-a / 2), 0.0, math.sin(-a / 2), 0.0))
        if c.top > 0:
            z = math.tan(a) * c.length
            end = c.start_x + c.length
            _add_column(ms, "terrain_slope_top", end, end + c.top, z, c.width)

    def height(self, x: Any, y: Any) -> np.ndarray:
        """:math:`\\tan(a)(x - x_0)` over the slope, its top height on the plateau, 0
        elsewhere."""
        c = self.config
        x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
        end = c.start_x + c.length
        wide = np.abs(y) <= c.width / 2
        on = (x >= c.start_x) & (x <= end) & wide
        plateau = (x > end) & (x <= end + c.top) & wide
        a = math.radians(c.angle_deg)
        slope, top = math.tan(a), math.tan(a) * c.length
        # past the upper edge without a plateau: the box's end face, normal to the incline
        face = (x > end) & (x <= end + self.THICKNESS * math.sin(a)) & wide
        rest = np.where(face, np.maximum(top - (x - end) / slope, 0.0), 0.0)
        return np.where(on, slope * (x - c.start_x), np.where(plateau, top, rest))

    def feature(self) -> tuple[float, float]:
        """The incline, :math:`[x_0, x_0 + L]`."""
        return (self.config.start_x, self.config.start_x + self.config.length)


class Stairs(Terrain):
    """Steps up along +x: :math:`h = r \\min(n, \\lceil (x - x_0) / d \\rceil)` on the flight."""

    name = "stairs"
    config_class = StairsConfig

    def normal(self, x: float, y: float) -> np.ndarray:
        """Vertical (the treads are level)."""
        return np.array([0.0, 0.0, 1.0])

    def check(self) -> None:
        """Positive sizes and at least one step."""
        c = self.config
        _positive(c, "rise", "run", "landing", "width")
        if not (isinstance(c.steps, int) and c.steps >= 1):
            raise ConfigError(
                f"terrain key 'steps': expected an integer >= 1, found {c.steps!r}", key="steps")

    def _add(self, ms: Any) -> None:
        """Add one box per step (the last one extended by the landing; with ``descend``,
        one box per tread of the way down)."""
        c = self.config
        for i in range(1, c.steps + 1):
            x0 = c.start_x + (i - 1) * c.run
            depth = c.run + (c.landing if i == c.steps else 0.0)
            _add_column(ms, f"terrain_step{i}", x0, x0 + depth, i * c.rise, c.width)
        end = self._landing_end()
        for j in range(1, c.steps if c.descend else 0):
            z = (c.steps - j) * c.rise
            _add_column(ms, f"terrain_down{j}", end + (j - 1) * c.run, end + j * c.run, z,
                        c.width)

    def _landing_end(self) -> float:
        c = self.config
        return c.start_x + c.steps * c.run + c.landing

    def height(self, x: Any, y: Any) -> np.ndarray:
        """Step height under ``(x, y)``, 0 off the flight."""
        c = self.config
        x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
        end = self._landing_end()
        wide = np.abs(y) <= c.width / 2
        on = (x > c.start_x) & (x <= end) & wide
        step = np.clip(np.ceil((x - c.start_x) / c.run), 1, c.steps)
        up = np.where(on, c.rise * step, 0.0)
        if not c.descend:
            return up
        down = (x > end) & (x <= end + (c.steps - 1) * c.run) & wide
        left = c.steps - np.clip(np.ceil((x - end) / c.run), 1, c.steps)
        return np.where(down, c.rise * left, up)

    def feature(self) -> tuple[float, float]:
        """From the first riser to the last: the top riser, or the last riser down."""
        c = self.config
        last = (self._landing_end() + (c.steps - 1) * c.run if c.descend
                else c.start_x + (c.steps - 1) * c.run)
        return (c.start_x, last)

    def stand_check(self, feet_xy: np.ndarray) -> str | None:
        """A stand is on the stairs when its feet stand on two levels (across an edge)."""
        xy = np.asarray(feet_xy, float)
        h = self.height(xy[:, 0], xy[:, 1])
        if np.ptp(h) < 0.5 * self.config.rise:
            return (f"the feet stand on one level ({float(h.max()):.2f} m), not across a "
                    "step edge")
        return None

    def up(self, robot: Any, state: RobotState) -> np.ndarray:
        """The normal of the plane through the ground under the four feet: level on one
        tread, pitched across an edge (front feet on a step, hind feet below)."""
        feet = robot.foot_positions(state)
        h = self.height(feet[:, 0], feet[:, 1])
        A = np.column_stack([np.ones(4), feet[:, 0], feet[:, 1]])
        _, b, c = np.linalg.lstsq(A, h, rcond=None)[0]
        n = np.array([-b, -c, 1.0])
        return n / np.linalg.norm(n)


class Rough(Terrain):
    """A height field (``hfield``): seeded, smoothed noise in :math:`[0, A]`.

    The grid has ``ncol`` columns along x and ``nrow`` rows along y; vertex
    :math:`(r, c)` lies at :math:`x = x_c - s_x/2 + c\\,\\Delta_x`,
    :math:`y = -s_y/2 + r\\,\\Delta_y`. MuJoCo splits each cell into two triangles
    along the diagonal from :math:`(r, c)` to :math:`(r+1, c+1)`; :meth:`height`
    interpolates on the same triangles, so it is the collision surface.
    """

    name = "rough"
    config_class = RoughConfig
    tilt_to_ground = False  # the robot starts level, its highest foot touching
    BASE_DEPTH = 0.05  # m, thickness of the hfield's box below its lowest point
    hfield_name: str = _HFIELD  # a course with several patches names each (terrain_course)
    level: float = 0.0  # m, height of the field's zero (a patch on a tread of a course)

    def check(self) -> None:
        """Positive amplitude, sizes, resolution and smoothing; at least 3 x 3 vertices."""
        c = self.config
        _positive(c, "amplitude", "resolution", "smoothing", "contact_timeconst")
        if len(c.size) != 2 or min(c.size) <= 2 * max(c.resolution, c.margin):
            raise ConfigError(
                f"terrain key 'size': expected (x, y) extents larger than twice the margin "
                f"and the resolution, found {c.size!r}", key="size")
        if c.margin < 0:
            raise ConfigError(
                f"terrain key 'margin': expected >= 0 m, found {c.margin!r}", key="margin")

    @functools.cached_property
    def grid(self) -> np.ndarray:
        """Normalised heights in [0, 1], shape (nrow, ncol) (rows along y)."""
        from scipy.ndimage import gaussian_filter

        c = self.config
        ncol, nrow = (round(s / c.resolution) + 1 for s in c.size)
        noise = np.random.default_rng(c.seed).standard_normal((nrow, ncol))
        field = gaussian_filter(noise, c.smoothing / c.resolution, mode="reflect")
        taper = [np.clip(np.minimum(np.arange(k), np.arange(k)[::-1]) * c.resolution
                         / c.margin, 0, 1) if c.margin > 0 else np.ones(k) for k in (nrow, ncol)]
        field = (field - field.min()) * np.outer(taper[0], taper[1])
        return field / field.max()

    def _add(self, ms: Any) -> None:
        """Add the hfield asset and its geom (normalised data, elevation = amplitude)."""
        import mujoco

        c = self.config
        nrow, ncol = self.grid.shape
        ms.add_hfield(name=self.hfield_name, nrow=nrow, ncol=ncol,
                      size=[c.size[0] / 2, c.size[1] / 2, c.amplitude, self.BASE_DEPTH],
                      userdata=self.grid.ravel().tolist())
        ms.worldbody.add_geom(name=self.hfield_name, type=mujoco.mjtGeom.mjGEOM_HFIELD,
                              hfieldname=self.hfield_name, pos=[c.center_x, 0.0, self.level],
                              **_floor_props(ms), solref=[c.contact_timeconst, 1.0])

    def feature(self) -> tuple[float, float]:
        """The field inside its tapered margin."""
        c = self.config
        return (c.center_x - c.size[0] / 2 + c.margin, c.center_x + c.size[0] / 2 - c.margin)

    def height(self, x: Any, y: Any) -> np.ndarray:
        """Heights on MuJoCo's triangles, 0 off the field."""
        c, g = self.config, self.grid
        nrow, ncol = g.shape
        x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
        u = (x - c.center_x + c.size[0] / 2) / c.size[0] * (ncol - 1)
        v = (y + c.size[1] / 2) / c.size[1] * (nrow - 1)
        on = (u >= 0) & (u <= ncol - 1) & (v >= 0) & (v <= nrow - 1)
        ci = np.clip(np.floor(u), 0, ncol - 2).astype(int)
        ri = np.clip(np.floor(v), 0, nrow - 2).astype(int)
        fu, fv = np.clip(u - ci, 0, 1), np.clip(v - ri, 0, 1)
        h00, h11 = g[ri, ci], g[ri + 1, ci + 1]
        h01, h10 = g[ri, ci + 1], g[ri + 1, ci]  # (row, col) offsets
        lower = h00 + fu * (h01 - h00) + fv * (h11 - h01)  # triangle (0,0) (0,1) (1,1)
        upper = h00 + fv * (h10 - h00) + fu * (h11 - h10)  # triangle (0,0) (1,0) (1,1)
        z = np.where(fu >= fv, lower, upper)
        return np.where(on, self.level + c.amplitude * z, 0.0)
