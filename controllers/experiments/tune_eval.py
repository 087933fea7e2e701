"""One run of ``invopt tune``: a config on a terrain at a command and seed, reduced to the
objective's terms (:mod:`controllers.experiments.tune_space`).

A :class:`TuneJob` is picklable (names, a frozen config, numbers), so the runs of a batch
of trials go to any executor of :mod:`invopt.parallel`. The run is the evaluation's
terrain trial (:mod:`controllers.experiments.evaluation_terrain`): the terrain drawn with the seed,
the robot walking straight ahead at ``vx``, long enough to cross the feature; the MPC's
wall-clock fallback is off (``max_solve_time`` large) so that a run does not depend on
the machine's load.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

__all__ = ["TuneJob", "run_job"]

SETTLE = 1.0  # s: errors from here on


@dataclasses.dataclass(frozen=True)
class TuneJob:
    """One run: ``controller`` with ``config`` on ``terrain`` (a spec) at ``vx``, ``seed``."""

    controller: str
    robot: str
    config: Any
    terrain: str
    vx: float
    seed: int


def run_job(job: TuneJob) -> dict[str, Any]:
    """The run's ``survived``, ``crossed``, ``progress`` (share of the way across the
    feature, 1 when crossed), ``tracking`` (mean velocity error, m/s), ``cot`` (cost of
    transport), ``torque`` (peak torque over the limit), ``error`` (a toolkit error's
    message: the config could not run), ``fall_time`` (s), ``tick_s`` (mean controller
    time per tick, s) and ``rtf`` (real-time factor)."""
    from controllers.experiments.evaluation import trial_metrics
    from controllers.experiments.evaluation_terrain import (
        CROSS_MARGIN,
        feature_status,
        trial_duration,
    )
    from controllers.experiments.registry import get_entry
    from controllers.robots import load_robot
    from controllers.sim import SimConfig, Simulator
    from controllers.sim.terrain_spec import parse_terrain
    from invopt.errors import InvoptError

    out: dict[str, Any] = {"terrain": job.terrain, "vx": job.vx, "seed": job.seed}
    try:
        bot = load_robot(job.robot)
        entry = get_entry(job.controller)
        config = entry.apply_command(job.config, vx=job.vx, vy=0.0, yaw_rate=0.0)
        config = config.with_mpc(max_solve_time=1e3)
        terrain = parse_terrain(job.terrain, seed=job.seed)
        duration = trial_duration(terrain, bot, job.vx, 4.0, SETTLE, config.command.max_accel)
        result = Simulator(bot, SimConfig(duration=duration, seed=job.seed, initial="stand"),
                           terrain).run(entry.make(bot, config))
    except InvoptError as exc:
        return {**out, "survived": False, "crossed": False, "progress": 0.0,
                "tracking": math.nan, "cot": math.nan, "torque": math.nan,
                "error": f"{type(exc).__name__}: {exc}", "fall_time": None,
                "tick_s": math.nan, "rtf": math.nan}
    log = result.log
    feet = log.field("foot_pos")
    status, _ = feature_status(terrain, feet, True, result.fell)
    span = terrain.feature()
    if span is None:
        progress = 1.0 if not result.fell else float(log.t[-1] / duration)
    else:
        rear0 = float(feet[0, :, 0].min())
        need = span[1] + CROSS_MARGIN - rear0
        progress = float(np.clip((feet[-1, :, 0].min() - rear0) / need, 0.0, 1.0))
    crossed = status == "crossed" or (span is None and not result.fell)
    metrics = trial_metrics(log, bot, config, terrain, SETTLE)
    fall = log.meta.fall
    return {**out, "survived": not result.fell, "crossed": bool(crossed),
            "progress": 1.0 if crossed else progress, "tracking": metrics[0],
            **_energy(log, bot, SETTLE), "error": None,
            "fall_time": None if fall is None else float(fall["t"]),
            "tick_s": float(np.mean(log.frame["sim.compute_time"])),
            "rtf": result.real_time_factor}


def _energy(log: Any, robot: Any, settle: float) -> dict[str, float]:
    """Cost of transport and peak torque fraction over ``t >= settle`` (the run if shorter)."""
    t = log.t
    window = t >= settle if t[-1] > settle + 0.5 else np.ones(t.size, bool)
    tau, dq = log.field("tau")[window], log.field("dq")[window]
    dt = 1.0 / log.meta.control_hz
    work = float(np.sum(np.abs(tau * dq)) * dt)
    x = log.field("base_pos")[window, 0]
    dx = float(x[-1] - x[0]) if x.size else 0.0
    cot = work / (robot.mass * 9.81 * dx) if dx > 0.1 else math.inf
    peak = float(np.max(np.abs(tau) / np.asarray(robot.torque_limits, float))) if tau.size else 0
    return {"cot": cot, "torque": peak}
