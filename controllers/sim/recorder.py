"""Preallocated per-tick buffers of a run, turned into an :class:`invopt.log.Log`.

The base and joint state of a tick is one row of a single buffer (the fields ``base_pos``
to ``dq`` are column views of it), filled by one copy of the harness's state row
(:meth:`Recorder.record_state_row`); a controller's
:class:`~controllers.base.LogRow` is one row copy, its held values (a plan that changes
every few ticks) are kept once per change and forward-filled by :meth:`Recorder.finish`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from controllers.base import JointCommand, LogRow
from invopt.errors import ConfigError, InvoptError
from invopt.log import Log, LogMeta

__all__ = ["Recorder"]

_SHAPES = {
    "t": (),
    "base_pos": (3,),
    "base_quat": (4,),
    "base_lin_vel": (3,),
    "base_ang_vel": (3,),
    "q": (12,),
    "dq": (12,),
    "tau": (12,),
    "foot_pos": (4, 3),
    "contact": (4,),
    "grf": (4, 3),
    "com_pos": (3,),
    "com_vel": (3,),
    "contact_force": (4, 3),
}
# Fields stored as one row per tick, in this order (RobotState's arrays).
_STATE = ("base_pos", "base_quat", "base_lin_vel", "base_ang_vel", "q", "dq")
# Values per tick besides the controller's: the fields, the push, the compute time.
_BASE_WIDTH = sum(int(np.prod(s)) for s in _SHAPES.values()) + 7


def _available_memory() -> int | None:
    """Bytes of memory available to new allocations (Linux ``MemAvailable``), else None."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def _check_memory(n: int, width: int) -> None:
    """Refuse a run whose log would not fit in memory: ``n`` ticks of ``width`` float64
    values, held twice (the buffers, then the log's frame)."""
    need = 2 * 8 * n * width
    available = _available_memory()
    if available is not None and need > available:
        raise ConfigError(
            f"a run of {n} control ticks needs about {need / 1e9:.1f} GB for its log "
            f"({width} values per tick), but {available / 1e9:.1f} GB of memory is "
            "available; shorten the duration (or split the run)", key="duration")


