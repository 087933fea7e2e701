"""Settings and records of the closed-loop evaluation (:mod:`controllers.experiments.evaluation`).

:class:`EvaluationConfig` sizes the evaluation, :class:`Trial` is one run to make,
:class:`TrialRecord` its outcome (:mod:`controllers.experiments.evaluation_metrics`
reduces a log to it), :class:`Aggregate` a summary of records and
:class:`StabilityResult` / :class:`AdaptabilityResult` what the evaluation returns;
:func:`push_set` draws the seeded pushes and :data:`NOISE_UNIT` is one sensor-noise level.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable, Mapping
from typing import Any, Literal

import numpy as np

from controllers.sim.config import Push, SensorNoise, SimConfig
from invopt.errors import ConfigError

__all__ = ["NOISE_UNIT", "STANDARD_COMMAND", "AdaptabilityResult", "Aggregate",
           "EvaluationConfig", "StabilityResult", "Trial", "TrialRecord", "noise_text",
           "push_set"]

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
