"""``invopt score``: simulate, evaluate, fit, run the Q-gradient controller, report.

For a registered controller (:func:`score_controller`) or any log (:func:`score_log`):

1. the standard scenario is simulated (:func:`controllers.experiments.scenario.simulate_command`),
   or the log is read;
2. stability (seeded pushes, sensor noise) and 3. adaptability (terrains relative to
   flat) are measured in closed loop (:mod:`controllers.experiments.evaluation`), by
   default in a forked child beside steps 4 and 5
   (:mod:`controllers.experiments.score_evaluation`);
4. the reward is fitted: ``InverseLQR(model="srb")`` for ``mpc`` and ``leg-utility``
   (state and ground-reaction forces), ``InverseLQR(model="joint")`` for ``position``
   and ``impedance`` (joint state and torques); a log of another controller uses the SRB
   model when it commands ground-reaction forces and has the mass and inertia, else the
   joint-space model (a stand, whose planted feet let the joints move only together with
   the body, is fitted on the state directions it excites and the verdict names the
   others: :class:`invopt.inverse.estimator.InverseLQR`, ``excitation``); a simulated
   locomotion controller first runs its identification protocol and the classes are fitted
   on the pooled logs; the MPC class (inverse KKT on the plans, or the closed-loop inverse
   MPC without them) is fitted beside the LQR class (:mod:`controllers.experiments.score_classes`);
5. SRB model: the Q-gradient controller (:mod:`controllers.qgradient`) runs the same
   scenario (same initial state, seed, terrain and command) in place of the MPC; its
   survival and tracking sit next to the original's, and the discounted returns of both
   runs under the recovered reward give the optimality gap in simulation; the analytic
   gap on the linearised model compares the regressed gain with the CARE's
   (:func:`invopt.score.analytic_gap`; the runs: :mod:`controllers.experiments.score_qgradient`,
   in a forked child beside the class fits where it can); the MPC class re-runs the
   controller with its fitted weights; the classes are ranked
   (:mod:`invopt.inverse.select`) and the best supported leads the verdict;
6. ``report.html``, ``recording.rrd`` and ``scorecard.json`` are written (atomically).

A log is re-simulated (steps 2, 3 and 5) when its metadata names a registered
controller and a config that loads (a simulated log); otherwise those entries say
"not measured: log only" and why.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from controllers.experiments.evaluation import EvaluationConfig
from controllers.experiments.score_evaluation import (
    executor_for,
    finish_evaluation,
    forks,
    start_evaluation,
)
from controllers.experiments.score_qgradient import qg_skip as _qg_skip
from controllers.experiments.score_qgradient import qgradient as _qgradient
from controllers.experiments.score_result import ScoreResult
from invopt.errors import ConfigError

__all__ = ["MODEL_OF", "SCORE_FILES", "SHORT_EVALUATION", "ScoreResult", "ScoreSettings",
           "score_controller", "score_log", "settings_for", "stderr_progress"]

#: Reduced model of each registered controller (issue 5).
MODEL_OF = {"mpc": "srb", "leg-utility": "srb", "position": "joint", "impedance": "joint"}
STEPS = 6
#: The files of a score folder (the folder is written as a whole: nothing else may be there).
SCORE_FILES = ("report.html", "recording.rrd", "scorecard.json")
#: The ``--trials short`` evaluation: 2 pushes, 1 noise level, flat and slope, 2.5 s trials.
SHORT_EVALUATION = EvaluationConfig(duration=2.5, settle=0.5, pushes=2, push_time=(1.0, 1.5),
                                    noise_levels=(1.0,), terrains=("flat", "slope"))
Progress = Callable[[int, str], None]


def stderr_progress(step: int, text: str) -> None:
    """Print ``[step/6] text`` on stderr (the CLI's progress lines)."""
    print(f"[{step}/{STEPS}] {text}", file=sys.stderr, flush=True)


@dataclasses.dataclass(frozen=True)
class ScoreSettings:
    """Sizes of a score run.

    Attributes
    ----------
    evaluation : EvaluationConfig
        Stability and adaptability trials (default: the standard evaluation).
    evaluate : bool
        Run steps 2 and 3 (``False``: those entries say they were skipped).
    qgradient : bool
        Run the Q-gradient controller (step 5) for SRB fits.
    qgradient_factors : tuple of float
        Extra Q-gradient runs with the command scaled by these factors (locomotion with a
        non-zero constant command; the original controller runs them too).
    structure : {"diagonal", "block", "full"}
        Reward structure of the fit.
    tau : "auto" or float
        Discount time constant of the fit, s.
    workers : int or None
        Processes for the evaluation trials: 1 runs them in this process, one after the
        other, before the fits; ``N > 1`` on a local pool of ``N``; ``None`` (the CLI's
        default) one process per spare core (:func:`invopt.parallel.spare_cores`, at most
        4), or sequential on a single core. A pool or a Dask cluster runs the trials
        beside this process's own steps (simulation of the protocol, fits, Q-gradient
        run), which wait for them only to write the reports; the results are the same
        (every trial is seeded up front).
    dask : str or None
        A Dask scheduler address: run the evaluation trials on that cluster instead
        (:mod:`invopt.parallel`).
    plans : bool
        Use the MPC's logged plans (exact inverse KKT); ``False`` hides them, so the MPC
        class is fitted by the closed-loop inverse MPC, as for a robot's log.
    protocol : bool
        Simulate the identification protocol of a locomotion controller and fit the
        classes on the pooled logs (:mod:`controllers.experiments.score_classes`).
    """

    evaluation: EvaluationConfig = dataclasses.field(default_factory=EvaluationConfig)
    evaluate: bool = True
    qgradient: bool = True
    qgradient_factors: tuple[float, ...] = (0.5,)
    structure: str = "diagonal"
    tau: str | float = "auto"
    workers: int | None = 1
    dask: str | None = None
    plans: bool = True
    protocol: bool = True


@dataclasses.dataclass
class _Run:
    """What the steps share."""

    log: Any
    robot: Any = None
    controller: str | None = None
    config: Any = None
    sim: Any = None
    terrain: Any = None
    resim_reason: str = ""
    timings: dict[str, float] = dataclasses.field(default_factory=dict)
    source: Any = None  # a score --log input (controllers.experiments.score_input.ScoreInput)


def settings_for(trials: str = "standard", workers: int | None = 1,
                 dask: str | None = None, plans: bool = True,
                 protocol: bool = True) -> ScoreSettings:
    """Settings of the CLI's ``--trials`` (``standard``, ``short`` or ``none``);
    ``workers`` as :attr:`ScoreSettings.workers`.

    Raises
    ------
    ConfigError
        On another name or ``workers < 1``.
    """
    executor_for(workers, dask)  # refuses bad workers, or --workers N with --dask, up front
    common = {"workers": workers, "dask": dask, "plans": plans, "protocol": protocol}
    if trials == "standard":
        return ScoreSettings(**common)
    if trials == "short":
        return ScoreSettings(evaluation=SHORT_EVALUATION, **common)
    if trials == "none":
        return ScoreSettings(evaluate=False, **common)
    raise ConfigError(f"trials: expected 'standard', 'short' or 'none', found {trials!r}",
                      key="trials")


def score_controller(controller: str, out: str | Path, robot: str = "go2",
                     duration: float | None = None, seed: int = 0,
                     config_path: str | Path | None = None, gait: str | None = None,
                     vx: float | None = None, vy: float | None = None,
                     yaw_rate: float | None = None, terrain: str | None = None,
                     settings: ScoreSettings | None = None,
                     progress: Progress = stderr_progress) -> ScoreResult:
    """Score a registered controller on its standard scenario (the simulate options).

    Raises
    ------
    UnknownNameError
        On an unknown controller, robot, gait or terrain.
    ConfigError
        On a bad config file or command, or bad settings.
    """
    from controllers.experiments.scenario import simulate_command
    from invopt.outputs import check_folder

    check_folder(out, inputs=[config_path], owned=SCORE_FILES)
    settings = settings or ScoreSettings()
    settings.evaluation.check()
    early: dict[str, Any] = {}

    def start_early(bot: Any, config: Any) -> None:
        """The forked trials start once the controller is built (its kernels loaded), so
        they run beside the first simulation too."""
        if forks(settings):
            early["run"] = _Run(None, robot=bot, controller=controller, config=config)
            early["job"] = start_evaluation(early["run"], settings, progress)

    progress(1, f"simulating {controller} on {robot} ...")
    start = time.perf_counter()
    try:
        result = simulate_command(controller=controller, robot=robot, duration=duration,
                                  seed=seed, config_path=config_path, gait=gait, vx=vx, vy=vy,
                                  yaw_rate=yaw_rate, terrain=terrain, on_controller=start_early)
        run = _rerun_setup(result.log)
    except BaseException:
        if "job" in early:
            early["job"].cancel()
        raise
    run.timings["simulate"] = time.perf_counter() - start
    job = early.get("job")
    if job is not None and (run.controller, run.config) != (controller, early["run"].config):
        job.cancel()  # the log's setup is not the one the trials ran (cannot happen today)
        job = None
    return _score(run, Path(out), settings, progress, evaluation=job)


def score_log(path: str | Path, out: str | Path, settings: ScoreSettings | None = None,
              progress: Progress = stderr_progress) -> ScoreResult:
    """Score any log; re-simulate what needs the controller when the metadata allow it.

    Raises
    ------
    LogSchemaError
        If the file is not a valid invopt log.
    """
    from controllers.experiments.score_input import read_for_score
    from invopt.outputs import check_folder

    check_folder(out, inputs=[path], owned=SCORE_FILES)
    progress(1, f"reading {path} ...")
    start = time.perf_counter()
    source = read_for_score(path)  # bounded memory: the fit streams the file itself
    if source.stride > 1:
        progress(1, f"{source.n_rows} ticks: the fit uses all, the report every "
                    f"{source.stride}th, the inverse KKT {len(source.solves or ())} of "
                    f"{source.n_solves} MPC solves")
    run = _rerun_setup(source.log)
    run.source = source
    run.timings["read"] = time.perf_counter() - start
    return _score(run, Path(out), settings or ScoreSettings(), progress)


def _rerun_setup(log: Any) -> _Run:
    """Controller, config, sim config and terrain from the log's metadata, if they load."""
    from controllers.experiments.registry import CONTROLLERS
    from controllers.robots import load_robot
    from controllers.sim.config import SimConfig
    from invopt.config import from_dict
    from invopt.errors import InvoptError

    meta = log.meta
    run = _Run(log)
    if meta.controller not in CONTROLLERS:
        run.resim_reason = (f"the log's controller {meta.controller!r} is not a registered "
                            "controller, so it cannot be run in closed loop")
        return run
    entry = CONTROLLERS[meta.controller]
    try:
        bot = load_robot(meta.robot)
        config = from_dict(dict(meta.controller_config), entry.config_class,
                           base=entry.default_config(bot))
        sim = from_dict(dict(meta.extra.get("sim", {})), SimConfig)
        terrain = _terrain(meta.extra.get("terrain"))
    except (InvoptError, TypeError, ValueError, AttributeError, KeyError) as exc:
        # a config or terrain of another version or tool: scored as a log only
        run.resim_reason = f"the log's metadata do not give a runnable setup ({exc})"
        return run
    run.robot, run.controller, run.config, run.sim, run.terrain = bot, meta.controller, \
        config, sim, terrain
    return run


def _terrain(spec: Any) -> Any:
    if not spec:
        return None
    from controllers.sim.terrain import make_terrain

    params = {k: tuple(v) if isinstance(v, list) else v for k, v in spec.items() if k != "name"}
    return make_terrain(spec["name"], **params)


def _model_of(run: _Run) -> str:
    if run.log.meta.controller in MODEL_OF:
        return MODEL_OF[run.log.meta.controller]
    meta = run.log.meta
    return "srb" if meta.commands_grf and meta.mass and meta.inertia_body else "joint"


def _score(run: _Run, out: Path, settings: ScoreSettings, progress: Progress,
           evaluation: Any = None) -> ScoreResult:
    """Steps 2 to 6 on ``run``; ``evaluation``: trials started already (forked early)."""
    from controllers.experiments import scoring_report
    from invopt.outputs import atomic_folder

    settings.evaluation.check()
    if evaluation is None:
        evaluation = start_evaluation(run, settings, progress)
    try:
        model_key, classes, est, fit_error, kkt, qg = _fit_steps(run, settings, progress)
    except BaseException:
        if not isinstance(evaluation, dict):  # its trials are not needed any more
            evaluation.cancel()
        raise
    ev = finish_evaluation(run, evaluation, progress)
    progress(6, f"writing the reports to {out} ...")
    start = time.perf_counter()
    with atomic_folder(out) as tmp:  # the folder appears whole, or the old one stays
        result = scoring_report.write_reports(run, est, ev, qg, tmp, model_key, fit_error, kkt,
                                              classes)
        run.timings["reports"] = time.perf_counter() - start
        result.summary["timings_s"] = dict(run.timings)
        result.summary["log_rows"] = None if run.source is None else run.source.describe()
        scoring_report.write_json(result.paths["scorecard"], result.summary)
    paths = {k: Path(os.path.realpath(out)) / p.name for k, p in result.paths.items()}
    return dataclasses.replace(result, paths=paths)


def _fit_steps(run: _Run, settings: ScoreSettings, progress: Progress) -> tuple:
    """Steps 4 and 5: protocol, fits of the classes, Q-gradient run, reproduction."""
    from controllers.experiments import score_classes as sc
    from invopt.errors import InvoptError
    from invopt.parallel import Forked

    model_key = _model_of(run)
    classes = _protocol(run, settings, progress)
    progress(4, f"fitting the reward ({model_key} model) ...")
    start = time.perf_counter()
    est, fit_error = None, ""
    try:
        est = _fit(run, settings, classes.logs)
    except InvoptError as exc:  # e.g. a stand that does not excite the joints independently
        fit_error = f"{type(exc).__name__}: {exc}"
        progress(4, f"the fit failed; the report says why ({fit_error[:80]}...)")
    run.timings["fit"] = time.perf_counter() - start
    if est is not None and len(classes.logs) > 1:
        _standard_only(run, est, settings, classes, progress)
    skip = _qg_skip(run, est, settings)
    # the Q-gradient runs in a forked child beside the classes' fits where it can
    qg_job = None if skip is not None else Forked(_qgradient_timed, run, est, settings)
    try:
        kkt = sc.fit_classes(run, classes, settings.plans, progress)
        start = time.perf_counter()
        sc.reproduce_classes(run, classes, settings.evaluation.settle, progress)
        run.timings["reproduction"] = time.perf_counter() - start
    except BaseException:
        if qg_job is not None:  # its result is not needed any more
            qg_job.cancel()
        raise
    qg: dict[str, Any] = {"reason": skip or ""}
    if qg_job is None:
        progress(5, f"Q-gradient controller not run: {skip}")
    else:
        progress(5, "running the Q-gradient controller in closed loop"
                    f"{' (beside the class fits)' if qg_job.forked else ''} ...")
        start = time.perf_counter()
        qg, run.timings["qgradient"] = qg_job.result()
        if qg_job.forked:
            run.timings["qgradient_wait"] = time.perf_counter() - start
    sc.finish_classes(run, classes, est, qg, settings.evaluation.settle, progress)
    return model_key, classes, est, fit_error, kkt, qg


def _qgradient_timed(run: _Run, est: Any, settings: ScoreSettings
                     ) -> tuple[dict[str, Any], float]:
    """The Q-gradient runs (:func:`~controllers.experiments.score_qgradient.qgradient`), or
    why they could not run, and their wall time."""
    from invopt.errors import InvoptError

    start = time.perf_counter()
    try:
        qg = _qgradient(run, est, settings)
    except InvoptError as exc:  # a fit whose Q function cannot drive the robot
        qg = {"reason": f"the Q-gradient controller could not run: {exc}"}
    return qg, time.perf_counter() - start


def _protocol(run: _Run, settings: ScoreSettings, progress: Progress) -> Any:
    """The logs the classes are fitted on: the run's, and for a simulated locomotion
    controller its identification protocol (:mod:`controllers.experiments.score_classes`)."""
    from controllers.experiments import score_classes as sc

    classes = sc.ClassResults(logs=[run.log])
    if settings.protocol and run.controller in sc.LOCOMOTION and run.source is None:
        progress(4, "simulating the identification protocol (command steps, pushes) ...")
        start = time.perf_counter()
        plog, classes.protocol = sc.protocol_log(run)
        classes.logs.append(plog)
        run.timings["protocol"] = time.perf_counter() - start
    return classes


def _standard_only(run: _Run, est: Any, settings: ScoreSettings, classes: Any,
                   progress: Progress) -> None:
    """What the standard scenario alone identifies (the LQR class at the pooled fit's
    discount: a profile over tau on the weaker log alone took ten times as long, 56 s
    for leg-utility)."""
    from controllers.experiments import score_classes as sc
    from invopt.errors import InvoptError

    start = time.perf_counter()
    progress(4, "fitting the reward on the standard scenario alone (excitation) ...")
    try:
        classes.lqr_parts = sc.lqr_parts(est, _fit(run, dataclasses.replace(
            settings, tau=est.tau_)))
    except InvoptError as exc:
        classes.lqr_parts = sc.lqr_parts(est, None, f"{type(exc).__name__}: {exc}")
    run.timings["fit_standard_only"] = time.perf_counter() - start


def _fit(run: _Run, settings: ScoreSettings, logs: list | None = None) -> Any:
    """The LQR class of the model (on the pooled ``logs`` when there are several)."""
    from invopt.inverse.estimator import InverseLQR

    model = _model_of(run)
    pin_model = None
    if model == "joint":
        from controllers.robots import load_robot

        pin_model = (run.robot or load_robot(run.log.meta.robot)).pin_model
    data = run.log if run.source is None else run.source.path  # a log file: streamed
    if logs is not None and len(logs) > 1:
        from controllers.experiments.score_classes import pooled_log

        data = pooled_log(logs)
    from controllers.experiments.stand_oracle import STANDS, standing_rows

    if run.controller in STANDS and run.source is None:  # the stationary part of a stand
        from invopt.log import Log

        keep = standing_rows(run.log, run.config)
        data = Log(run.log.frame[keep].reset_index(drop=True), run.log.meta)
    return InverseLQR(structure=settings.structure, tau=settings.tau, model=model,
                      pin_model=pin_model).fit(data)
