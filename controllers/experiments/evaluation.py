"""Closed-loop evaluation: stability (pushes, sensor noise) and adaptability (terrains).

A controller (registry name + config) runs short seeded trials in MuJoCo; each
trial is reduced to a :class:`TrialRecord` of survival and tracking errors over
the window :math:`t \\ge t_s` (``settle``; the whole run if it fell before):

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
from collections.abc import Callable, Iterable, Mapping
from typing import Any, Literal

import numpy as np

from controllers.experiments.registry import get_entry
from controllers.sim.config import Push, SensorNoise, SimConfig
from invopt.errors import ConfigError
from invopt.parallel import Executor, ProcessExecutor, SequentialExecutor, make_executor

__all__ = [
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
    "run_trial",
]

STANDARD_COMMAND: Mapping[str, Any] = {"gait": "trot", "vx": 0.5}  # locomotion default command
# One noise level (x1): encoder 1 mrad / 0.02 rad/s, IMU tilt 5 mrad and rate 0.02 rad/s,
# estimator position 2 mm and velocity 0.02 m/s (chosen here, typical MEMS/encoder figures).
NOISE_UNIT = SensorNoise(base_pos=0.002, base_rot=0.005, base_lin_vel=0.02,
                         base_ang_vel=0.02, q=0.001, dq=0.02)


def noise_text(noise: SensorNoise) -> str:
    """Plain words and units of a :class:`SensorNoise` (standard deviations)."""
    return (f"standard deviations: base position {noise.base_pos * 1e3:g} mm, base "
            f"orientation {noise.base_rot * 1e3:g} mrad, base velocity {noise.base_lin_vel:g} "
            f"m/s, base angular velocity {noise.base_ang_vel:g} rad/s, joint angles "
            f"{noise.q * 1e3:g} mrad, joint velocities {noise.dq:g} rad/s")


@dataclasses.dataclass(frozen=True)
class EvaluationConfig:
    """Sizes of the evaluation (defaults: the standard one, about 14 trials of 4 s).

    Attributes
    ----------
    duration, settle : float
        Trial length and start of the measurement window, s.
    initial : {"stand", "crouch"}
        Initial pose of every trial.
    pushes : int
        Number of push trials; directions evenly spread over 360 degrees (random
        offset), magnitude, duration and start uniform in the ranges below.
    push_force, push_duration, push_time : tuple of 2 float
        Ranges of the push magnitude (N), duration (s) and start time (s).
    noise_levels : tuple of float
        Multiples of :data:`NOISE_UNIT`, one trial each (no push).
    terrains : tuple of str
        Terrain specs (:mod:`controllers.sim.terrain_spec`: names, presets such as
        ``stairs12``, ``NAME:key=value``); ``flat`` is the baseline. ``slope``, ``stairs``,
        ``rough`` and ``gaps`` take the forms of :mod:`controllers.experiments.evaluation_terrain`.
    terrain_vx : float
        Forward command of locomotion controllers on every terrain trial (flat included),
        m/s: the features lie ahead along +x.
    seed : int
        Seed of push draws, trial seeds and the random terrains.
    """

    duration: float = 4.0
    settle: float = 1.0
    initial: Literal["stand", "crouch"] = "stand"
    pushes: int = 8
    push_force: tuple[float, float] = (30.0, 80.0)
    push_duration: tuple[float, float] = (0.1, 0.2)
    push_time: tuple[float, float] = (1.5, 2.5)
    noise_levels: tuple[float, ...] = (1.0, 3.0)
    terrains: tuple[str, ...] = ("flat", "slope", "stairs", "rough")
    terrain_vx: float = 0.5
    seed: int = 0

    def check(self) -> None:
        """Raise :class:`ConfigError` naming the key on a bad value."""
        if not (self.duration > 0 and 0 <= self.settle < self.duration):
            raise ConfigError(
                f"evaluation keys 'duration', 'settle': expected duration > 0 and 0 <= settle "
                f"< duration, found {self.duration!r}, {self.settle!r}", key="settle")
        for key in ("push_force", "push_duration", "push_time"):
            lo, hi = getattr(self, key)
            if not 0 <= lo <= hi:
                raise ConfigError(f"evaluation key {key!r}: expected 0 <= low <= high, found "
                                  f"{(lo, hi)!r}", key=key)
        if self.pushes > 0 and self.push_time[1] + self.push_duration[1] > self.duration:
            raise ConfigError(
                f"evaluation key 'push_time': pushes must end within the {self.duration:g} s "
                f"trial, found pushes up to {self.push_time[1] + self.push_duration[1]:g} s; "
                "lengthen 'duration' or move 'push_time' earlier", key="push_time")
        if not (isinstance(self.terrain_vx, int | float) and 0.05 <= self.terrain_vx <= 3.0):
            raise ConfigError(f"evaluation key 'terrain_vx': expected a forward speed in "
                              f"[0.05, 3] m/s, found {self.terrain_vx!r}", key="terrain_vx")
        if self.pushes < 0 or min(self.noise_levels, default=0.0) < 0:
            raise ConfigError(
                f"evaluation keys 'pushes', 'noise_levels': expected >= 0, found "
                f"{self.pushes!r}, {self.noise_levels!r}", key="pushes")


@dataclasses.dataclass(frozen=True)
class Trial:
    """One closed-loop run to evaluate (picklable: the robot pickles as its spec)."""

    kind: Literal["push", "noise", "terrain"]
    label: str
    controller: str
    robot: Any
    config: Any
    sim: SimConfig
    terrain: Any = None  # a terrain config (FlatConfig...) or None
    settle: float = 1.0
    check: Literal["cross", "stand"] | None = None  # what the trial must do on its terrain


@dataclasses.dataclass(frozen=True)
class TrialRecord:
    """Outcome of one trial (errors over the measurement window; see the module text).

    ``kind`` (push / noise / terrain), ``label`` (what was done), ``seed`` (of the run),
    ``survived`` (else ``fall_time``, s, and ``fall_reason``), the mean and maximum of
    the velocity error (m/s), the height error (m) and the tilt (rad), ``distance`` (base
    progress along x, m) and ``wall_time`` (s; the only field that differs between runs);
    terrain trials: ``feature`` (:func:`controllers.experiments.evaluation_terrain.feature_status`:
    crossed, stood on, not crossed, not reached, not on; empty without a feature) and
    ``feature_note`` (where the feet were).
    """

    kind: str
    label: str
    seed: int
    survived: bool
    fall_time: float | None
    fall_reason: str | None
    vel_err_mean: float
    vel_err_max: float
    height_err_mean: float
    height_err_max: float
    tilt_mean: float
    tilt_max: float
    distance: float
    wall_time: float
    feature: str = ""
    feature_note: str = ""

    @property
    def measured(self) -> bool:
        """Whether the trial measured its terrain: a fall, or the feature crossed (stood
        on, for a stand) or reached; ``False`` when it never got to the feature."""
        return self.feature not in ("not reached", "not on") or not self.survived


@dataclasses.dataclass(frozen=True)
class Aggregate:
    """Survival rate, means of the per-trial means and maxima of the maxima."""

    n: int
    survival_rate: float
    vel_err_mean: float
    vel_err_max: float
    height_err_mean: float
    height_err_max: float
    tilt_mean: float
    tilt_max: float

    @classmethod
    def of(cls, records: Iterable[TrialRecord]) -> Aggregate:
        """Aggregate of ``records`` (NaN errors when there are none)."""
        rs = list(records)

        def stat(name: str, fn: Callable[[Any], float]) -> float:
            return float(fn([getattr(r, name) for r in rs])) if rs else math.nan

        return cls(len(rs), stat("survived", np.mean),
                   stat("vel_err_mean", np.mean), stat("vel_err_max", np.max),
                   stat("height_err_mean", np.mean), stat("height_err_max", np.max),
                   stat("tilt_mean", np.mean), stat("tilt_max", np.max))


@dataclasses.dataclass(frozen=True)
class StabilityResult:
    """Pushes and sensor noise. ``tracking`` names the primary error (velocity or pose)."""

    controller: str
    robot: str
    tracking: Literal["velocity", "pose"]
    trials: tuple[TrialRecord, ...]
    push: Aggregate
    noise: Aggregate
    overall: Aggregate
    how: str
    wall_time: float


@dataclasses.dataclass(frozen=True)
class AdaptabilityResult:
    """Terrains. ``relative[name][metric]`` is the terrain's value over flat's, ``excess``
    the difference (useful when flat's error is nearly 0, as for a stand)."""

    controller: str
    robot: str
    tracking: Literal["velocity", "pose"]
    trials: tuple[TrialRecord, ...]
    by_terrain: Mapping[str, TrialRecord]
    relative: Mapping[str, Mapping[str, float]]
    excess: Mapping[str, Mapping[str, float]]
    overall: Aggregate
    how: str
    wall_time: float


def push_set(config: EvaluationConfig) -> tuple[Push, ...]:
    """The seeded pushes: horizontal, direction :math:`2\\pi k / n + \\phi_0`, draws uniform."""
    rng = np.random.default_rng([config.seed, 1])
    n, phase = config.pushes, rng.uniform(0, 2 * np.pi)
    pushes = []
    for k in range(n):
        angle = phase + 2 * np.pi * k / n
        force = rng.uniform(*config.push_force)
        pushes.append(Push(t=round(float(rng.uniform(*config.push_time)), 3),
                           duration=round(float(rng.uniform(*config.push_duration)), 3),
                           force_w=(float(force * np.cos(angle)), float(force * np.sin(angle)),
                                    0.0)))
    return tuple(pushes)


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
