"""Controller compute time per tick, measured so that it does not depend on the load.

The harness times each ``controller.step`` twice: wall time (``sim.compute_time``) and
the **thread CPU time** of the simulating thread (``sim.compute_cpu_time``,
``CLOCK_THREAD_CPUTIME_ID``), which does not count the time the thread waited for a core
while other processes ran. Ticks during which Numba compiled a kernel or loaded it from
its cache (the ``numba:compiler_lock`` events, recorded by :class:`JitWatch`) are
flagged in ``sim.jit``: that one-off start-up cost is not the controller's per-tick
cost, and the efficiency entry excludes them. :func:`machine` describes where the run
was measured (CPU model, cores, load average), stored in the log's metadata.
"""

from __future__ import annotations

import os
import platform
import sys
import time
from typing import Any

import numpy as np

__all__ = ["JitWatch", "machine"]


class JitWatch:
    """Context manager recording the wall-clock intervals (``time.perf_counter``) during
    which Numba held its compiler lock (compiling, or loading a cached kernel)."""

    def __init__(self) -> None:
        self.intervals: list[tuple[float, float]] = []
        self._listener: Any = None

    def __enter__(self) -> JitWatch:
        numba = sys.modules.get("numba")
        if numba is None:  # nothing can compile that is not imported yet
            return self
        from numba.core import event

        watch = self

        class _Listener(event.Listener):
            depth = 0
            start = 0.0

            def on_start(self, ev: Any) -> None:
                if self.depth == 0:
                    self.start = time.perf_counter()
                self.depth += 1

            def on_end(self, ev: Any) -> None:
                self.depth -= 1
                if self.depth == 0:
                    watch.intervals.append((self.start, time.perf_counter()))

        self._listener = _Listener()
        event.register("numba:compiler_lock", self._listener)
        return self

    def __exit__(self, *exc: Any) -> None:
        if self._listener is not None:
            from numba.core import event

            event.unregister("numba:compiler_lock", self._listener)
            self._listener = None

    def flags(self, start: np.ndarray, duration: np.ndarray) -> np.ndarray:
        """1.0 for each tick ``[start, start + duration]`` that overlaps an interval."""
        out = np.zeros(len(start))
        for a, b in self.intervals:
            out[(start < b) & (start + duration > a)] = 1.0
        return out


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown CPU"


def machine() -> dict[str, Any]:
    """CPU model, logical CPUs, the load average (1, 5, 15 min) and the Python version."""
    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except OSError:  # not available on this system
        load = None
    return {"cpu": _cpu_model(), "cpus": os.cpu_count(), "load_average": load,
            "python": platform.python_version()}
