"""Executors: run independent jobs in this process, a local process pool, or on Dask.

An executor maps a picklable function over picklable items and returns the results in
the items' order, whatever order they finish in:

* :class:`SequentialExecutor`: ``[fn(item) for item in items]`` (the default);
* :class:`ProcessExecutor`: a local :class:`concurrent.futures.ProcessPoolExecutor` of
  spawned workers (the MuJoCo and Pinocchio models are rebuilt in each from the pickled
  robot spec, rather than forked from a process holding those libraries' state);
* :class:`DaskExecutor`: the workers of a running Dask distributed scheduler (``tcp://host:port``,
  e.g. started with ``dask scheduler`` and ``dask worker``); needs the optional
  dependency ``pip install 'invopt[dask]'``. Each worker needs this package installed.

Jobs are seeded before they are dispatched (the callers draw every seed up front), so all
three give the same results; only wall times differ. ``progress(done, total)`` is called
in this process as jobs finish.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any, Protocol

from invopt.errors import ConfigError, ExecutorError

__all__ = [
    "DaskExecutor",
    "Executor",
    "ProcessExecutor",
    "SequentialExecutor",
    "make_executor",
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

    Workers are spawned (not forked), so a script using it needs the usual
    ``if __name__ == "__main__":`` guard.
    """

    def __init__(self, max_workers: int = 2) -> None:
        if not isinstance(max_workers, int) or max_workers < 1:
            raise ConfigError(f"executor: expected max_workers >= 1, found {max_workers!r}",
                              key="max_workers")
        self.max_workers = max_workers

    def map(self, fn: Callable[[Any], Any], items: Iterable[Any],
            progress: Progress | None = None) -> list[Any]:
        """Results of ``fn`` over ``items`` from the pool, in order."""
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, as_completed

        items = list(items)
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=self.max_workers, mp_context=context) as pool:
            futures = {pool.submit(fn, item): i for i, item in enumerate(items)}
            out: list[Any] = [None] * len(items)
            for done, future in enumerate(as_completed(futures), 1):
                out[futures[future]] = future.result()  # a job's exception propagates
                if progress is not None:
                    progress(done, len(items))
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


def make_executor(workers: int = 1, dask: str | None = None) -> Executor:
    """:class:`DaskExecutor` when ``dask`` (a scheduler address) is given, else sequential
    for ``workers == 1`` and a :class:`ProcessExecutor` of ``workers`` processes above.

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
    return SequentialExecutor() if workers == 1 else ProcessExecutor(workers)
