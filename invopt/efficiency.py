"""The efficiency entry: controller compute time per tick against the control period.

The figure a user can trust does not depend on what else the machine runs, so it is
the **thread CPU time** of each control tick (``sim.compute_cpu_time``; the simulating
thread's CPU clock does not advance while the thread waits for a core), with the ticks
during which Numba compiled or loaded a kernel excluded (``sim.jit``: a one-off start-up
cost, not the controller's). The entry's value is the 99th percentile over all ticks as
a fraction of the control period :math:`1 / f_c`; the text adds the 99th percentile over
the ticks that solve an optimisation (``ctrl.mpc.new_solve``: the MPC's solve ticks),
the median, the wall time (which does include waiting for a core), and the machine and
load it was measured on. Pass: the 99th percentile over all ticks is within the period.

A log without the CPU-time column (written by an older invopt) is measured in wall time,
and says so.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["efficiency_entry", "tick_columns"]


def tick_columns(frame: Any) -> dict[str, np.ndarray | None]:
    """The timing columns of a log's frame (``None`` where absent): ``wall``, ``cpu``,
    ``jit``, ``solve``."""
    names = {"wall": "sim.compute_time", "cpu": "sim.compute_cpu_time", "jit": "sim.jit",
             "solve": "ctrl.mpc.new_solve"}
    return {k: frame[c].to_numpy(float) if c in frame else None for k, c in names.items()}


def _us(seconds: float) -> str:
    return f"{seconds * 1e6:.0f} us" if seconds < 1e-3 else f"{seconds * 1e3:.3g} ms"


def _machine_text(machine: Mapping[str, Any] | None) -> str:
    if not machine:
        return "on an unrecorded machine"
    load = machine.get("load_average")
    load_text = (f"load average {load[0]:g} (1 min) at the start of the run" if load
                 else "load not recorded")
    return f"on {machine.get('cpu', 'an unknown CPU')} ({machine.get('cpus')} CPUs), {load_text}"


def efficiency_entry(compute_time: np.ndarray | None, control_hz: float | None,
                     cpu_time: np.ndarray | None = None, jit: np.ndarray | None = None,
                     solve: np.ndarray | None = None,
                     machine: Mapping[str, Any] | None = None):
    """Efficiency (module docstring) as a :class:`invopt.score_record.ScoreEntry`.

    Parameters
    ----------
    compute_time : ndarray (N,) or None
        Wall time of each tick's controller step, s.
    control_hz : float or None
        Control rate, Hz.
    cpu_time : ndarray (N,), optional
        Thread CPU time of each tick's step, s (the measured figure when given).
    jit : ndarray (N,), optional
        Non-zero on ticks with Numba compilation or cache loading (excluded).
    solve : ndarray (N,), optional
        Non-zero on ticks that solve the controller's optimisation.
    machine : mapping, optional
        ``cpu``, ``cpus``, ``load_average`` of the run (:func:`controllers.sim.timing.machine`).
    """
    from invopt.score import ScoreEntry, not_measured

    if compute_time is None or control_hz is None or len(compute_time) == 0:
        return not_measured("efficiency", "the log has no sim.compute_time column "
                            "(per-tick controller time); only simulated logs have it")
    wall = np.asarray(compute_time, float)
    measured = wall if cpu_time is None else np.asarray(cpu_time, float)
    keep = np.ones(len(wall), bool) if jit is None else np.asarray(jit) == 0
    if not keep.any():
        keep[:] = True
    period = 1.0 / control_hz
    ct = measured[keep]
    p99, med = float(np.percentile(ct, 99)), float(np.median(ct))
    over = float(np.mean(ct > period))
    clock = ("thread CPU time" if cpu_time is not None else
             "wall time (this log has no thread CPU time: re-simulate it to measure that)")
    parts = [f"99th percentile of the controller's {clock} per tick {_us(p99)} over all "
             f"{int(keep.sum())} ticks"]
    if solve is not None and (np.asarray(solve)[keep] != 0).any():
        s = ct[np.asarray(solve)[keep] != 0]
        parts.append(f"{_us(float(np.percentile(s, 99)))} over the {s.size} solve ticks")
    excluded = int((~keep).sum())
    text = (", ".join(parts) + f" (median {_us(med)}) against the {period * 1e3:.3g} ms "
            f"control period ({control_hz:g} Hz); {over:.1%} of ticks over the period")
    if excluded:
        text += f"; {excluded} ticks with Numba compilation excluded"
    if cpu_time is not None:
        text += (f"; wall time p99 {_us(float(np.percentile(wall[keep], 99)))} (includes "
                 "waiting for a core)")
    text += f"; measured in the simulated run (Python) {_machine_text(machine)}"
    return ScoreEntry("efficiency", round(p99 / period, 4), "x period (p99)",
                 text + "; pass: the 99th percentile within the period",
                 passed=bool(p99 <= period))
