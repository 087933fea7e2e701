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
from reports.data import ReportDataError, Trace

__all__ = ["force_traces", "heading_velocity", "tracking_traces"]

_AXES = {"x": 0, "y": 1, "z": 2}


def force_traces(
    t: np.ndarray,
    logged: np.ndarray,
    reproduced: np.ndarray,
    names: Sequence[str],
    axes: Sequence[str] = ("z",),
    unit: str | None = None,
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
    return tuple(
        Trace.pair(f"{name} f_{a}", unit or "N", t, logged[:, i, _AXES[a]],
                   reproduced[:, i, _AXES[a]])
        for i, name in enumerate(names)
        for a in axes
    )


def heading_velocity(log: Log) -> np.ndarray:
    """Base linear velocity in the heading frame, m/s, shape ``(N, 2)`` (forward, lateral):
    :func:`invopt.rotations.heading_velocity` of the log's columns."""
    return rotations.heading_velocity(log.field("base_lin_vel"), log.field("base_quat"))


def tracking_traces(log: Log, height: float | None = None) -> tuple[Trace, ...]:
    """Commanded vs measured forward and lateral velocity, yaw rate and height.

    Parameters
    ----------
    log : Log
        The run. With ``cmd_vel`` columns the velocity traces pair command and
        measurement; without, they show the measurement only.
    height : float, optional
        Commanded base height, m (the controller's set point), added as the
        reference of the height trace.

    Returns
    -------
    tuple of Trace
        ``forward velocity``, ``lateral velocity``, ``yaw rate`` and ``height``.
    """
    t = log.t
    vh = heading_velocity(log)
    measured = {
        "forward velocity": ("m/s", vh[:, 0]),
        "lateral velocity": ("m/s", vh[:, 1]),
        "yaw rate": ("rad/s", log.field("base_ang_vel")[:, 2]),
    }
    cmd = log.field("cmd_vel") if log.has("cmd_vel") else None
    traces = []
    for k, (name, (unit, y)) in enumerate(measured.items()):
        lines = (("measured", y),) if cmd is None else (("commanded", cmd[:, k]),
                                                        ("measured", y))
        traces.append(Trace(name, unit, t, lines))
    z = log.field("base_pos")[:, 2]
    lines = (("measured", z),) if height is None else (
        ("commanded", np.full(len(t), float(height))), ("measured", z))
    traces.append(Trace("height", "m", t, lines))
    return tuple(traces)
