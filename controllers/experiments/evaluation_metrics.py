"""A trial's log reduced to its record: survival and tracking errors.

:func:`run_trial` runs one seeded trial in MuJoCo and reduces its log to a
:class:`~controllers.experiments.evaluation_records.TrialRecord` of survival and
tracking errors (:func:`trial_metrics`) over the window :math:`t \\ge t_s` (``settle``;
the whole run if it fell before):

* velocity error :math:`e_v = \\lVert R_z(\\psi)^T v_{xy} - v^{cmd}_{xy} \\rVert` (heading
  frame, m/s) against the tracked command (the log's ``cmd_vel`` or ``ctrl.cmd``
  columns, else the config's ``command`` through its rate limiter, else zero);
* height error :math:`e_z = |z - \bar h - z_{ref}|` (m), the base height above the
  local ground, :math:`\bar h` the mean ground height under the four feet
  (:meth:`controllers.sim.terrain.Terrain.height`; on a step edge the ground under the
  base point jumps by the rise, under the feet it does not), against the controller's
  reference (``body_height``, the stand pose's height, else the robot's nominal stance
  height);
* tilt :math:`\\theta = \\arccos(1 - 2(q_x^2 + q_y^2))` (rad), the angle between the
  base z axis and the vertical (an upright reference).

Every record holds all three; the evaluation's ``tracking`` says which is primary (the
velocity error for locomotion controllers, the height error and tilt for stands).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from controllers.experiments.evaluation_records import Trial, TrialRecord
from controllers.experiments.registry import get_entry

__all__ = ["reference_height", "run_trial", "trial_metrics"]


def run_trial(trial: Trial) -> TrialRecord:
    """Run one trial and reduce its log to a :class:`TrialRecord`."""
    from controllers.experiments.evaluation_terrain import feature_status
    from controllers.sim.runner import Simulator
    from controllers.sim.terrain import terrain_from_config

    terrain = None if trial.terrain is None else terrain_from_config(trial.terrain)
    entry = get_entry(trial.controller)
    start = time.perf_counter()
    result = Simulator(trial.robot, trial.sim, terrain).run(entry.make(trial.robot, trial.config))
    wall = time.perf_counter() - start
    m = trial_metrics(result.log, trial.robot, trial.config, terrain, trial.settle)
    fall = result.log.meta.fall
    status = ("", "") if trial.check is None else feature_status(
        terrain, result.log.field("foot_pos"), trial.check == "cross", result.fell)
    return TrialRecord(trial.kind, trial.label, trial.sim.seed, not result.fell,
                       None if fall is None else float(fall["t"]),
                       None if fall is None else str(fall["reason"]), *m, wall, *status)


def trial_metrics(log: Any, robot: Any, config: Any, terrain: Any,
                  settle: float) -> tuple[float, ...]:
    """``(e_v mean, max, e_z mean, max, tilt mean, max, distance)`` of a log (module text)."""
    t, p, quat = log.t, log.field("base_pos"), log.field("base_quat")
    window = t >= settle if t[-1] >= settle else np.ones(t.size, bool)
    w, x, y, z = quat.T
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    v = log.field("base_lin_vel")
    v_h = np.stack([np.cos(yaw) * v[:, 0] + np.sin(yaw) * v[:, 1],
                    -np.sin(yaw) * v[:, 0] + np.cos(yaw) * v[:, 1]], axis=1)
    e_v = np.linalg.norm(v_h - _commanded(log, config), axis=1)[window]
    from controllers.experiments.evaluation_terrain import ground_under_feet

    ground = ground_under_feet(terrain, log.field("foot_pos"))
    e_z = np.abs(p[:, 2] - ground - reference_height(robot, config))[window]
    tilt = np.arccos(np.clip(1 - 2 * (x * x + y * y), -1.0, 1.0))[window]
    return (float(e_v.mean()), float(e_v.max()), float(e_z.mean()), float(e_z.max()),
            float(tilt.mean()), float(tilt.max()), float(p[-1, 0] - p[0, 0]))


def _commanded(log: Any, config: Any) -> np.ndarray:
    """Tracked (vx, vy) per tick: logged command columns, else the config's filtered command."""
    cols = log.frame.columns
    for names in (("cmd_vel.x", "cmd_vel.y"), ("ctrl.cmd.vx", "ctrl.cmd.vy")):
        if all(n in cols for n in names):
            return log.frame[list(names)].to_numpy(float)
    command = getattr(config, "command", None)
    if command is None:
        return np.zeros((log.t.size, 2))
    from controllers.commands import CommandFilter

    filt = CommandFilter(command, 1.0 / log.meta.control_hz)
    return np.array([filt(tk)[:2] for tk in log.t])


def reference_height(robot: Any, config: Any) -> float:
    """Base height the controller aims for above the ground, m.

    ``config.body_height`` when positive, else the height of ``config.stand_q`` (a
    stand pose per leg) on flat ground, else the robot's nominal stance height.
    """
    if getattr(config, "body_height", 0.0) > 0:
        return float(config.body_height)
    stand_q = getattr(config, "stand_q", None)
    if stand_q is not None:
        return robot.height_on_ground(np.tile(np.asarray(stand_q, float), 4))
    return float(robot.nominal_height)
