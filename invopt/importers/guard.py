"""Run a third-party reader in a worker process with a time limit.

Some C libraries do not fail on a corrupt file: libhdf5, for one, can loop for
ever on a damaged attribute table, and a crash there would take the whole
process down. :func:`run_guarded` sends the call to a persistent worker (a
fresh interpreter running this module, started on first use, with the reader's
libraries loaded once) over a pipe, and turns a time out, a crash of the worker
or any exception into an :class:`~invopt.errors.ImportFormatError` naming the
file. A worker that timed out or crashed is killed and replaced on the next call.

Protocol: 8-byte big-endian length, then a pickle; requests are
``(func, args, path, what)``, replies ``("ok", result)`` or ``("error", message)``.
"""

from __future__ import annotations

import atexit
import os
import pickle
import select
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from invopt.errors import ImportFormatError

__all__ = ["run_guarded"]

_PRELOAD = ("h5py",)  # imported once by the worker
_LOCK = threading.Lock()
_STATE: dict[str, subprocess.Popen | None] = {"worker": None}


def _start() -> subprocess.Popen:
    worker = _STATE["worker"]
    if worker is None or worker.poll() is not None:
        worker = subprocess.Popen(
            [sys.executable, "-m", "invopt.importers.guard"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,  # libhdf5 prints its error stacks there
        )
        _STATE["worker"] = worker
    return worker


@atexit.register
def _stop() -> None:
    worker, _STATE["worker"] = _STATE["worker"], None
    if worker is not None and worker.poll() is None:
        worker.kill()
        worker.wait()


def _write(stream, obj: Any) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(len(data).to_bytes(8, "big") + data)
    stream.flush()


def _read_exact(fd: int, n: int, deadline: float) -> bytes | None:
    """``n`` bytes from ``fd``; ``None`` on time out, fewer bytes on end of file."""
    chunks, got = [], 0
    while got < n:
        left = deadline - time.monotonic()
        if left <= 0 or not select.select([fd], [], [], left)[0]:
            return None
        chunk = os.read(fd, min(n - got, 1 << 20))
        if not chunk:
            break
        chunks.append(chunk)
        got += len(chunk)
    return b"".join(chunks)


def _exchange(worker: subprocess.Popen, request: tuple, deadline: float) -> bytes | str:
    """Send ``request``; return the reply's bytes, ``"timeout"`` or ``"crash"``."""
    try:
        _write(worker.stdin, request)
    except BrokenPipeError:
        return "crash"
    fd = worker.stdout.fileno()
    header = _read_exact(fd, 8, deadline)
    if header is None or len(header) < 8:
        return "timeout" if header is None else "crash"
    size = int.from_bytes(header, "big")
    body = _read_exact(fd, size, deadline)
    if body is None or len(body) < size:
        return "timeout" if body is None else "crash"
    return body


def run_guarded(
    func: Callable[..., Any], args: tuple, path: Path, what: str, timeout: float
) -> Any:
    """Return ``func(*args)`` computed in the worker process.

    Parameters
    ----------
    func : callable
        Module-level (picklable) function; its result must be picklable.
    args : tuple
        Its arguments (picklable).
    path : Path
        The file being read (named in errors).
    what : str
        Format name for messages (e.g. ``HDF5``).
    timeout : float
        Seconds before the worker is killed.

    Raises
    ------
    ImportFormatError
        When ``func`` raises, the worker crashes or the time limit passes.
    """
    with _LOCK:
        worker = _start()
        body = _exchange(worker, (func, args, str(path), what), time.monotonic() + timeout)
        if body == "timeout":
            _stop()
            raise ImportFormatError(
                f"{path}: reading the {what} file did not finish within {timeout:g} s; its "
                f"structure is corrupt (the {what} library loops on it): re-export it, or "
                "raise the time limit in the mapping file if it is just very large"
            )
        if body == "crash":
            try:
                code = worker.wait(timeout=2)
            except subprocess.TimeoutExpired:
                code = None
            _stop()
            raise ImportFormatError(
                f"{path}: the {what} library crashed reading the file (exit status {code}); "
                "the file is corrupt: re-export it"
            )
    kind, value = pickle.loads(body)
    if kind == "error":
        raise ImportFormatError(value)
    return value


def _serve() -> None:
    """Worker loop: answer requests from stdin on stdout until stdin closes."""
    import importlib

    for name in _PRELOAD:
        importlib.import_module(name)
    inp, out = sys.stdin.buffer, sys.stdout.buffer
    sys.stdout = sys.stderr  # stray prints must not corrupt the protocol
    while True:
        header = inp.read(8)
        if len(header) < 8:
            return
        func, args, path, what = pickle.loads(inp.read(int.from_bytes(header, "big")))
        try:
            reply = ("ok", func(*args))
        except ImportFormatError as exc:
            reply = ("error", str(exc))
        except Exception as exc:  # the third-party library's own error types
            reply = ("error", f"{path}: cannot read the {what} file ({type(exc).__name__}: "
                              f"{exc}); it is corrupt or truncated: re-export it")  # fmt: skip
        _write(out, reply)


if __name__ == "__main__":
    _serve()
