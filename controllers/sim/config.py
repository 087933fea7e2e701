"""Settings of a closed-loop simulation: :class:`SimConfig`, :class:`Push`, :class:`SensorNoise`."""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

from invopt.errors import ConfigError

__all__ = ["MAX_DURATION_S", "MAX_SEED", "Push", "SensorNoise", "SimConfig"]

#: Longest run, s (one hour: 1.8e6 ticks at 500 Hz; longer runs are split).
MAX_DURATION_S = 3600.0
#: Highest physics rate, Hz.
MAX_PHYSICS_HZ = 100_000.0
#: Largest seed (``numpy.random.default_rng`` takes non-negative integers).
MAX_SEED = 2**63 - 1


@dataclasses.dataclass(frozen=True)
class Push:
    """A constant external force on the base (at its centre of mass) over a time window.

    Attributes
    ----------
    t : float
        Start time, s.
    duration : float
        Length of the window, s. The force acts during every control tick whose start
        time lies in ``[t, t + duration)`` (pushes are quantised to control ticks).
    force_w : tuple of 3 float
        Force, world frame, N.
    """

    t: float = 5.0
    duration: float = 0.2
    force_w: tuple[float, float, float] = (0.0, 30.0, 0.0)


@dataclasses.dataclass(frozen=True)
class SensorNoise:
    """Standard deviations of white Gaussian noise on what the controller sees.

    The log records the true state; only the controller's input is noisy.
    Units: m, rad, m/s, rad/s.
    """

    base_pos: float = 0.0
    base_rot: float = 0.0
    base_lin_vel: float = 0.0
    base_ang_vel: float = 0.0
    q: float = 0.0
    dq: float = 0.0

    @property
    def any(self) -> bool:
        """Whether any noise is on."""
        return any(getattr(self, f.name) > 0 for f in dataclasses.fields(self))


@dataclasses.dataclass(frozen=True)
class SimConfig:
    """A closed-loop run in MuJoCo.

    Attributes
    ----------
    duration : float
        Simulated time, s.
    physics_hz : float
        Physics rate, Hz (1 kHz; must be an integer multiple of the controller's rate).
    seed : int
        Seed of all randomness (sensor noise), through ``numpy.random.default_rng``.
    initial : {"crouch", "stand"}
        Initial joint pose, the base level and the feet resting on the floor.
    pushes : tuple of Push
        External forces on the base.
    noise : SensorNoise
        Sensor noise on the controller's input.
    fall_height_min : float
        A fall: base height below this, m.
    fall_tilt_max : float
        A fall: angle between the base z axis and the world z axis above this, rad.
    collision_meshes : bool
        Add the URDF collision geometry (robot-floor contacts) besides the foot spheres.
    """

    duration: float = 10.0
    physics_hz: float = 1000.0
    seed: int = 0
    initial: Literal["crouch", "stand"] = "crouch"
    pushes: tuple[Push, ...] = ()
    noise: SensorNoise = dataclasses.field(default_factory=SensorNoise)
    fall_height_min: float = 0.07
    fall_tilt_max: float = 1.0
    collision_meshes: bool = False

    def check(self) -> None:
        """Check the values (against a controller's rate: :meth:`steps_per_tick`).

        Raises
        ------
        ConfigError
            Naming the key, on a duration that is not in (0, 1 h] or a seed not in
            [0, 2**63), a physics rate not in (0, 100 kHz], an unknown initial pose, fall
            limits out of range, a negative noise level or an empty push window.
        """
        if not (isinstance(self.duration, int | float) and 0 < self.duration <= MAX_DURATION_S):
            raise ConfigError(
                f"config key 'duration': expected a positive number of seconds up to "
                f"{MAX_DURATION_S:g} (one hour), found {self.duration!r}; split longer runs",
                key="duration",
            )
        if isinstance(self.seed, bool) or not (isinstance(self.seed, int)
                                               and 0 <= self.seed <= MAX_SEED):
            raise ConfigError(
                f"config key 'seed': expected an integer in [0, 2**63 - 1], found {self.seed!r}",
                key="seed",
            )
        if not 0 < self.physics_hz <= MAX_PHYSICS_HZ:
            raise ConfigError(
                f"config key 'physics_hz': expected a physics rate in (0, {MAX_PHYSICS_HZ:g}] "
                f"Hz, found {self.physics_hz!r} Hz",
                key="physics_hz",
            )
        if self.initial not in ("crouch", "stand"):
            raise ConfigError(
                f"config key 'initial': expected 'crouch' or 'stand', found {self.initial!r}",
                key="initial",
            )
        if self.fall_height_min < 0 or not 0 < self.fall_tilt_max <= math.pi:
            raise ConfigError(
                f"config keys 'fall_height_min', 'fall_tilt_max': expected a height >= 0 m and "
                f"a tilt in (0, pi] rad, found {self.fall_height_min!r}, {self.fall_tilt_max!r}",
                key="fall_tilt_max",
            )
        for f in dataclasses.fields(self.noise):
            if getattr(self.noise, f.name) < 0:
                raise ConfigError(
                    f"config key 'noise.{f.name}': expected a standard deviation >= 0, found "
                    f"{getattr(self.noise, f.name)!r}",
                    key=f"noise.{f.name}",
                )
        for i, push in enumerate(self.pushes):
            if push.duration <= 0:
                raise ConfigError(
                    f"config key 'pushes[{i}].duration': expected > 0 s, found {push.duration!r}",
                    key=f"pushes[{i}].duration",
                )

    def steps_per_tick(self, control_hz: float) -> int:
        """Physics steps per control tick of a controller at ``control_hz``: checks the
        config (:meth:`check`) and that the physics rate is an integer multiple of it.

        Raises
        ------
        ConfigError
            Naming the key, on a check of :meth:`check` or a control rate not in (0,
            physics rate] or not an integer fraction of it.
        """
        self.check()
        if not (0 < self.physics_hz <= MAX_PHYSICS_HZ and 0 < control_hz <= self.physics_hz):
            raise ConfigError(
                f"config key 'physics_hz': expected a physics rate in (0, {MAX_PHYSICS_HZ:g}] "
                f"Hz and a control rate in (0, physics rate], found physics "
                f"{self.physics_hz!r} Hz and control {control_hz!r} Hz",
                key="physics_hz",
            )
        ratio = self.physics_hz / control_hz
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ConfigError(
                f"config key 'physics_hz': expected an integer multiple of the controller's "
                f"{control_hz:g} Hz, found {self.physics_hz:g} Hz (ratio {ratio:.4g}); use e.g. "
                f"{control_hz * max(1, math.ceil(ratio)):g}",
                key="physics_hz",
            )
        return round(ratio)
