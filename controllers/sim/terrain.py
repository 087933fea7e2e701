"""Terrains: geometry added to a robot's MuJoCo world, with the ground height under a point.

A terrain is a :class:`Terrain` object built from a frozen config. It is the
``terrain(mjspec)`` callable of :func:`controllers.robots.mjcf.build_mj_model`
(it adds static geoms to the world body, with the floor's friction and contact
classes), and it knows its own ground, so that the harness can place the robot
on it and measure heights above the local ground:

* :meth:`Terrain.height` -- ground height :math:`h(x, y)` (m), the highest of
  the floor (:math:`z = 0`) and the terrain's geometry;
* :meth:`Terrain.normal` -- the upward unit normal of the ground;
* :meth:`Terrain.place` -- a standing state moved onto the ground (rotated to the
  local normal, then lifted so that the highest foot sphere just touches).

The robot starts at the origin, heading along :math:`+x`.

=========  ===================================================================
``flat``   nothing but the floor
``slope``  an inclined box, :math:`h = \\tan(a)(x - x_0)` for
           :math:`x_0 \\le x \\le x_0 + L`, uphill along :math:`+x`; by default the robot
           starts on it (:math:`x_0 < 0`); ``top`` > 0 adds a plateau at its upper end
``stairs`` ``steps`` boxes of ``rise`` x ``run``, :math:`h = r \\lceil (x - x_0) / d \\rceil`,
           the first edge at :math:`x_0` ahead of the robot, then a landing (and, with
           ``descend``, as many steps down to the floor)
``rough``  a MuJoCo height field of seeded, Gaussian-smoothed white noise, heights
           in :math:`[0, A]` (:math:`A` the peak-to-peak amplitude), tapered to 0 at
           its border
``gaps``   platforms with gaps between them (:mod:`controllers.sim.terrain_course`)
``mix``    a seeded course of steps, ramps, gaps and rough patches (same module)
=========  ===================================================================

Each terrain names its *feature* (:meth:`Terrain.feature`): the x range a locomotion
trial has to cross (first and last edge of the stairs, the incline of the slope, the
untapered part of the rough field), which the evaluation checks
(:mod:`controllers.experiments.evaluation`). Named presets with seeds (``stairs12``, ``slope20``...)
are in :mod:`controllers.sim.terrain_spec`.

>>> from controllers.sim.terrain import make_terrain      # doctest: +SKIP
>>> run(controller, robot, config, make_terrain("slope", angle_deg=10.0))  # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses
from typing import Any

from controllers.sim.terrain_course import Gaps, Mix
from controllers.sim.terrain_shapes import (
    NOSLIP_ITERATIONS,
    Flat,
    FlatConfig,
    Rough,
    RoughConfig,
    Slope,
    SlopeConfig,
    Stairs,
    StairsConfig,
    Terrain,
)
from invopt.errors import ConfigError, UnknownNameError

__all__ = ["NOSLIP_ITERATIONS", "TERRAINS", "Flat", "FlatConfig", "Rough", "RoughConfig",
           "Slope", "SlopeConfig", "Stairs", "StairsConfig", "Terrain", "make_terrain",
           "terrain_from_config"]

#: Terrain names -> classes: the shapes (:mod:`controllers.sim.terrain_shapes`) and the
#: courses (:mod:`controllers.sim.terrain_course`).
TERRAINS: dict[str, type[Terrain]] = {"flat": Flat, "slope": Slope, "stairs": Stairs,
                                      "rough": Rough, "gaps": Gaps, "mix": Mix}


def make_terrain(name: str, **params: Any) -> Terrain:
    """Build terrain ``name`` with config fields ``params`` (others: defaults).

    Raises
    ------
    UnknownNameError
        If ``name`` is not one of :data:`TERRAINS`.
    ConfigError
        On an unknown parameter or a bad value.
    """
    if name not in TERRAINS:
        raise UnknownNameError("terrain", name, list(TERRAINS))
    cls = TERRAINS[name]
    fields = {f.name for f in dataclasses.fields(cls.config_class)}
    unknown = sorted(set(params) - fields)
    if unknown:
        raise ConfigError(
            f"terrain {name!r}: unknown key(s) {', '.join(unknown)}; valid keys: "
            f"{', '.join(sorted(fields)) or '(none)'}", key=unknown[0])
    return cls(cls.config_class(**params))


def terrain_from_config(config: Any) -> Terrain:
    """The terrain of a config object (:class:`SlopeConfig` -> :class:`Slope`...)."""
    for cls in TERRAINS.values():
        if type(config) is cls.config_class:
            return cls(config)
    names = ", ".join(c.config_class.__name__ for c in TERRAINS.values())
    raise ConfigError(f"terrain config: expected one of {names}, found {type(config).__name__}",
                      key="terrain")
