"""Preallocated per-tick buffers of a run, turned into an :class:`invopt.log.Log`.

The base and joint state of a tick is one row of a single buffer (the fields ``base_pos``
to ``dq`` are column views of it), filled by one ``numpy.concatenate``; a controller's
:class:`~controllers.base.LogRow` is one row copy.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from controllers.base import JointCommand, LogRow, RobotState
from invopt.errors import InvoptError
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
        self.compute_time = np.zeros(n)
        self.ctrl: dict[str, np.ndarray] = {}
        self._ctrl_keys: tuple[str, ...] = ()
        self.commands_grf = False

    def record_state(self, k: int, state: RobotState) -> None:
        """Store the true state of tick ``k`` (one row copy)."""
        self.fields["t"][k] = state.t
        np.concatenate((state.base_pos, state.base_quat, state.base_lin_vel,
                        state.base_ang_vel, state.q, state.dq), out=self._state_rows[k])
        self.count = k + 1

    def record_command(self, k: int, cmd: JointCommand) -> None:
        """Store the commanded ground forces and the controller's ``ctrl.`` extras."""
        if cmd.grf is not None:
            self.fields["grf"][k] = cmd.grf
            self.commands_grf = True
        log = cmd.log
        if type(log) is LogRow and log.names is self._ctrl_keys:
            self._ctrl_rows[k] = log.array
            return
        if cmd.log is None:
            if self.ctrl:
                raise InvoptError(
                    f"controller returned no log extras at tick {k} but did before "
                    f"({', '.join(self.ctrl)}); return the same keys every tick"
                )
            return
        keys = log.names if type(log) is LogRow else tuple(log)
        if not self.ctrl and k == 0:
            for name in cmd.log:
                if not name.startswith("ctrl."):
                    raise InvoptError(
                        f"controller log key {name!r} must start with 'ctrl.'; rename it"
                    )
            if type(log) is LogRow and np.shape(log.array) != (len(keys),):
                raise InvoptError(
                    f"controller LogRow: expected {len(keys)} values for its {len(keys)} "
                    f"names, found shape {np.shape(log.array)}; give one value per name"
                )
            # One (n, keys) buffer, filled a row per tick (MPC plans log ~500 values a tick).
            self._ctrl_keys, self._ctrl_rows = keys, np.zeros((self.n, len(keys)))
            self.ctrl = {name: self._ctrl_rows[:, j] for j, name in enumerate(keys)}
        if keys == self._ctrl_keys:
            self._ctrl_rows[k] = log.array if type(log) is LogRow else list(log.values())
            return
        if cmd.log.keys() != self.ctrl.keys():
            raise InvoptError(
                f"controller log keys changed at tick {k}: expected {sorted(self.ctrl)}, "
                f"found {sorted(cmd.log)}; return the same keys every tick"
            )
        for name, value in cmd.log.items():
            self.ctrl[name][k] = value

    def to_log(self, meta: LogMeta) -> Log:
        """The :class:`Log` of the recorded ticks (arrays trimmed to the tick count)."""
        n = self.count
        fields = {k: v[:n] for k, v in self.fields.items()}
        extra: dict[str, np.ndarray] = {
            "sim.push.x": self.push[:n, 0],
            "sim.push.y": self.push[:n, 1],
            "sim.push.z": self.push[:n, 2],
            "sim.compute_time": self.compute_time[:n],
        }
        extra.update({name: values[:n] for name, values in self.ctrl.items()})
        return Log.from_arrays(meta, fields, extra)

    def meta_fields(self) -> Mapping[str, Any]:
        """Metadata derived from the run (``commands_grf``)."""
        return {"commands_grf": self.commands_grf}
