"""The locomotion stack's MPC inputs, replayed from a log that carries no plans.

A real robot's log (or an imported one) has states, contacts, foot positions, commands
and the applied forces, but not what the MPC was given at each solve. To fit the MPC
class to such a log (:class:`invopt.inverse.mpc.InverseMPC`) the inputs of every solve
are rebuilt by running the stack's own code on the logged states:
:class:`controllers.stack.LocomotionController` steps through the log tick by tick with
its force planner replaced (as :class:`controllers.qgradient.QGradientController`
replaces it), so the yaw unwrap, the reference integration and its clamps, the
ground-plane filter, the whole-body CoM and the centroidal angular velocity are the
stack's, to round-off. Three things come from the log instead of the controller:

* the **velocity command**: the tracked command ``ctrl.cmd.{vx,vy,yaw_rate}`` when
  logged, else ``cmd_vel.{x,y,yaw}`` through the stack's rate limiter, else the logged
  controller config's command (schedule and rate limits) replayed;
* the **contact schedule**: a foot is scheduled in stance at a tick when its applied
  force is non-zero (the stack applies the MPC's force on the scheduled stance feet
  only), and the future schedule of a solve is the realised one at the ticks of its
  steps (:func:`invopt.inverse.mpc_inputs.future_contacts`) -- the foot sensors are not
  used (a foot lands 10-20 ms after its scheduled touchdown);
* the **solve ticks**: every ``period`` ticks from ``phase``
  (:func:`invopt.inverse.mpc_inputs.solve_period`, from the applied forces).

The MPC weights of a logged config are never read (the replay never solves a QP).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from controllers.base import RobotState
from controllers.stack import LocomotionConfig, LocomotionController
from invopt.errors import ConfigError
from invopt.inverse.mpc_inputs import (
    MPCInputs,
    applied_forces,
    future_contacts,
    scheduled_contacts,
    solve_period,
)
from invopt.log import Log
from invopt.srb import world_inertia

__all__ = ["StackReplay", "replay_config"]

def replay_config(log: Log, robot: Any) -> LocomotionConfig:
    """The stack's conventions for ``log``: its logged locomotion config (weights set to
    one, never used; contact detection and perception off), else the defaults of
    :meth:`LocomotionConfig.for_robot`."""
    from invopt.config import from_dict

    raw = dict(log.meta.controller_config or {})
    if raw and "max_position_error" in raw:
        raw.pop("state_weights", None)
        raw.pop("force_weight", None)
        raw["stepping"] = "gait"  # contacts come from the log, never from a scheduler
        cfg = from_dict(raw, LocomotionConfig, base=LocomotionConfig.for_robot(robot))
    else:
        cfg = LocomotionConfig.for_robot(robot)
    # the contacts come from the log, and a replay has no height scanner: contact
    # detection and perception off (a log made with them follows other conventions)
    return dataclasses.replace(
        cfg, mpc=dataclasses.replace(cfg.mpc, state_weights=(1.0,) * 12, force_weight=1.0,
                                     max_solve_time=1e9),
        perception=dataclasses.replace(cfg.perception, enabled=False),
        contact_detection=dataclasses.replace(cfg.contact_detection, enabled=False))


@dataclasses.dataclass
class _Snapshot:
    """What the stack had at one solve tick (everything its reference is made from)."""

    tick: int
    x0: np.ndarray
    feet: np.ndarray
    v_des_w: np.ndarray
    yaw_rate: float
    yaw_des: float
    pos_des: tuple[float, float]
    ground: tuple[float, float, float]


class _LoggedCommand:
    """Stands in for the stack's command filter: the tracked command of each tick."""

    def __init__(self, values: np.ndarray, control_hz: float) -> None:
        self.values, self.hz = values, control_hz

    def reset(self) -> None:
        pass

    def advance(self, t: float) -> list[float]:
        return self.values[round(t * self.hz)].tolist()


class _ReplayController(LocomotionController):
    """The stack stepping through logged states; its planner records instead of solving."""

    def __init__(self, robot: Any, config: LocomotionConfig) -> None:
        super().__init__(robot, config)
        self.snapshots: list[_Snapshot] = []
        self._replay_contacts: np.ndarray = np.ones((1, 4), bool)
        self.offset = 0

    def _schedule(self, t: float, s: Any, R: np.ndarray, kin: Any, v_des_w: np.ndarray,
                  mpc_tick: bool) -> tuple[np.ndarray, np.ndarray, float, float]:
        row = self.tick - 1 - self.offset
        return self._replay_contacts[row].copy(), np.zeros(4), 1.0, 1.0

    def _solve(self, t: float, x0: np.ndarray, feet_w: np.ndarray, v_des_w: np.ndarray,
               yaw_rate: float, contact: np.ndarray) -> None:
        self.snapshots.append(_Snapshot(self.tick - 1 - self.offset, x0.copy(),
                                        np.array(feet_w, float), v_des_w.copy(),
                                        float(yaw_rate), self.yaw_des, self.pos_des,
                                        self.ground.coef))

    def _leg_torques(self, *args: Any) -> tuple[np.ndarray, np.ndarray]:
        return self._zeros, np.zeros((4, 3))

    def reference(self, snap: _Snapshot, horizon: int, dt: float) -> np.ndarray:
        """The stack's :math:`X_{ref}` of a recorded solve, for a horizon and MPC step."""
        self._ref_steps = (np.arange(horizon) + 1.0) * dt
        self._ref_template = np.zeros((horizon, 12))
        self._ref_template[:, 5] = self.z_com_ref
        self.yaw_des, self.pos_des, self.ground.coef = snap.yaw_des, snap.pos_des, snap.ground
        return self._reference(snap.v_des_w, snap.yaw_rate)


