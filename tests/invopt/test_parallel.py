"""Executors: the sequential, process-pool and Dask executors return the same results in
the items' order (a real local Dask cluster on the loopback interface), and their errors."""

from __future__ import annotations

import math
import sys

import pytest

from invopt.errors import ConfigError, ExecutorError
from invopt.parallel import (
    DaskExecutor,
    ProcessExecutor,
    SequentialExecutor,
    make_executor,
)

# big first: the first job finishes last, so the results must be put back in order
ITEMS = [3000, 5, 1200, 0, 7, 800]
EXPECTED = [math.factorial(n) for n in ITEMS]


@pytest.fixture(scope="module")
def cluster():
    import distributed  # a test dependency (the test extra)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  protocol="tcp", host="127.0.0.1",
                                  dashboard_address=None) as c:
        yield c


def _executors(cluster):
    return [SequentialExecutor(), ProcessExecutor(2), DaskExecutor(cluster.scheduler_address)]


def test_every_executor_returns_the_results_in_order(cluster):
    for executor in _executors(cluster):
        seen: list[tuple[int, int]] = []
        out = executor.map(math.factorial, ITEMS,
                           progress=lambda d, t, seen=seen: seen.append((d, t)))
        assert out == EXPECTED, type(executor).__name__
        assert seen == [(k, len(ITEMS)) for k in range(1, len(ITEMS) + 1)]


def test_a_job_error_propagates_from_every_executor(cluster):
    for executor in _executors(cluster):
        with pytest.raises(ValueError, match="not defined for negative values"):
            executor.map(math.factorial, [3, -1])


def test_make_executor_chooses_by_arguments(cluster):
    assert isinstance(make_executor(), SequentialExecutor)
    assert make_executor(3).max_workers == 3
    dask = make_executor(1, cluster.scheduler_address)
    assert isinstance(dask, DaskExecutor) and dask.address == cluster.scheduler_address


@pytest.mark.parametrize(("workers", "dask", "match"), [
    (0, None, "expected an integer >= 1, found 0"),
    (2, "tcp://127.0.0.1:8786", "the cluster's workers run the jobs; drop --workers"),
    (1, " ", "expected a scheduler address such as tcp://127.0.0.1:8786"),
])
def test_bad_executor_arguments_are_refused(workers, dask, match):
    with pytest.raises(ConfigError, match=match):
        make_executor(workers, dask)


def test_process_executor_refuses_no_workers():
    with pytest.raises(ConfigError, match="expected max_workers >= 1, found 0"):
        ProcessExecutor(0)


def test_an_unreachable_scheduler_is_a_clear_error():
    with pytest.raises(ExecutorError, match=r"could not connect to the Dask scheduler at "
                       r"tcp://127.0.0.1:1 within 0.5 s .*run locally without --dask"):
        DaskExecutor("tcp://127.0.0.1:1", timeout=0.5).map(math.factorial, [1])


def test_dask_missing_says_how_to_install_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    with pytest.raises(ExecutorError, match=r"pip install 'invopt\[dask\]'"):
        DaskExecutor("tcp://127.0.0.1:8786").map(math.factorial, [1])
