"""Configuration of the locomotion stack (:mod:`controllers.stack`): its sections, the
leg-utility variant, and the CLI command folded into it."""

from __future__ import annotations

import dataclasses
from typing import Any, Literal

from controllers.commands import CommandConfig
from controllers.contact import ContactDetectionConfig
from controllers.convex_mpc import MINI_CHEETAH_MASS, MIT_FORCE_WEIGHT, MPCConfig
from controllers.footstep import FootstepConfig
from controllers.gait import GaitConfig
from controllers.ground import GroundConfig
from controllers.leg_utility import LegUtilityConfig
from controllers.perception.config import PerceptionConfig
from controllers.swing import SwingConfig
from invopt.config import FLAT
from invopt.errors import ConfigError

__all__ = ["LegUtilityLocomotionConfig", "LocomotionConfig", "apply_command"]


@dataclasses.dataclass(frozen=True)
class LocomotionConfig:
    """Configuration of the locomotion stack.

    Attributes
    ----------
    mpc : MPCConfig
        The convex MPC's parameters; its keys are top-level in TOML (``horizon = 10``,
        not ``[mpc]``: :data:`invopt.config.FLAT`).
    control_hz : float
        Control rate, Hz (MIT: 500).
    stepping : {"gait", "leg_utility"}
        Contact scheduling.
    body_height : float
        Base height reference, m (0: the robot's nominal stance height).
    max_position_error : float
        Integrated x, y reference kept within this distance of the CoM, m (MIT: 0.1).
    max_yaw_error : float
        Integrated yaw reference kept within this angle of the yaw, rad.
    angular_velocity : {"base", "centroidal"}
        The MPC's :math:`\\omega` in :math:`x_0`: the base's (MIT) or the whole body's,
        :math:`I_w^{-1} L_G` (default: the Go2's legs are half its mass, and their motion
        shakes the base's angular velocity).
    gait, footstep, swing, leg_utility, command, ground, perception
        Sub-configurations (TOML tables); ``ground``: the ground-plane estimate of
        :mod:`controllers.ground` (height, footholds and body attitude on slopes and steps);
        ``perception``: the height scanner and elevation map of
        :mod:`controllers.perception` (off by default); ``contact_detection``: early and
        late touchdowns and the stumble reflex of :mod:`controllers.contact` (off by
        default).
    """

    mpc: MPCConfig = dataclasses.field(default_factory=MPCConfig, metadata={FLAT: True})
    control_hz: float = 500.0
    stepping: Literal["gait", "leg_utility"] = "gait"
    body_height: float = 0.0
    max_position_error: float = 0.1
    max_yaw_error: float = 0.2
    angular_velocity: Literal["base", "centroidal"] = "centroidal"
    gait: GaitConfig = dataclasses.field(default_factory=GaitConfig)
    footstep: FootstepConfig = dataclasses.field(default_factory=FootstepConfig)
    swing: SwingConfig = dataclasses.field(default_factory=SwingConfig)
    leg_utility: LegUtilityConfig = dataclasses.field(default_factory=LegUtilityConfig)
    command: CommandConfig = dataclasses.field(default_factory=CommandConfig)
    ground: GroundConfig = dataclasses.field(default_factory=GroundConfig)
    perception: PerceptionConfig = dataclasses.field(default_factory=PerceptionConfig)
    contact_detection: ContactDetectionConfig = dataclasses.field(
        default_factory=ContactDetectionConfig)

    @classmethod
    def for_robot(cls, robot: Any) -> LocomotionConfig:
        """Defaults scaled to ``robot``: MIT's Mini Cheetah (9 kg) ``f_max`` = 120 N scaled by
        :math:`m / 9`, ``force_weight`` = 4e-5 scaled by :math:`(9 / m)^2`."""
        ratio = robot.mass / MINI_CHEETAH_MASS
        return cls(mpc=MPCConfig(f_max=round(120.0 * ratio, 1),
                                 force_weight=float(f"{MIT_FORCE_WEIGHT / ratio**2:.3g}")))

    def check(self) -> None:
        """The checks across sections (each section checks its own values): the
        perception's scan and log rates at most the control rate, when it is on.

        Raises
        ------
        ConfigError
            Naming the key.
        """
        p = self.perception
        if p.enabled and (p.update_hz > self.control_hz or p.log_hz > self.control_hz):
            raise ConfigError(f"perception.update_hz / log_hz: expected at most the control "
                              f"rate {self.control_hz:g} Hz, found {p.update_hz:g} / "
                              f"{p.log_hz:g} Hz", key="perception.update_hz")

    def with_mpc(self, **changes: Any) -> LocomotionConfig:
        """A copy with ``changes`` to the MPC's parameters (``horizon=8``)."""
        return dataclasses.replace(self, mpc=dataclasses.replace(self.mpc, **changes))


@dataclasses.dataclass(frozen=True)
class LegUtilityLocomotionConfig(LocomotionConfig):
    """:class:`LocomotionConfig` with leg-utility stepping (the ``leg-utility`` controller)."""

    stepping: Literal["gait", "leg_utility"] = "leg_utility"


def apply_command(config: LocomotionConfig, gait: str | None = None, vx: float | None = None,
                  vy: float | None = None, yaw_rate: float | None = None) -> LocomotionConfig:
    """Fold a CLI command (``--gait``, ``--vx``, ``--vy``, ``--yaw-rate``) into ``config``.

    Raises
    ------
    UnknownNameError
        If ``gait`` is not a gait of the table.
    """
    from controllers.gait import GAITS

    if gait is not None and gait.replace("-", "_") not in GAITS:
        from invopt.errors import UnknownNameError

        raise UnknownNameError("gait", gait, list(GAITS))
    cmd = {k: float(v) for k, v in (("vx", vx), ("vy", vy), ("yaw_rate", yaw_rate))
           if v is not None}
    changes: dict[str, Any] = {"command": dataclasses.replace(config.command, **cmd)}
    if gait is not None:
        changes["gait"] = dataclasses.replace(config.gait, name=gait.replace("-", "_"))
    return dataclasses.replace(config, **changes)