class StackReplay:
    """The MPC inputs of every solve of a plan-less log, by the stack's conventions.

    Parameters
    ----------
    log : Log
        States (``base_*``, ``q``, ``dq``), applied forces ``grf`` (or, when
        ``meta.commands_grf`` is false, ``contact_force``), optionally the command.
    robot : controllers.robots.Robot, optional
        Default: ``load_robot(log.meta.robot)``.
    period, phase : int, optional
        Solve period and first solve tick (default: detected from the forces,
        :func:`invopt.inverse.mpc_inputs.solve_period`).

    Attributes
    ----------
    period, phase : int
    period_support : dict
        What the detection measured (``invopt.inverse.mpc_inputs.solve_period``).
    control_hz : float
    force_source : str
        ``"grf"`` (commanded) or ``"contact_force"`` (measured).
    command_source : str
    """

    def __init__(self, log: Log, robot: Any = None, period: int | None = None,
                 phase: int | None = None) -> None:
        if robot is None:
            from controllers.robots import load_robot

            robot = load_robot(log.meta.robot)
        self.robot, self.log = robot, log
        self.config = replay_config(log, robot)
        self.control_hz = float(log.meta.control_hz or self.config.control_hz)
        self.forces, self.force_source = applied_forces(log)
        detected = (solve_period(self.forces) if period is None or phase is None else
                    {"period": period, "phase": phase, "given": True})
        self.period = int(period if period is not None else detected["period"])
        self.phase = int(phase if phase is not None else detected["phase"])
        self.period_support = detected
        self.contacts = scheduled_contacts(self.forces)
        self._run()

    def _command(self) -> tuple[np.ndarray | None, str]:
        frame = self.log.frame
        cols = ["ctrl.cmd.vx", "ctrl.cmd.vy", "ctrl.cmd.yaw_rate"]
        if all(c in frame.columns for c in cols):
            return frame[cols].to_numpy(float), "ctrl.cmd (the tracked command)"
        if self.log.has("cmd_vel"):
            from controllers.commands import CommandFilter

            raw = self.log.field("cmd_vel")
            out = np.empty_like(raw)
            flt = CommandFilter(dataclasses.replace(self.config.command, schedule=()),
                                1.0 / self.control_hz)
            for k, target in enumerate(raw.tolist()):
                flt._constant = tuple(target)  # the filter's target: this tick's command
                out[k] = flt.advance(k / self.control_hz)
            return out, "cmd_vel through the stack's rate limiter"
        return None, "the logged controller config's command (replayed)"

    def _run(self) -> None:
        cfg = self.config.with_mpc(iterations_between_mpc=self.period)
        ctrl = _ReplayController(self.robot, cfg)
        values, self.command_source = self._command()
        if values is not None:
            ctrl.cmd_filter = _LoggedCommand(values, self.control_hz)
        log = self.log
        n = len(log)
        ctrl._replay_contacts = self.contacts
        fields = [log.field(k) for k in ("base_pos", "base_quat", "base_lin_vel",
                                         "base_ang_vel", "q", "dq")]
        start = (-self.phase) % self.period  # the stack's tick of the log's first row
        state = RobotState(0.0, *(f[0] for f in fields))
        ctrl.reset(state)
        ctrl.tick = start
        ctrl.offset = start
        if values is not None:
            ctrl.cmd_filter.values = np.vstack([np.repeat(values[:1], start, axis=0), values])
        times = np.asarray(log.t, float)
        for k in range(n):
            state = RobotState(float(times[k]), *(f[k] for f in fields))
            ctrl.step(state)
        self._ctrl = ctrl
        self.snapshots = ctrl.snapshots

    def inputs(self, horizon: int, dt_ticks: int | None = None) -> MPCInputs:
        """The inputs of every solve with a complete future in the log.

        Parameters
        ----------
        horizon : int
            Steps :math:`N`.
        dt_ticks : int, optional
            MPC step in control ticks (default: the solve period).
        """
        dt_ticks = self.period if dt_ticks is None else int(dt_ticks)
        if horizon < 1 or dt_ticks < 1:
            raise ConfigError(f"expected a horizon and an MPC step of at least 1, found "
                              f"{horizon} and {dt_ticks} ticks", key="horizon")
        dt = dt_ticks / self.control_hz
        n = len(self.log)
        snaps = [s for s in self.snapshots if s.tick + (horizon - 1) * dt_ticks < n]
        if not snaps:
            raise ConfigError(f"the log ({n} ticks) is shorter than one MPC horizon of "
                              f"{horizon} steps of {dt_ticks} ticks", key="horizon")
        ticks = np.array([s.tick for s in snaps])
        I_b = np.asarray(self.robot.inertia_body, float)
        yaw = np.array([s.x0[2] for s in snaps])
        steps = ticks[:, None] + dt_ticks * np.arange(horizon)[None, :]
        return MPCInputs(
            ticks=ticks,
            x0=np.array([s.x0 for s in snaps]),
            X_ref=np.array([self._ctrl.reference(s, horizon, dt) for s in snaps]),
            contacts=future_contacts(self.contacts, ticks, horizon, dt_ticks),
            r=np.array([s.feet - s.x0[3:6] for s in snaps]),
            yaw=yaw,
            inertia_w=np.array([world_inertia(I_b, y) for y in yaw.tolist()]),
            targets=self.forces[ticks], future=self.forces[steps],
            mass=float(self.robot.mass), mu=float(self.config.mpc.mu),
            f_max=float(self.config.mpc.f_max),
            dt=dt, horizon=int(horizon), dt_ticks=dt_ticks, period=self.period,
            control_hz=self.control_hz, source="replayed from the log (stack conventions)",
        )
