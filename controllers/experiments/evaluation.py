"""Closed-loop evaluation: stability (pushes, sensor noise) and adaptability (terrains).

A controller (registry name + config) runs short seeded trials in MuJoCo; each
trial is reduced to a :class:`TrialRecord` of survival and tracking errors
(:mod:`controllers.experiments.evaluation_metrics`: velocity error in the heading frame,
height error above the ground under the feet, tilt) over the window after ``settle``.
The settings and records are :mod:`controllers.experiments.evaluation_records`; both
modules' names are re-exported here.

Tracking for locomotion controllers (those with a registry command hook) is the
velocity error, for stands the height error and tilt; every record holds all
three. :func:`evaluate_stability` and :func:`evaluate_adaptability` return frozen
results with per-trial records, aggregates and a ``how`` text for the scorecard.
Terrain trials meet their terrain (:mod:`controllers.experiments.evaluation_terrain`): locomotion
controllers walk across the feature at ``terrain_vx``, stands stand on it, and every
record says whether that happened (``feature``, ``feature_note``).

Trials are independent and seeded from ``EvaluationConfig.seed`` before any is
run, so any executor of :mod:`invopt.parallel` (in this process, a local process pool, or
Dask) gives the records of the sequential one (wall times aside).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping
from typing import Any, Literal

import numpy as np

from controllers.experiments.evaluation_metrics import reference_height, run_trial, trial_metrics
from controllers.experiments.evaluation_records import (
    NOISE_UNIT,
    STANDARD_COMMAND,
    AdaptabilityResult,
    Aggregate,
    EvaluationConfig,
    StabilityResult,
    Trial,
    TrialRecord,
    noise_text,
    push_set,
)
from controllers.experiments.registry import get_entry
from controllers.sim.config import Push, SensorNoise, SimConfig
from invopt.errors import ConfigError
from invopt.parallel import Executor, ProcessExecutor, SequentialExecutor, make_executor

__all__ = [
    "NOISE_UNIT",
    "STANDARD_COMMAND",
    "AdaptabilityResult",
    "Aggregate",
    "EvaluationConfig",
    "Executor",
    "ProcessExecutor",
    "SequentialExecutor",
    "StabilityResult",
    "Trial",
    "TrialRecord",
    "evaluate_adaptability",
    "evaluate_stability",
    "make_executor",
    "noise_text",
    "push_set",
    "reference_height",
    "run_trial",
    "trial_metrics",
]


def _trial_seeds(seed: int, n: int) -> list[int]:
    return [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(n)]


def _setup(controller: str, robot: Any, config: Any, command: Mapping[str, Any] | None,
           ev: EvaluationConfig) -> tuple[Any, Any, Literal["velocity", "pose"]]:
    from controllers.robots import load_robot

    entry = get_entry(controller)
    bot = load_robot(robot) if isinstance(robot, str) else robot
    ev.check()
    if entry.command is None:
        if command:
            raise ConfigError(
                f"controller {controller!r} takes no locomotion command, found {dict(command)}; "
                "drop it, or evaluate a locomotion controller", key="command")
        return bot, entry.default_config(bot) if config is None else config, "pose"
    if config is None:
        config = entry.apply_command(entry.default_config(bot), **dict(STANDARD_COMMAND))
    if command:
        config = entry.apply_command(config, **dict(command))
    return bot, config, "velocity"


def _run(trials: list[Trial], executor: Executor | None) -> tuple[tuple[TrialRecord, ...], float]:
    start = time.perf_counter()
    records = tuple((executor or SequentialExecutor()).map(run_trial, trials))
    return records, time.perf_counter() - start


def _sim(ev: EvaluationConfig, seed: int, **changes: Any) -> SimConfig:
    return SimConfig(duration=ev.duration, seed=seed, initial=ev.initial, **changes)


def _push_label(p: Push) -> str:
    f = np.hypot(*p.force_w[:2])
    ang = math.degrees(math.atan2(p.force_w[1], p.force_w[0])) % 360
    return f"push {f:.0f} N toward {ang:.0f} deg for {p.duration:.3f} s at {p.t:.3f} s"


def evaluate_stability(controller: str, robot: Any = "go2", config: Any = None,
                       command: Mapping[str, Any] | None = None,
                       evaluation: EvaluationConfig | None = None,
                       executor: Executor | None = None) -> StabilityResult:
    """Survival and tracking under seeded pushes and sensor-noise levels (flat ground).

    Parameters
    ----------
    controller : str
        Registry name. Locomotion controllers get :data:`STANDARD_COMMAND` when
        ``config`` is ``None``; ``command`` (gait, vx, vy, yaw_rate) overrides it.
    robot : str or Robot
    config : frozen dataclass, optional
        The controller's config (default: the robot's defaults).
    evaluation : EvaluationConfig, optional
    executor : Executor, optional
        Default :class:`SequentialExecutor`.

    Raises
    ------
    UnknownNameError
        On an unknown controller or robot.
    ConfigError
        On a bad evaluation setting or a command given to a controller without one.
    """
    ev = EvaluationConfig() if evaluation is None else evaluation
    bot, config, tracking = _setup(controller, robot, config, command, ev)
    pushes = push_set(ev)
    seeds = _trial_seeds(ev.seed, len(pushes) + len(ev.noise_levels))
    trials = [Trial("push", _push_label(p), controller, bot, config,
                    _sim(ev, s, pushes=(p,)), None, ev.settle)
              for p, s in zip(pushes, seeds, strict=False)]
    for level, s in zip(ev.noise_levels, seeds[len(pushes):], strict=True):
        noise = SensorNoise(**{f.name: level * getattr(NOISE_UNIT, f.name)
                               for f in dataclasses.fields(SensorNoise)})
        trials.append(Trial("noise", f"sensor noise x{level:g}", controller, bot, config,
                            _sim(ev, s, noise=noise), None, ev.settle))
    records, wall = _run(trials, executor)
    how = (f"{len(pushes)} trials of {ev.duration:g} s on flat ground, each with one horizontal "
           f"push of {ev.push_force[0]:g}-{ev.push_force[1]:g} N for "
           f"{ev.push_duration[0]:g}-{ev.push_duration[1]:g} s starting at "
           f"{ev.push_time[0]:g}-{ev.push_time[1]:g} s (directions evenly spread), and "
           f"{len(ev.noise_levels)} trials with sensor noise x"
           f"{', x'.join(f'{v:g}' for v in ev.noise_levels)} of a unit noise ("
           f"{noise_text(NOISE_UNIT)}); initial pose {ev.initial}, errors from t = "
           f"{ev.settle:g} s, seed {ev.seed}; "
           f"tracking = {tracking} error")
    return StabilityResult(
        controller, bot.name, tracking, records,
        Aggregate.of(r for r in records if r.kind == "push"),
        Aggregate.of(r for r in records if r.kind == "noise"),
        Aggregate.of(records), how, wall)


def evaluate_adaptability(controller: str, robot: Any = "go2", config: Any = None,
                          command: Mapping[str, Any] | None = None,
                          evaluation: EvaluationConfig | None = None,
                          executor: Executor | None = None) -> AdaptabilityResult:
    """Survival and tracking on each terrain of ``evaluation.terrains``, and ratios to flat.

    Parameters and errors as :func:`evaluate_stability`; an unknown terrain name raises
    :class:`~invopt.errors.UnknownNameError`, a bad spec :class:`ConfigError`. Locomotion
    controllers walk every terrain trial (flat too) at ``terrain_vx`` straight ahead, each
    long enough to cross its feature; stands stand on it
    (:mod:`controllers.experiments.evaluation_terrain`). ``relative`` and ``excess`` hold, per
    terrain, the ratios and differences of ``vel_err_mean``, ``height_err_mean``,
    ``tilt_mean`` and ``distance`` to flat's (``nan`` when flat's value is 0 or flat is
    not evaluated).
    """
    from controllers.experiments import evaluation_terrain as et

    ev = EvaluationConfig() if evaluation is None else evaluation
    bot, config, tracking = _setup(controller, robot, config, command, ev)
    locomotion = tracking == "velocity"
    if locomotion:
        cmd = dataclasses.replace(config.command, vx=float(ev.terrain_vx), vy=0.0,
                                  yaw_rate=0.0, schedule=())
        config = dataclasses.replace(config, command=cmd)
    terrains = [et.trial_terrain(n, locomotion, ev.seed) for n in ev.terrains]
    seeds = _trial_seeds(ev.seed + 1, len(terrains))
    trials = []
    for name, t, s in zip(ev.terrains, terrains, seeds, strict=True):
        duration = (et.trial_duration(t, bot, ev.terrain_vx, ev.duration, ev.settle,
                                      config.command.max_accel) if locomotion else ev.duration)
        sim = SimConfig(duration=duration, seed=s, initial=ev.initial)
        trials.append(Trial("terrain", name, controller, bot, config, sim, t.config,
                            ev.settle, "cross" if locomotion else "stand"))
    records, wall = _run(trials, executor)
    by = {name: r for name, r in zip(ev.terrains, records, strict=True)}
    flat = by.get("flat")
    relative = {name: _compare(r, flat, ratio=True) for name, r in by.items()}
    excess = {name: _compare(r, flat, ratio=False) for name, r in by.items()}
    return AdaptabilityResult(controller, bot.name, tracking, records, by, relative, excess,
                              Aggregate.of(records), _adapt_how(ev, trials, terrains,
                                                                locomotion, tracking), wall)


def _adapt_how(ev: EvaluationConfig, trials: list[Trial], terrains: list[Any],
               locomotion: bool, tracking: str) -> str:
    from controllers.sim.terrain_text import describe

    parts = [f"{tr.label}: {describe(t)}, {tr.sim.duration:g} s"
             for tr, t in zip(trials, terrains, strict=True)]
    task = (f"the robot walks straight ahead at a commanded {ev.terrain_vx:g} m/s on every "
            "terrain (the scenario's own command is not used: the features lie ahead), each "
            "trial long enough to cross its feature; a trial counts when its feet crossed the "
            "feature" if locomotion else
            "the robot stands on each terrain's feature (on the slope, front feet on the "
            "first step, on the rough patch); a trial counts when its feet stood on it")
    return (f"one trial per terrain ({'; '.join(parts)}); {task}; no push or noise; initial "
            f"pose {ev.initial} placed at the origin heading +x; errors from t = "
            f"{ev.settle:g} s, height above the mean ground under the feet; seed {ev.seed}; "
            f"tracking = {tracking} error; ratios are terrain / flat")


def _compare(r: TrialRecord, flat: TrialRecord | None, ratio: bool) -> dict[str, float]:
    out = {}
    for key in ("vel_err_mean", "height_err_mean", "tilt_mean", "distance"):
        value, base = getattr(r, key), math.nan if flat is None else getattr(flat, key)
        out[key] = (value / base if base != 0 else math.nan) if ratio else value - base
    return out
