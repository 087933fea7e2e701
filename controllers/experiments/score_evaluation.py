"""Steps 2 and 3 of ``invopt score``: the stability and adaptability trials, run beside
the fits.

By default (:attr:`~controllers.experiments.scoring.ScoreSettings.workers` ``None``) the
trials run in one child process forked after the first simulation
(:class:`~invopt.parallel.Forked`: it starts with what this process imported and
compiled, and with more than one spare core runs a pool of its own), so this process
keeps no thread and can fork more work beside its fits; ``workers = 1`` runs them here
first, ``workers = N`` on a pool of N processes and ``dask`` on a cluster, collected by a
:class:`~invopt.parallel.Background` thread. The scorecard is the same in every case.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from invopt.errors import ConfigError

__all__ = ["executor_for", "finish_evaluation", "forks", "start_evaluation"]

Progress = Callable[[int, str], None]


def _start_method() -> str:
    """How the evaluation's pool starts: forked (no start-up: the workers have what this
    process imported and compiled) where that is safe (:func:`invopt.parallel.fork_safe`),
    else spawned."""
    from invopt.parallel import fork_safe

    return "fork" if fork_safe() else "spawn"


def executor_for(workers: int | None, dask: str | None) -> Any:
    """The executor of the evaluation trials (:attr:`ScoreSettings.workers`)."""
    from invopt.parallel import ProcessExecutor, make_executor, spare_cores

    if workers is None:  # automatic: a pool of the spare cores, even of one
        spare = 0 if dask is not None else min(spare_cores(), 4)
        if spare:
            return ProcessExecutor(spare, start=_start_method())
        workers = 1
    elif not isinstance(workers, int) or workers < 1:
        raise ConfigError(f"--workers: expected >= 1, found {workers!r}", key="workers")
    return make_executor(workers, dask, start=_start_method())


def _evaluate(run: Any, ev: Any, executor: Any) -> dict[str, Any]:
    """Stability and adaptability trials on ``executor``, with their wall times
    (``"timings"``: recorded by the caller, which may be another process)."""
    from controllers.experiments.evaluation import evaluate_adaptability, evaluate_stability

    start = time.perf_counter()
    stab = evaluate_stability(run.controller, run.robot, run.config, evaluation=ev,
                              executor=executor)
    middle = time.perf_counter()
    adapt = evaluate_adaptability(run.controller, run.robot, run.config, evaluation=ev,
                                  executor=executor)
    return {"stability": stab, "adaptability": adapt,
            "timings": {"stability": middle - start,
                        "adaptability": time.perf_counter() - middle}}


def _evaluate_in_child(run: Any, ev: Any, spare: int) -> dict[str, Any]:
    """:func:`_evaluate` in the forked child of the automatic default: the child is the
    spare core's process, with a pool of its own for more spare cores."""
    from invopt.parallel import ProcessExecutor, SequentialExecutor

    if spare == 1:
        return _evaluate(run, ev, SequentialExecutor())
    with ProcessExecutor(spare, start="fork") as pool:  # the child runs no other thread
        return _evaluate(run, ev, pool)


def forks(settings: Any) -> bool:
    """Whether :func:`start_evaluation` runs the trials in a forked child (the default,
    ``workers`` None and no ``dask``, where this process can fork and a core is spare)."""
    from invopt.parallel import fork_safe, spare_cores

    return (settings.evaluate and settings.workers is None and settings.dask is None
            and spare_cores() > 0 and fork_safe())


def start_evaluation(run: Any, settings: Any, progress: Progress) -> Any:
    """Steps 2 and 3: the evaluation's value (a dict), or a job computing it beside this
    process (:attr:`ScoreSettings.workers`): by default a forked child
    (:class:`~invopt.parallel.Forked`: this process keeps no thread, so it can fork more
    work beside its fits), else a pool or a cluster collected by a
    :class:`~invopt.parallel.Background` thread."""
    from invopt.parallel import Background, Forked, ProcessExecutor, SequentialExecutor, spare_cores

    if run.controller is None:
        progress(2, f"stability not measured: log only ({run.resim_reason})")
        progress(3, "adaptability not measured: log only")
        return {"reason": run.resim_reason, "log_only": True}
    if not settings.evaluate:
        progress(2, "stability skipped (evaluate = false)")
        progress(3, "adaptability skipped (evaluate = false)")
        return {"reason": "not measured: the evaluation was switched off for this run"}
    ev = settings.evaluation
    if forks(settings):
        spare = min(spare_cores(), 4)
        _evaluation_progress(progress, ev, f" on {spare} process{'es' * (spare > 1)} "
                                           "beside the fits")
        return Forked(_evaluate_in_child, run, ev, spare)
    executor = executor_for(settings.workers, settings.dask)
    where = ("" if isinstance(executor, SequentialExecutor) else
             f" on {executor.max_workers} process{'es' * (executor.max_workers > 1)} beside "
             "the fits" if isinstance(executor, ProcessExecutor) else " on the Dask cluster")
    _evaluation_progress(progress, ev, where)
    if isinstance(executor, SequentialExecutor):
        return _evaluate(run, ev, executor)
    if isinstance(executor, ProcessExecutor):  # one pool for both, its workers forked here
        executor.__enter__()  # (this thread, before the background one starts)

        def pooled() -> dict[str, Any]:
            try:
                return _evaluate(run, ev, executor)
            finally:
                executor.__exit__(None, None, None)
        return Background(pooled, cancel=executor.cancel)
    return Background(lambda: _evaluate(run, ev, executor))


def _evaluation_progress(progress: Progress, ev: Any, where: str) -> None:
    progress(2, f"evaluating stability ({ev.pushes} pushes, {len(ev.noise_levels)} noise "
                f"levels){where} ...")
    progress(3, f"evaluating adaptability ({', '.join(ev.terrains)}){where} ...")


def finish_evaluation(run: Any, evaluation: Any, progress: Progress) -> dict[str, Any]:
    """The evaluation's value, waiting for a background one (the wait is timed)."""
    if isinstance(evaluation, dict):
        return _timed(run, evaluation)
    start = time.perf_counter()
    if not evaluation.done():
        progress(3, "waiting for the evaluation trials ...")
    value = evaluation.result()
    run.timings["evaluation_wait"] = time.perf_counter() - start
    return _timed(run, value)


def _timed(run: Any, value: dict[str, Any]) -> dict[str, Any]:
    """The evaluation's value without its wall times, which go to ``run.timings``."""
    run.timings.update(value.pop("timings", {}))
    return value
