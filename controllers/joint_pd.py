"""Joint position control with a timed stand-up (MIT's JointPD state).

Every joint tracks a target with a PD law evaluated by the motor model at the
physics rate. The target moves from the measured initial joint angles
:math:`q_0` to the stand pose :math:`q_s` along a smoothstep over
:math:`T` seconds:

.. math::

    s(\\tau) = 3\\tau^2 - 2\\tau^3, \\quad \\tau = \\mathrm{clip}(t / T, 0, 1), \\qquad
    q_{des} = q_0 + s (q_s - q_0), \\quad \\dot q_{des} = \\frac{6 \\tau (1 - \\tau)}{T} (q_s - q_0)

    \\tau = \\tau_{ff} + K_p (q_{des} - q) + K_d (\\dot q_{des} - \\dot q), \\qquad
    \\tau_{ff,i} = -J_i^T f^{stat}_i

The optional feed-forward (``gravity_ff``, on by default; MIT's JointPD has none)
holds the static ground reactions :math:`f^{stat}` of
:func:`controllers.statics.static_foot_forces` through the Pinocchio leg Jacobians
:math:`J_i`: without it the Go2 sags 1.0 cm below its nominal height under the
scaled gains (measured), with it by less than 2 mm.

Gains. MIT's Mini Cheetah JointPD uses :math:`K_p = 80` N m/rad and
:math:`K_d = 1` N m s/rad (``cheetah_reference.md``). They are scaled to a robot
by its mass ratio to the Mini Cheetah (9 kg): a joint's static load is
:math:`\\propto m g l`, and the legs have about the Mini Cheetah's length, so
the same sag under gravity needs :math:`K_p \\propto m`; :math:`K_d` is scaled
alike (same damping ratio for a load inertia :math:`\\propto m`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from controllers.base import JointCommand, RobotState
from controllers.robots import Robot
from controllers.statics import static_foot_forces
from invopt.errors import ConfigError

__all__ = [
    "MINI_CHEETAH_KD",
    "MINI_CHEETAH_KP",
    "MINI_CHEETAH_MASS",
    "JointPDConfig",
    "JointPositionController",
    "scaled",
    "smoothstep",
]

MINI_CHEETAH_MASS = 9.0  # kg (Katz, Di Carlo, Kim, ICRA 2019)
MINI_CHEETAH_KP = 80.0  # N m/rad, JointPD state (cheetah_reference.md)
MINI_CHEETAH_KD = 1.0  # N m s/rad


def scaled(gain: float, ratio: float) -> float:
    """``gain * ratio`` rounded to 4 significant digits (readable configs)."""
    return float(f"{gain * ratio:.4g}")


def smoothstep(tau: float) -> tuple[float, float]:
    """:math:`s = 3\\tau^2 - 2\\tau^3` and :math:`ds/d\\tau` of ``tau`` clipped to [0, 1]."""
    tau = min(max(tau, 0.0), 1.0)
    return tau * tau * (3.0 - 2.0 * tau), 6.0 * tau * (1.0 - tau)


@dataclasses.dataclass(frozen=True)
class JointPDConfig:
    """Joint position controller settings.

    The field defaults are the Mini Cheetah's; :meth:`for_robot` scales the gains.

    Attributes
    ----------
    kp, kd : tuple of 3 float
        Joint PD gains per leg joint (ab/ad, hip, knee), N m/rad and N m s/rad.
    stand_q : tuple of 3 float or None
        Stand pose per leg, rad (``None``: the robot's nominal pose).
    stand_up_time : float
        Duration of the stand-up interpolation, s.
    gravity_ff : bool
        Feed forward the joint torques of the static ground reactions.
    control_hz : float
        Control rate, Hz.
    """

    kp: tuple[float, float, float] = (MINI_CHEETAH_KP,) * 3
    kd: tuple[float, float, float] = (MINI_CHEETAH_KD,) * 3
    stand_q: tuple[float, float, float] | None = None
    stand_up_time: float = 3.0
    gravity_ff: bool = True
    control_hz: float = 500.0

    @classmethod
    def for_robot(cls, robot: Robot, **changes: object) -> JointPDConfig:
        """Defaults with gains scaled by ``robot.mass / MINI_CHEETAH_MASS``."""
        r = robot.mass / MINI_CHEETAH_MASS
        base = cls(kp=(scaled(MINI_CHEETAH_KP, r),) * 3, kd=(scaled(MINI_CHEETAH_KD, r),) * 3)
        return dataclasses.replace(base, **changes)

    def check(self) -> None:
        """Raise :class:`ConfigError` naming the key on a bad value."""
        for key in ("kp", "kd"):
            if min(getattr(self, key)) < 0:
                raise ConfigError(
                    f"config key {key!r}: expected gains >= 0, found {getattr(self, key)}", key=key
                )
        if self.stand_up_time <= 0:
            raise ConfigError(
                f"config key 'stand_up_time': expected > 0 s, found {self.stand_up_time!r}",
                key="stand_up_time",
            )
        if self.control_hz <= 0:
            raise ConfigError(
                f"config key 'control_hz': expected > 0 Hz, found {self.control_hz!r}",
                key="control_hz",
            )


class JointPositionController:
    """PD on every joint towards a smoothstep stand-up trajectory.

    Parameters
    ----------
    robot : Robot
        The robot.
    config : JointPDConfig, optional
        Settings (default :meth:`JointPDConfig.for_robot`).
    """

    name = "position"

    def __init__(self, robot: Robot, config: JointPDConfig | None = None) -> None:
        self.config = JointPDConfig.for_robot(robot) if config is None else config
        self.config.check()
        self.robot = robot
        self.control_hz = float(self.config.control_hz)
        stand_q = self.config.stand_q
        self._q_stand = (
            robot.nominal_q.copy() if stand_q is None else np.tile(np.asarray(stand_q, float), 4)
        )
        self._kp = np.tile(np.asarray(self.config.kp, float), 4)
        self._kd = np.tile(np.asarray(self.config.kd, float), 4)
        self._q0 = self._q_stand.copy()
        self._t0 = 0.0

    def reset(self, state: RobotState) -> None:
        """Start the stand-up from the measured joint angles of ``state``."""
        self._q0 = np.array(state.q, float)
        self._t0 = float(state.t)

    def step(self, state: RobotState) -> JointCommand:
        """PD targets on the stand-up trajectory at ``state.t``."""
        T = self.config.stand_up_time
        s, ds = smoothstep((state.t - self._t0) / T)
        delta = self._q_stand - self._q0
        tau_ff, grf = np.zeros(12), None
        if self.config.gravity_ff:
            kin = self.robot.kinematics(state)
            grf = static_foot_forces(kin.foot_pos_w, kin.com_pos_w, self.robot.mass)
            tau_ff = -np.einsum("lji,lj->li", kin.J_leg_w, grf).ravel()
        return JointCommand(
            tau_ff=tau_ff,
            grf=grf,
            q_des=self._q0 + s * delta,
            dq_des=(ds / T) * delta,
            kp=self._kp,
            kd=self._kd,
            log={"ctrl.stand_phase": s},
        )
