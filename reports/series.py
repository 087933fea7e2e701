"""Build the time series of a report from a :class:`~invopt.log.Log`.

Helpers for whoever assembles a :class:`~reports.data.ReportData` (the scorer):
:func:`force_traces` pairs logged and reproduced forces (per foot for the
single-rigid-body model, per joint for the joint-space model) and
:func:`tracking_traces` pairs the commanded and measured motion of the base.

The measured velocity is expressed in the heading frame of the command
(``cmd_vel`` of the log), i.e. rotated by the base yaw ``psi``:

.. math::

    v^h_x = \\cos\\psi\\, v_x + \\sin\\psi\\, v_y ,\\qquad
    v^h_y = -\\sin\\psi\\, v_x + \\cos\\psi\\, v_y ,\\qquad
    \\psi = \\operatorname{atan2}(2 (w z + x y),\\ 1 - 2 (y^2 + z^2)) .
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from invopt import rotations
from invopt.log import Log
from invopt.rotations import yaw_of  # re-exported: the reports' callers import it here
from reports.data import ReportDataError, Trace

__all__ = ["command_of", "force_traces", "gait_window", "heading_velocity", "tracking_traces",
           "yaw_of"]

_AXES = {"x": 0, "y": 1, "z": 2}


def force_traces(
    t: np.ndarray,
    logged: np.ndarray,
    reproduced: np.ndarray,
    names: Sequence[str],
    axes: Sequence[str] = ("z",),
    unit: str | None = None,
    by: str = "foot",
) -> tuple[Trace, ...]:
    """Logged vs reproduced forces, one :class:`Trace` per foot and axis (or per joint).

    Parameters
    ----------
    t : numpy.ndarray
        Time, s, shape ``(N,)``.
    logged, reproduced : numpy.ndarray
        Shape ``(N, n_feet, 3)`` (ground-reaction forces, N) or ``(N, n_joints)``
        (joint torques, N m).
    names : sequence of str
        Foot or joint names, in the order of axis 1.
    axes : sequence of {"x", "y", "z"}
        Force components to plot, for per-foot forces.
    unit : str, optional
        Unit (default ``"N"`` per foot, ``"N m"`` per joint).
    by : {"foot", "axis"}
        Order of per-foot traces: every axis of one foot, then the next foot; or every
        foot of one axis, then the next axis.

    Raises
    ------
    ReportDataError
        If shapes disagree or an axis is unknown.
    """
    logged, reproduced = np.asarray(logged, float), np.asarray(reproduced, float)
    if logged.shape != reproduced.shape or logged.shape[:1] != np.shape(t):
        raise ReportDataError(
            f"force_traces: expected logged and reproduced of equal shape (N, ...) with "
            f"N = {len(t)}, found {logged.shape} and {reproduced.shape}"
        )
    if logged.ndim not in (2, 3) or logged.shape[1] != len(names):
        raise ReportDataError(
            f"force_traces: expected shape (N, {len(names)}) or (N, {len(names)}, 3) for "
            f"{len(names)} names, found {logged.shape}"
        )
    if logged.ndim == 2:
        return tuple(
            Trace.pair(f"{name} tau", unit or "N m", t, logged[:, j], reproduced[:, j])
            for j, name in enumerate(names)
        )
    bad = [a for a in axes if a not in _AXES]
    if bad:
        raise ReportDataError(f"force_traces: unknown axes {bad}; use 'x', 'y' or 'z'")
    pairs = ([(i, a) for i in range(len(names)) for a in axes] if by == "foot" else
             [(i, a) for a in axes for i in range(len(names))])
    return tuple(
        Trace.pair(f"{names[i]} f_{a}", unit or "N", t, logged[:, i, _AXES[a]],
                   reproduced[:, i, _AXES[a]])
        for i, a in pairs
    )


def heading_velocity(log: Log) -> np.ndarray:
    """Base linear velocity in the heading frame, m/s, shape ``(N, 2)`` (forward, lateral):
    :func:`invopt.rotations.heading_velocity` of the log's columns."""
    return rotations.heading_velocity(log.field("base_lin_vel"), log.field("base_quat"))


def command_of(log: Log) -> tuple[np.ndarray, str] | None:
    """The velocity command a log tracked, ``(N, 3)`` (forward m/s, lateral m/s, yaw rate
    rad/s), and where it comes from: the controller's tracked command ``ctrl.cmd.*`` (after
    its rate limiter), else the raw ``cmd_vel``; ``None`` when the log has neither."""
    cols = ["ctrl.cmd.vx", "ctrl.cmd.vy", "ctrl.cmd.yaw_rate"]
    if all(c in log.frame for c in cols):
        return log.frame[cols].to_numpy(float), "the controller's tracked command"
    if log.has("cmd_vel"):
        return log.field("cmd_vel"), "the logged command"
    return None


def tracking_traces(log: Log, height: float | None = None,
                    command: np.ndarray | None = None) -> tuple[Trace, ...]:
    """Commanded vs measured forward and lateral velocity, yaw rate and height.

    Parameters
    ----------
    log : Log
        The run. The command is :func:`command_of` (else ``command``); without any, the
        velocity traces show the measurement only.
    height : float, optional
        Commanded base height, m (the controller's set point), the reference of the height
        trace when the log has no per-tick ``ctrl.ref.base_z``.
    command : numpy.ndarray, optional
        ``(N, 3)`` command (forward, lateral, yaw rate) for a log that does not carry it
        (e.g. the config's command through its rate limiter; zeros for a stand).

    Returns
    -------
    tuple of Trace
        ``forward velocity``, ``lateral velocity``, ``yaw rate`` and ``height``; every
        line labelled ``commanded`` or ``measured``.
    """
    t = log.t
    vh = heading_velocity(log)
    measured = {
        "forward velocity": ("m/s", vh[:, 0]),
        "lateral velocity": ("m/s", vh[:, 1]),
        "yaw rate": ("rad/s", log.field("base_ang_vel")[:, 2]),
    }
    found = command_of(log)
    cmd = found[0] if found is not None else (
        None if command is None else np.asarray(command, float))
    traces = []
    for k, (name, (unit, y)) in enumerate(measured.items()):
        lines = (("measured", y),) if cmd is None else (("commanded", cmd[:, k]),
                                                        ("measured", y))
        traces.append(Trace(name, unit, t, lines))
    z = log.field("base_pos")[:, 2]
    ref = (log.frame["ctrl.ref.base_z"].to_numpy(float) if "ctrl.ref.base_z" in log.frame
           else None if height is None else np.full(len(t), float(height)))
    lines = (("measured", z),) if ref is None else (("commanded", ref), ("measured", z))
    traces.append(Trace("height", "m", t, lines))
    return tuple(traces)


def gait_window(t: np.ndarray, contact: np.ndarray, cycles: int = 2,
                after: float = 1.0) -> tuple[float, float] | None:
    """``(t0, t1)`` spanning ``cycles`` gait cycles, s: from a touchdown of the first foot
    (``contact`` (N, n_feet), a rising edge) at least ``after`` s into the log (else the
    first) to the ``cycles``-th touchdown after it; ``None`` without that many cycles (a
    stand, whose feet never lift)."""
    t = np.asarray(t, float)
    c = np.asarray(contact, bool)
    if c.ndim != 2 or len(c) != len(t) or len(t) < 3:
        return None
    edges = t[1:][c[1:, 0] & ~c[:-1, 0]]
    if edges.size < cycles + 1:
        return None
    late = np.flatnonzero(edges >= t[0] + after)
    k = int(late[0]) if late.size and late[0] + cycles < edges.size else 0
    return float(edges[k]), float(edges[k + cycles])
