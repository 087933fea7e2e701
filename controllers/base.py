"""The controller protocol shared by every controller and the simulation harness.

A controller sees a :class:`RobotState` (MuJoCo-free, world frame, joints in the
robot's canonical order) at its own rate and returns a :class:`JointCommand`:
feed-forward torques plus joint PD targets, which the harness's motor model
evaluates at the physics rate (as the Mini Cheetah's motor drivers do),
clipped to the torque limits.

Conventions: legs in MIT order FR, FL, HR, HL; per-leg arrays of shape (4, 3);
joints in canonical order (per leg: hip ab/ad, hip, knee), so that
``q.reshape(4, 3)`` gives per-leg joint angles; SI units.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Mapping
from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = ["Controller", "JointCommand", "LogRow", "RobotState"]


@dataclasses.dataclass
class RobotState:
    """State of a floating-base robot, as the controller sees it.

    Attributes
    ----------
    t : float
        Time, s.
    base_pos : ndarray (3,)
        Base position, world frame, m.
    base_quat : ndarray (4,)
        Base orientation, unit quaternion (w, x, y, z), base to world.
    base_lin_vel : ndarray (3,)
        Base linear velocity, world frame, m/s.
    base_ang_vel : ndarray (3,)
        Base angular velocity, world frame, rad/s.
    q, dq : ndarray (n_joints,)
        Joint positions (rad) and velocities (rad/s), canonical order.
    """

    t: float
    base_pos: np.ndarray
    base_quat: np.ndarray
    base_lin_vel: np.ndarray
    base_ang_vel: np.ndarray
    q: np.ndarray
    dq: np.ndarray

    def copy(self) -> RobotState:
        """A deep copy (arrays copied)."""
        return RobotState(
            self.t,
            *(np.array(getattr(self, f.name)) for f in dataclasses.fields(self)[1:]),
        )


@dataclasses.dataclass
class JointCommand:
    """What a controller commands for one control tick.

    The motor model applies, at every physics step until the next tick,

    .. math::

        \\tau = \\mathrm{clip}(\\tau_{ff} + K_p (q_{des} - q) + K_d (\\dot q_{des} - \\dot q),
        \\; -\\tau_{max}, \\tau_{max})

    Attributes
    ----------
    tau_ff : ndarray (n_joints,)
        Feed-forward torque, N m.
    q_des, dq_des : ndarray (n_joints,)
        Joint targets, rad and rad/s.
    kp, kd : ndarray (n_joints,)
        Joint PD gains, N m/rad and N m s/rad (zeros for pure torque control).
    grf : ndarray (4, 3) or None
        Ground-reaction forces on the robot the controller commands, world
        frame, N (``None`` if the controller commands none).
    log : mapping or None
        Extra per-tick values to log, column name (prefixed ``ctrl.``) -> value: a dict,
        or a :class:`LogRow` (names and one float array, which the harness copies at once).
    """

    tau_ff: np.ndarray
    q_des: np.ndarray
    dq_des: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    grf: np.ndarray | None = None
    log: Mapping[str, float] | None = None

    @classmethod
    def torque(cls, tau: np.ndarray, **kwargs: Any) -> JointCommand:
        """A pure torque command (zero PD gains)."""
        z = np.zeros_like(tau)
        return cls(np.asarray(tau, float), z, z.copy(), z.copy(), z.copy(), **kwargs)


class LogRow(Mapping[str, float]):
    """Per-tick log values as a read-only mapping over float arrays.

    The fast form of :attr:`JointCommand.log` for controllers that log many values
    (the MPC's plan): when ``names`` is the same tuple object every tick the harness
    copies ``array`` in one operation, and stores ``held`` only when it is a new object.

    Parameters
    ----------
    names : tuple of str
        Column names (``ctrl.`` prefixed); reuse one tuple object across ticks.
    array : ndarray
        Values of the names after the held ones, float64; copied every tick.
    index : mapping, optional
        ``name -> position`` in ``names`` (built on first lookup when not given).
    held : ndarray, optional
        Values of the first ``held.size`` names, held over several ticks (a plan made
        every few ticks): return the same array object while they hold and never modify
        it afterwards; a new object when they change.
    """

    __slots__ = ("_index", "array", "held", "names")

    def __init__(self, names: tuple[str, ...], array: np.ndarray,
                 index: Mapping[str, int] | None = None, held: np.ndarray | None = None
                 ) -> None:
        self.names, self.array, self.held = names, array, held
        self._index = index

    def __getitem__(self, name: str) -> float:
        if self._index is None:
            self._index = {n: i for i, n in enumerate(self.names)}
        i = self._index[name]
        p = 0 if self.held is None else self.held.size
        return float(self.held[i] if i < p else self.array[i - p])

    def __iter__(self) -> Iterator[str]:
        return iter(self.names)

    def __len__(self) -> int:
        return len(self.names)


@runtime_checkable
class Controller(Protocol):
    """What the simulation harness needs of a controller.

    Attributes
    ----------
    name : str
        Registry name (``position``, ``impedance``, ``mpc``...).
    config : dataclass
        The frozen configuration (logged in full).
    control_hz : float
        Rate at which :meth:`step` is called.
    """

    name: str
    config: Any
    control_hz: float

    def reset(self, state: RobotState) -> None:
        """Prepare for a run starting at ``state`` (clears all internal state)."""

    def step(self, state: RobotState) -> JointCommand:
        """Return the command for the tick at ``state.t``."""