class Recorder:
    """Buffers for ``n`` control ticks, filled in place tick by tick.

    Parameters
    ----------
    n : int
        Maximum number of ticks.
    """

    def __init__(self, n: int) -> None:
        self.n = n
        self.count = 0
        _check_memory(n, _BASE_WIDTH)
        widths = [int(np.prod(_SHAPES[k])) for k in _STATE]
        self._state_rows = np.zeros((n, sum(widths)))
        views, start = {}, 0
        for name, width in zip(_STATE, widths, strict=True):
            views[name] = self._state_rows[:, start : start + width]
            start += width
        self.fields: dict[str, np.ndarray] = {
            k: views[k] if k in views else
            np.zeros((n, *s), dtype=bool if k == "contact" else np.float64)
            for k, s in _SHAPES.items()
        }
        self.push = np.zeros((n, 3))
        self.compute_time = np.zeros(n)  # wall time of controller.step, s
        self.compute_cpu_time = np.zeros(n)  # thread CPU time of controller.step, s
        self.tick_start = np.zeros(n)  # time.perf_counter() at the start of the step
        self.jit = np.zeros(n)  # 1: Numba compiled or loaded a kernel during the step
        self.ctrl: dict[str, np.ndarray] = {}
        self._ctrl_keys: tuple[str, ...] = ()
        self._held_size = 0
        self._held_rows: list[np.ndarray] = []
        self._held_last: np.ndarray | None = None
        self._held_index = np.zeros(n, dtype=np.intp)
        self.commands_grf = False

    def record_state_row(self, k: int, t: float, row: np.ndarray) -> None:
        """Store the true state of tick ``k`` given as its row (37,): base_pos, base_quat,
        base_lin_vel, base_ang_vel, q, dq (the array that the states of
        :meth:`controllers.robots.Robot.mujoco_state_reader` are views of)."""
        self.fields["t"][k] = t
        self._state_rows[k] = row
        self.count = k + 1

    def record_command(self, k: int, cmd: JointCommand) -> None:
        """Store the commanded ground forces and the controller's ``ctrl.`` extras."""
        if cmd.grf is not None:
            self.fields["grf"][k] = cmd.grf
            self.commands_grf = True
        log = cmd.log
        if type(log) is LogRow and log.names is self._ctrl_keys:
            self._record_row(k, log)
            return
        if log is None:
            if self._ctrl_keys:
                raise InvoptError(
                    f"controller returned no log extras at tick {k} but did before "
                    f"({', '.join(self._ctrl_keys)}); return the same keys every tick"
                )
            return
        keys = log.names if type(log) is LogRow else tuple(log)
        if not self._ctrl_keys and k == 0:
            self._setup(log, keys)
        if keys == self._ctrl_keys:
            if type(log) is LogRow:
                self._record_row(k, log)
            elif self._held_size:
                raise InvoptError(
                    f"controller returned a dict log at tick {k} after a LogRow with held "
                    "values; return the same kind of log every tick")
            else:
                self._ctrl_rows[k] = list(log.values())
            return
        if log.keys() != set(self._ctrl_keys) or self._held_size:
            raise InvoptError(
                f"controller log keys changed at tick {k}: expected {sorted(self._ctrl_keys)}, "
                f"found {sorted(log)}; return the same keys every tick"
            )
        for name, value in log.items():
            self.ctrl[name][k] = value

    def _setup(self, log: Any, keys: tuple[str, ...]) -> None:
        """Buffers for the controller's log keys (first tick)."""
        for name in keys:
            if not name.startswith("ctrl."):
                raise InvoptError(f"controller log key {name!r} must start with 'ctrl.'; rename it")
        held = log.held if type(log) is LogRow else None
        p = 0 if held is None else int(np.size(held))
        if type(log) is LogRow and np.shape(log.array) != (len(keys) - p,):
            raise InvoptError(
                f"controller LogRow: expected {len(keys) - p} values for its {len(keys)} "
                f"names ({p} held), found shape {np.shape(log.array)}; give one value per name"
            )
        # One (n, keys) buffer filled a row per tick; held values (the MPC's ~500 plan
        # values, new every 13 ticks) stored once per change and expanded by finish().
        _check_memory(self.n, _BASE_WIDTH + len(keys))
        self._ctrl_keys, self._held_size = keys, p
        self._ctrl_rows = np.zeros((self.n, len(keys) - p))
        self.ctrl = {name: self._ctrl_rows[:, j] for j, name in enumerate(keys[p:])}

    def _record_row(self, k: int, log: LogRow) -> None:
        held = log.held
        if (0 if held is None else held.size) != self._held_size:
            raise InvoptError(
                f"controller LogRow at tick {k}: expected {self._held_size} held values, "
                f"found {0 if held is None else held.size}; hold the same names every tick")
        if held is not None:
            if held is not self._held_last:
                self._held_rows.append(held)
                self._held_last = held
            self._held_index[k] = len(self._held_rows) - 1
        self._ctrl_rows[k] = log.array

    def finish(self) -> None:
        """Expand the held values to one row per tick (call once, after the last tick)."""
        p = self._held_size
        if not p or not self._held_rows:
            return
        block = np.asarray(self._held_rows)[self._held_index[: self.count]]
        ctrl = {name: block[:, j] for j, name in enumerate(self._ctrl_keys[:p])}
        ctrl.update(self.ctrl)
        self.ctrl = ctrl
        self._held_rows = []

    def to_log(self, meta: LogMeta) -> Log:
        """The :class:`Log` of the recorded ticks (arrays trimmed to the tick count)."""
        n = self.count
        fields = {k: v[:n] for k, v in self.fields.items()}
        extra: dict[str, np.ndarray] = {
            "sim.push.x": self.push[:n, 0],
            "sim.push.y": self.push[:n, 1],
            "sim.push.z": self.push[:n, 2],
            "sim.compute_time": self.compute_time[:n],
            "sim.compute_cpu_time": self.compute_cpu_time[:n],
            "sim.jit": self.jit[:n],
        }
        extra.update({name: values[:n] for name, values in self.ctrl.items()})
        return Log.from_arrays(meta, fields, extra)
