"""Terrain trials that meet their terrain: where the feature is, how long to walk, and the check.

A terrain trial of :func:`controllers.experiments.evaluation.evaluate_adaptability` measures a
controller *on* the terrain's feature (:meth:`controllers.sim.terrain.Terrain.feature`):

* a locomotion controller walks onto it and across: the trials command a forward
  velocity (``EvaluationConfig.terrain_vx``, whatever the scenario's own command), the
  feature lies ahead (:data:`CROSSING_TERRAINS` for the standard names), and the trial
  lasts long enough to cross it at that speed (:func:`trial_duration`);
* a stand stands on it (:data:`STANDING_TERRAINS`): on the slope, across a step edge
  (front feet on the first step), on the rough patch.

:func:`feature_status` then checks, from the log's feet, that this happened: a
locomotion trial has *reached* the feature when its front-most foot came within
``REACH_MARGIN`` of its first edge and *crossed* it when at the end its rear-most foot is
past the last; a stand's feet stood on the feature at the start and still do at the end.
A trial that did not reach (or stand on) its feature is *not measured*, never a pass; one
that reached it and did not cross is a failure.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["CROSSING_TERRAINS", "CROSS_MARGIN", "REACH_MARGIN", "STANDING_TERRAINS",
           "feature_status", "ground_under_feet", "trial_duration", "trial_terrain"]

#: Specs (:mod:`controllers.sim.terrain_spec`) of the standard names for locomotion trials:
#: the feature ahead of the robot, ending within a few metres, then level ground.
CROSSING_TERRAINS = {
    "slope": "slope:start_x=0.4, length=1.5, top=4.0",
    "stairs": "stairs:start_x=0.5",
    "rough": "rough:center_x=1.7, size=[2.6, 3.0]",
    "gaps": "gaps:landing=4.0",
}
#: Specs of the standard names for stands: the robot placed on the feature.
STANDING_TERRAINS = {
    "slope": "slope",
    "stairs": "stairs:start_x=0.0",
    "rough": "rough",
    "gaps": "gaps:start_x=-0.05",
}
REACH_MARGIN = 0.05  # m before the first edge
CROSS_MARGIN = 0.03  # m past the last edge (more than a foot radius)


def trial_terrain(name: str, locomotion: bool, seed: int) -> Any:
    """The terrain of a trial: a standard name in its crossing or standing form (the rough
    field seeded with ``seed``), any other spec as given (presets drawn with ``seed``)."""
    from controllers.sim.terrain_spec import parse_terrain

    table = CROSSING_TERRAINS if locomotion else STANDING_TERRAINS
    if name in table:
        spec = table[name]
        if name == "rough":
            spec += f"{', ' if ':' in spec else ':'}seed={int(seed)}"
        return parse_terrain(spec)
    return parse_terrain(name, seed=seed)


def trial_duration(terrain: Any, robot: Any, vx: float, base: float, settle: float,
                   max_accel: float) -> float:
    """Seconds to walk across the feature at ``vx``: the rear-most foot of the standing
    robot (at the origin) past the last edge, at 1.3 times the nominal time plus the ramp up
    to ``vx`` and ``settle``; at least ``base``."""
    span = terrain.feature()
    if span is None:
        return base
    rear = float(robot.foot_positions(robot.standing_state())[:, 0].min())
    distance = span[1] + CROSS_MARGIN - rear + 0.1
    walk = 1.3 * distance / vx + 0.5 * vx / max_accel
    return max(base, round(settle + walk, 1))


def feature_status(terrain: Any, feet: np.ndarray, locomotion: bool, fell: bool
                   ) -> tuple[str, str]:
    """``(status, note)`` of a trial from its feet (n, 4, 3), world, m (module docstring).

    ``status`` is ``""`` (no feature: the flat baseline), ``"crossed"``, ``"stood on"``,
    ``"not crossed"`` (reached, fell or stopped on it: measured), ``"not reached"`` or
    ``"not on"`` (not measured); ``note`` says where the feet were.
    """
    span = None if terrain is None else terrain.feature()
    if span is None:
        return "", ""
    a, b = span
    if not locomotion:
        for when, row in (("at the start", feet[0]), ("at the end", feet[-1])):
            why = terrain.stand_check(row[:, :2])
            if why is not None:
                return "not on", f"{when}, {why}"
        return "stood on", f"the feet stood on the {terrain.name} from start to end"
    front, rear = float(feet[:, :, 0].max()), float(feet[-1, :, 0].min())
    if front < a - REACH_MARGIN:
        return "not reached", (f"the front-most foot got to x = {front:.2f} m, "
                               f"{a - front:.2f} m before the {terrain.name} at {a:.2f} m")
    if rear < b + CROSS_MARGIN:
        how = "" if fell else "stopped short: "
        return "not crossed", (f"{how}the rear-most foot at x = {rear:.2f} m, the last edge "
                               f"of the {terrain.name} at {b:.2f} m")
    return "crossed", f"every foot past the {terrain.name} ({a:.2f}..{b:.2f} m)"


def ground_under_feet(terrain: Any, feet: np.ndarray) -> np.ndarray | float:
    """Mean ground height under the four feet per row (n,), m; 0 without a terrain."""
    if terrain is None:
        return 0.0
    return terrain.height(feet[:, :, 0], feet[:, :, 1]).mean(axis=1)

