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


def _pid(_: object) -> int:
    import os

    return os.getpid()


def test_a_pool_kept_by_a_with_block_serves_every_map_with_the_same_workers():
    import os

    for start in ("spawn", "fork"):
        with ProcessExecutor(1, start=start) as executor:
            first = executor.map(_pid, range(3))
            second = executor.map(math.factorial, ITEMS)
            third = executor.map(_pid, range(2))
        assert second == EXPECTED, start
        assert len(set(first + third)) == 1 and first[0] != os.getpid(), start


def test_a_fork_pool_outside_its_with_block_is_refused():
    with pytest.raises(ConfigError, match=r"a fork pool runs its jobs inside `with executor:`"):
        ProcessExecutor(1, start="fork").map(math.factorial, [3])
    with pytest.raises(ConfigError, match="expected start 'spawn' or 'fork', found 'thread'"):
        ProcessExecutor(1, start="thread")


def test_background_returns_the_value_or_raises_the_error_in_the_caller():
    import threading

    from invopt.parallel import Background

    gate = threading.Event()
    job = Background(lambda: (gate.wait(5), 42)[1])
    assert not job.done()
    gate.set()
    assert job.result() == 42 and job.done()
    with pytest.raises(ValueError, match="not defined for negative values"):
        Background(lambda: math.factorial(-1)).result()


def _started_then_slow(path: str) -> int:
    import pathlib
    import time

    if path:
        pathlib.Path(path).touch()
        time.sleep(1.0)
    return 1


def test_cancelling_a_pool_drops_its_queued_jobs(tmp_path):
    import time
    from concurrent.futures import CancelledError

    from invopt.parallel import Background

    flag = tmp_path / "started"
    with ProcessExecutor(1, start="fork") as executor:
        job = Background(lambda: executor.map(_started_then_slow, [str(flag)] + [""] * 50),
                         cancel=executor.cancel)
        deadline = time.monotonic() + 30
        while not flag.exists() and time.monotonic() < deadline:  # the first job runs
            time.sleep(0.01)
        job.cancel()  # while it runs: the 50 queued ones are dropped
        with pytest.raises(CancelledError):
            job.result()


def test_spare_cores_leaves_one_for_this_process(monkeypatch):
    import os

    from invopt.parallel import spare_cores

    monkeypatch.setattr(os, "cpu_count", lambda: 8)
    assert spare_cores() == 7
    monkeypatch.setattr(os, "cpu_count", lambda: None)
    assert spare_cores() == 0



FORKED_CASES = """
import os, signal, threading
from invopt.errors import ConfigError, ExecutorError
from invopt.parallel import Forked, fork_safe

def square(x):
    return os.getpid(), x * x

def config_error():
    raise ConfigError("bad key 'zeta' in the child", key="zeta")

def die():
    os.kill(os.getpid(), signal.SIGKILL)

def unpicklable():
    return lambda: 1

def outcome(fn, *args):
    job = Forked(fn, *args)
    forked = job._pid is not None
    try:
        value = job.result()
    except Exception as exc:
        value = f"{type(exc).__name__}: {exc}"
    return forked, value

def outcome_of_result(job):
    try:
        return job.result()
    except Exception as exc:
        return f"{type(exc).__name__}: {exc}"

parent = os.getpid()
forked, (pid, value) = outcome(square, 3.0)
print(forked, fork_safe(), pid != parent, value)
for fn in (config_error, die, unpicklable):
    print(*outcome(fn), sep=" | ")
import time
slow = Forked(time.sleep, 30.0)
was_done = slow.done()
slow.cancel()
print(was_done, slow.done(), outcome_of_result(slow))
quick = Forked(square, 1.0)
deadline = time.monotonic() + 30
while not quick.done() and time.monotonic() < deadline:
    time.sleep(0.01)
print(quick.done(), quick.result()[1], outcome_of_result(quick))
stop = threading.Event()
other = threading.Thread(target=stop.wait)  # a second thread: forking is not safe
other.start()
job = Forked(square, 2.0)
print(fork_safe(), job._pid is None, job.result() == (parent, 4.0))
stop.set()
other.join()
"""


def test_forked_runs_in_a_child_and_sends_back_its_value_or_error():
    """In a fresh interpreter (no threads of other tests): the value comes from a child
    process; its exception is raised in the parent; a killed child or an unpicklable value
    is an ExecutorError; cancel() stops a running child (result() then says so), done()
    turns true when the child has sent its value, which is collected once; with a second
    thread running, the function runs in this process."""
    import subprocess

    out = subprocess.run([sys.executable, "-c", FORKED_CASES], capture_output=True,
                         text=True, check=True, timeout=120).stdout.splitlines()
    assert out[0] == "True True True 9.0"
    assert out[1] == "True | ConfigError: bad key 'zeta' in the child"
    assert out[2].startswith("True | ExecutorError: the child process computing die ended "
                             "without a result")
    assert "(killed by SIGKILL)" in out[2]
    assert out[3].startswith("True | ExecutorError: unpicklable in a child process")
    assert "not sent back" in out[3]
    assert out[4] == "False True ExecutorError: sleep was cancelled"  # cancel stops it
    assert out[5] == "True 1.0 ExecutorError: the result of square was collected already"
    assert out[6] == "False True True"
