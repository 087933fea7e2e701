"""Executors: run independent jobs in this process, a local process pool, or on Dask.

An executor maps a picklable function over picklable items and returns the results in
the items' order, whatever order they finish in:

* :class:`SequentialExecutor`: ``[fn(item) for item in items]`` (the default);
* :class:`ProcessExecutor`: a local :class:`concurrent.futures.ProcessPoolExecutor`,
  spawned workers by default (the MuJoCo and Pinocchio models are rebuilt in each from
  the pickled robot spec, once per worker), or forked ones inside a ``with`` block
  (``start="fork"``: no start-up, for a process that runs no other thread);
* :class:`DaskExecutor`: the workers of a running Dask distributed scheduler (``tcp://host:port``,
  e.g. started with ``dask scheduler`` and ``dask worker``); needs the optional
  dependency ``pip install 'invopt[dask]'``. Each worker needs this package installed.

:class:`Background` runs a function (typically an executor's ``map``) in a thread, so
this process can go on with its own work while a pool or a cluster computes;
:class:`Forked` runs one in a forked child process (no pickling of its inputs), so two
pieces of Python work proceed on two cores.

Jobs are seeded before they are dispatched (the callers draw every seed up front), so all
three give the same results; only wall times differ. ``progress(done, total)`` is called
in this process as jobs finish.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterable
from typing import Any, Protocol

from invopt.errors import ConfigError, ExecutorError

__all__ = [
    "Background",
    "DaskExecutor",
    "Executor",
    "Forked",
    "ProcessExecutor",
    "SequentialExecutor",
    "fork_safe",
    "make_executor",
    "spare_cores",
]

Progress = Callable[[int, int], None]


class Executor(Protocol):
    """Runs ``fn`` over ``items`` and returns the results in order."""

    def map(self, fn: Callable[[Any], Any], items: Iterable[Any],
            progress: Progress | None = None) -> list[Any]: ...


class SequentialExecutor:
    """In this process, one after the other: ``[fn(item) for item in items]``."""

    def map(self, fn: Callable[[Any], Any], items: Iterable[Any],
            progress: Progress | None = None) -> list[Any]:
        """Results of ``fn`` over ``items``, in order."""
        items = list(items)
        out = []
        for item in items:
            out.append(fn(item))
            if progress is not None:
                progress(len(out), len(items))
        return out


class ProcessExecutor:
    """A local :class:`concurrent.futures.ProcessPoolExecutor` (``max_workers`` processes).

    Workers are spawned by default (``start="spawn"``: fresh interpreters that import
    what the jobs need), so a script using it needs the usual ``if __name__ ==
    "__main__":`` guard. ``start="fork"`` (POSIX) copies this process instead, with what
    it has imported and compiled, which saves each worker seconds of start-up; it is only
    safe in a process that runs no other thread when the pool starts, so the workers are
    forked when the ``with`` block is entered (every one at once, as
    :class:`~concurrent.futures.ProcessPoolExecutor` does for ``fork``), and a fork
    pool can only be used inside one.
    """

    def __init__(self, max_workers: int = 2, start: str = "spawn") -> None:
        if not isinstance(max_workers, int) or max_workers < 1:
            raise ConfigError(f"executor: expected max_workers >= 1, found {max_workers!r}",
                              key="max_workers")
        if start not in ("spawn", "fork"):
            raise ConfigError(f"executor: expected start 'spawn' or 'fork', found {start!r}",
                              key="start")
        self.max_workers = max_workers
        self.start = start
        self._pool: Any = None
        self._cancelled = threading.Event()

    def __enter__(self) -> ProcessExecutor:
        """Keep one pool for every :meth:`map` until the ``with`` block ends (the workers
        start, and import the toolkit, once)."""
        self._cancelled.clear()
        self._pool = self._new_pool()
        if self.start == "fork":  # fork every worker now, from this (the calling) thread
            self._pool.submit(int).result()
        return self

    def __exit__(self, *exc: object) -> None:
        pool, self._pool = self._pool, None
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=exc[0] is not None)

    def cancel(self) -> None:
        """Drop the jobs of a running :meth:`map` (from another thread) that have not
        started; the running ones finish, and that :meth:`map` raises ``CancelledError``."""
        self._cancelled.set()

    def _new_pool(self) -> Any:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        context = multiprocessing.get_context(self.start)
        return ProcessPoolExecutor(max_workers=self.max_workers, mp_context=context)

    def map(self, fn: Callable[[Any], Any], items: Iterable[Any],
            progress: Progress | None = None) -> list[Any]:
        """Results of ``fn`` over ``items`` from the pool, in order."""
        from concurrent.futures import FIRST_COMPLETED, CancelledError, wait

        items = list(items)
        if self._pool is None and self.start == "fork":
            raise ConfigError("executor: a fork pool runs its jobs inside `with executor:` "
                              "(its workers are forked on entry), found a map outside one; "
                              "use start='spawn' or a with block", key="start")
        pool = self._pool or self._new_pool()
        try:
            futures = {pool.submit(fn, item): i for i, item in enumerate(items)}
            out: list[Any] = [None] * len(items)
            pending, done = set(futures), 0
            while pending:
                finished, pending = wait(pending, timeout=0.1, return_when=FIRST_COMPLETED)
                for future in finished:
                    out[futures[future]] = future.result()  # a job's exception propagates
                    done += 1
                    if progress is not None:
                        progress(done, len(items))
                if self._cancelled.is_set() and pending:
                    for future in pending:
                        future.cancel()
                    raise CancelledError(f"{len(pending)} of {len(items)} jobs cancelled")
        finally:
            if pool is not self._pool:
                pool.shutdown(wait=True)
        return out


class DaskExecutor:
    """The workers of a Dask distributed scheduler at ``address``.

    Parameters
    ----------
    address : str
        The scheduler, ``tcp://host:port`` (or a ``distributed.LocalCluster``'s
        ``scheduler_address``).
    timeout : float
        Seconds to wait for the connection.

    Raises
    ------
    ExecutorError
        When Dask is not installed or the scheduler does not answer (raised by
        :meth:`map`, which connects; the client is closed when it returns).
    """

    def __init__(self, address: str, timeout: float = 10.0) -> None:
        if not isinstance(address, str) or not address.strip():
            raise ConfigError(f"--dask: expected a scheduler address such as "
                              f"tcp://127.0.0.1:8786, found {address!r}", key="dask")
        self.address = address.strip()
        self.timeout = float(timeout)

    def _client(self) -> Any:
        try:
            from distributed import Client
        except ImportError as exc:
            raise ExecutorError(
                f"the Dask executor needs dask.distributed, which is not installed ({exc}); "
                "install it with `pip install 'invopt[dask]'`, or run locally without --dask"
            ) from None
        try:
            return Client(self.address, timeout=self.timeout, set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise ExecutorError(
                f"could not connect to the Dask scheduler at {self.address} within "
                f"{self.timeout:g} s ({type(exc).__name__}: {exc}); start one with "
                "`dask scheduler` and `dask worker ADDRESS`, check the address, or run "
                "locally without --dask"
            ) from None

    def map(self, fn: Callable[[Any], Any], items: Iterable[Any],
            progress: Progress | None = None) -> list[Any]:
        """Results of ``fn`` over ``items`` from the cluster, in order."""
        items = list(items)
        client = self._client()  # first: says what to do when Dask is missing
        from distributed import as_completed

        try:
            # pure=False: every item runs (two equal items are still two jobs)
            futures = client.map(fn, items, pure=False)
            index = {f.key: i for i, f in enumerate(futures)}
            out: list[Any] = [None] * len(items)
            for done, future in enumerate(as_completed(futures, loop=client.loop), 1):
                out[index[future.key]] = future.result()  # a job's exception propagates
                if progress is not None:
                    progress(done, len(items))
            return out
        finally:
            client.close()


class Background:
    """``fn()`` run in a thread of this process, joined by :meth:`result`.

    For work that waits on other processes (an executor's pool, a Dask cluster) while
    this process goes on with its own: the thread holds the interpreter only to submit
    and collect. ``result()`` returns ``fn``'s value or raises its exception.
    """

    def __init__(self, fn: Callable[[], Any], cancel: Callable[[], None] | None = None) -> None:
        self._cancel = cancel
        self._value: Any = None
        self._error: BaseException | None = None

        def run() -> None:
            try:
                self._value = fn()
            except BaseException as exc:  # re-raised in the caller's thread by result()
                self._error = exc

        self._thread = threading.Thread(target=run, name="invopt-background", daemon=True)
        self._thread.start()

    def cancel(self) -> None:
        """Ask ``fn`` to stop early (the ``cancel`` callable given, if any), for a caller
        that will not use the result (it failed): queued work is dropped."""
        if self._cancel is not None:
            self._cancel()

    def done(self) -> bool:
        """Whether ``fn`` has returned (or raised)."""
        return not self._thread.is_alive()

    def result(self) -> Any:
        """Wait for ``fn`` and return its value (its exception propagates)."""
        self._thread.join()
        if self._error is not None:
            raise self._error
        return self._value


def fork_safe() -> bool:
    """Whether this process may fork: on Linux, when it runs no other thread (forking one
    that does can deadlock on a lock the other thread held); macOS's system libraries are
    not fork-safe (Python spawns there by default), Windows cannot fork."""
    import sys

    return sys.platform.startswith("linux") and threading.active_count() == 1


class Forked:
    """``fn(*args, **kwargs)`` in a forked child process, collected by :meth:`result`.

    The child has this process's memory as it was at the fork (copy on write: the inputs
    are not pickled), so this process can go on with other work on another core. Only
    the return value, or the exception, is pickled back through a pipe. The child ends by
    ``os._exit`` (no atexit handlers, no flush of this process's buffered output). Where
    forking is not safe (:func:`fork_safe`) or there is no spare core, ``fn`` runs in
    this process when :meth:`result` is called: the same value, one after the other.
    """

    def __init__(self, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> None:
        import os

        self._call = (fn, args, kwargs)
        self._pid: int | None = None
        self._cancelled = self._forked_done = False
        #: Whether ``fn`` runs in a child process (else in this one, at :meth:`result`).
        self.forked = fork_safe() and spare_cores() > 0
        if not self.forked:
            return
        read, write = os.pipe()
        pid = os.fork()
        if pid == 0:  # the child: compute, send, exit
            try:
                os.close(read)
                _send(write, fn, args, kwargs)
            finally:
                os._exit(0)
        os.close(write)
        self._pid, self._read = pid, read

    def done(self) -> bool:
        """Whether the child has sent its result (False for work that :meth:`result` will
        compute in this process)."""
        import select

        if self._pid is None:
            return self._cancelled
        return bool(select.select([self._read], [], [], 0)[0])

    def cancel(self) -> None:
        """Stop the child (SIGTERM) for a caller that will not use the result (it failed);
        :meth:`result` then raises :class:`~invopt.errors.ExecutorError`."""
        import os
        import signal

        self._cancelled = True
        if self._pid is None:
            return
        pid, self._pid = self._pid, None
        try:
            os.kill(pid, signal.SIGTERM)
        except ProcessLookupError:  # it had ended
            pass
        os.waitpid(pid, 0)
        os.close(self._read)

    def result(self) -> Any:
        """``fn``'s value (its exception is raised here)."""
        import os
        import pickle

        if self._cancelled:
            raise ExecutorError(f"{self._call[0].__name__} was cancelled")
        if self._forked_done:
            raise ExecutorError(f"the result of {self._call[0].__name__} was collected "
                                "already")
        if self._pid is None:
            fn, args, kwargs = self._call
            return fn(*args, **kwargs)
        pid, self._pid = self._pid, None
        self._forked_done = True  # collected: a second call is an error, not a new run
        with os.fdopen(self._read, "rb") as pipe:
            payload = pipe.read()
        _, status = os.waitpid(pid, 0)
        if not payload:
            raise ExecutorError(f"the child process computing {self._call[0].__name__} "
                                f"ended without a result ({_how_it_ended(status)}); it may "
                                "have been killed, e.g. out of memory")
        ok, value = pickle.loads(payload)
        if not ok:
            raise value
        return value


def _how_it_ended(status: int) -> str:
    """A child's wait status in words: "killed by SIGKILL", "exit code 3"."""
    import os
    import signal

    if os.WIFSIGNALED(status):
        number = os.WTERMSIG(status)
        try:
            return f"killed by {signal.Signals(number).name}"
        except ValueError:
            return f"killed by signal {number}"
    return f"exit code {os.waitstatus_to_exitcode(status)}"


def _send(fd: int, fn: Callable[..., Any], args: tuple, kwargs: dict) -> None:
    """Run ``fn`` and write ``(ok, value or exception)`` pickled to ``fd`` (a child's end)."""
    import os
    import pickle

    try:
        out = (True, fn(*args, **kwargs))
    except BaseException as exc:
        out = (False, exc)
    try:
        payload = pickle.dumps(out)
    except Exception as exc:
        payload = pickle.dumps((False, ExecutorError(
            f"{fn.__name__} in a child process: {type(out[1]).__name__}: {out[1]} "
            f"(not sent back: {exc})")))
    with os.fdopen(fd, "wb") as pipe:
        pipe.write(payload)


def spare_cores() -> int:
    """Cores beyond this process's one (at least 0): what a local pool can use without
    slowing this process's own work, ``os.cpu_count() - 1``."""
    import os

    return max(0, (os.cpu_count() or 1) - 1)


def make_executor(workers: int = 1, dask: str | None = None,
                  start: str = "spawn") -> Executor:
    """:class:`DaskExecutor` when ``dask`` (a scheduler address) is given, else sequential
    for ``workers == 1`` and a :class:`ProcessExecutor` of ``workers`` processes above
    (started by ``start``).

    Raises
    ------
    ConfigError
        On ``workers < 1``, or ``workers > 1`` together with ``dask`` (the cluster's
        workers are the cluster's own).
    """
    if not isinstance(workers, int) or workers < 1:
        raise ConfigError(f"--workers: expected an integer >= 1, found {workers!r}",
                          key="workers")
    if dask is not None:
        if workers != 1:
            raise ConfigError(f"--workers {workers} with --dask: the cluster's workers run "
                              "the jobs; drop --workers", key="workers")
        return DaskExecutor(dask)
    return SequentialExecutor() if workers == 1 else ProcessExecutor(workers, start=start)
