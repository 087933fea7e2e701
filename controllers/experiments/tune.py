"""``invopt tune``: the config that works best on given terrains, by Bayesian optimisation.

1. :func:`plan_tune` builds and checks everything first (base config, search space,
   objective, terrains, commands, budget), so a typo fails in a second and writes nothing;
2. :func:`run_tune` asks Optuna (TPE by default, or CMA-ES, or random search) for
   trials in batches, runs every trial's runs (terrains x commands x ``seeds``,
   :mod:`controllers.experiments.tune_eval`) on an executor of :mod:`invopt.parallel`, and tells it
   the objective (:mod:`controllers.experiments.tune_space`) until ``budget`` trials are complete or
   ``timeout`` passes. The study lives in a journal file (``storage``): a second run with
   the same storage and settings resumes it (and refuses other settings);
3. the best trial's config and the base config then run on ``holdout`` unseen seeds in
   the same process (survival, tracking, cost of transport side by side);
4. ``DIR/best.toml`` (the config, for ``--config``), ``DIR/trials.parquet`` (one row per
   trial), ``DIR/summary.json`` and ``DIR/tune.html`` (history and Pareto front,
   :mod:`reports.tune_page`) are written, each atomically.

Optuna is used for its samplers and its resumable storage; its trials' values are the
mean objective over the runs, with the terms kept as trial attributes.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from controllers.experiments.tune_eval import TuneJob, run_job
from controllers.experiments.tune_space import (
    Objective,
    Param,
    apply_params,
    parse_objective,
    parse_params,
    suggest,
)
from invopt.errors import ConfigError

__all__ = ["HOLDOUT_SEED", "TunePlan", "check_out_dir", "plan_tune", "run_score", "run_tune",
           "write_outputs"]

HOLDOUT_SEED = 1000  # held-out seeds are 1000, 1001, ...
SAMPLERS = ("tpe", "cmaes", "random")


@dataclasses.dataclass(frozen=True)
class TunePlan:
    """A checked tuning problem (:func:`plan_tune`)."""

    controller: str
    robot: str
    base: Any
    params: tuple[Param, ...]
    objective: Objective
    terrains: tuple[str, ...]
    vx: tuple[float, ...]
    seeds: int
    holdout: int
    budget: int
    timeout: float | None
    sampler: str
    seed: int
    study: str

    def spec(self) -> dict[str, Any]:
        """What a resumed study must match (JSON-ready)."""
        from invopt.config import to_dict

        return {"controller": self.controller, "robot": self.robot,
                "base": to_dict(self.base), "params": [p.text() for p in self.params],
                "objective": dataclasses.asdict(self.objective),
                "terrains": list(self.terrains), "vx": list(self.vx), "seeds": self.seeds}


def _count(value: Any, name: str, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ConfigError(f"--{name}: expected an integer >= {low}, found {value!r}", key=name)
    return value


def plan_tune(controller: str, terrains: Sequence[str], robot: str = "go2",
              vx: Sequence[float] = (0.5,), params: Sequence[str] = (),
              objective: str | None = None, config_path: str | Path | None = None,
              seeds: int = 3, holdout: int = 10, budget: int = 60,
              timeout: float | None = None, sampler: str = "tpe", seed: int = 0,
              study: str = "invopt-tune") -> TunePlan:
    """Build and check a tuning problem (module docstring, step 1).

    Raises
    ------
    UnknownNameError
        On an unknown controller, robot or terrain.
    ConfigError
        On a bad config file, tune key, range, objective weight, terrain spec, command,
        count (``budget`` 0...) or sampler.
    """
    from controllers.experiments.registry import get_entry
    from controllers.robots import load_robot
    from controllers.sim.terrain_spec import parse_terrain
    from invopt.config import load_toml

    budget = _count(budget, "budget", 1)
    seeds, holdout = _count(seeds, "seeds", 1), _count(holdout, "holdout", 0)
    if timeout is not None and not (isinstance(timeout, int | float) and timeout > 0):
        raise ConfigError(f"--timeout: expected a positive number of seconds, found "
                          f"{timeout!r}", key="timeout")
    if sampler not in SAMPLERS:
        raise ConfigError(f"--sampler: expected one of {', '.join(SAMPLERS)}, found "
                          f"{sampler!r}", key="sampler")
    entry = get_entry(controller)
    if entry.command is None:
        raise ConfigError(f"invopt tune walks terrains: {controller!r} takes no locomotion "
                          "command; tune a locomotion controller (mpc, leg-utility)",
                          key="controller")
    bot = load_robot(robot)
    base = entry.default_config(bot)
    if config_path is not None:
        base = load_toml(config_path, entry.config_class, base=base)
    if not terrains:
        raise ConfigError("--terrain: expected at least one terrain spec", key="terrain")
    for spec in terrains:
        parse_terrain(spec, seed=0)
    speeds = tuple(float(v) for v in vx)
    if not speeds or not all(math.isfinite(v) and 0.05 <= v <= 3.0 for v in speeds):
        raise ConfigError(f"--vx: expected forward speeds in [0.05, 3] m/s, found "
                          f"{list(vx)}", key="vx")
    return TunePlan(controller, robot, base, parse_params(params, base, controller),
                    parse_objective(objective), tuple(terrains), speeds, seeds, holdout,
                    budget, None if timeout is None else float(timeout), sampler, int(seed),
                    str(study))


def _jobs(plan: TunePlan, config: Any, seeds: Sequence[int]) -> list[TuneJob]:
    return [TuneJob(plan.controller, plan.robot, config, terrain, v, int(s))
            for terrain in plan.terrains for v in plan.vx for s in seeds]


def run_score(objective: Objective, run: dict[str, Any]) -> float:
    """One run's objective (:mod:`controllers.experiments.tune_space`)."""
    ok = run["survived"] and run["crossed"]
    fail = 0.0 if ok else 1.0 - 0.5 * float(run["progress"])
    tracking = run["tracking"] if math.isfinite(run["tracking"]) else 1.0
    cot = min(run["cot"], 5.0) if math.isfinite(run["cot"]) else 5.0
    torque = run["torque"] if math.isfinite(run["torque"]) else 1.0
    return (objective.survival * fail + objective.tracking * tracking + objective.cot * cot
            + objective.torque * torque)


def summarise(objective: Objective, runs: Sequence[dict[str, Any]]) -> dict[str, float]:
    """Mean objective and terms of a config's runs."""
    import numpy as np

    def mean(key: str) -> float:
        values = [r[key] for r in runs if math.isfinite(r[key])]
        return float(np.mean(values)) if values else math.nan

    return {"objective": float(np.mean([run_score(objective, r) for r in runs])),
            "survival": float(np.mean([r["survived"] and r["crossed"] for r in runs])),
            "tracking": mean("tracking"), "cot": mean("cot"), "torque": mean("torque"),
            "runs": len(runs), "errors": sum(r["error"] is not None for r in runs)}


def _sampler(plan: TunePlan) -> Any:
    import optuna

    if plan.sampler == "cmaes":
        return optuna.samplers.CmaEsSampler(seed=plan.seed, warn_independent_sampling=False)
    if plan.sampler == "random":
        return optuna.samplers.RandomSampler(seed=plan.seed)
    return optuna.samplers.TPESampler(seed=plan.seed, multivariate=True)


def open_study(plan: TunePlan, storage: str | Path) -> Any:
    """The study in the journal file ``storage`` (created, or resumed when its settings are
    this plan's).

    Raises
    ------
    ConfigError
        When the storage holds a study of this name with other settings.
    """
    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    Path(storage).parent.mkdir(parents=True, exist_ok=True)
    backend = JournalStorage(JournalFileBackend(str(storage)))
    study = optuna.create_study(study_name=plan.study, storage=backend, direction="minimize",
                                sampler=_sampler(plan), load_if_exists=True)
    spec = json.loads(json.dumps(plan.spec()))
    found = study.user_attrs.get("spec")
    if found is None:
        study.set_user_attr("spec", spec)
    elif found != spec:
        diff = sorted(k for k in spec if spec[k] != found.get(k))
        raise ConfigError(f"--storage {storage}: study {plan.study!r} was run with other "
                          f"settings ({', '.join(diff)} differ); give a new --storage or "
                          "--study to start another", key="storage")
    return study


def run_tune(plan: TunePlan, storage: str | Path, executor: Any = None,
             progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run the study to its budget, then the held-out comparison (module docstring, 2-3);
    returns the summary (``best``, ``holdout``, ``trials``, ``wall_s``...)."""
    import optuna

    from invopt.parallel import SequentialExecutor

    executor = executor or SequentialExecutor()
    study = open_study(plan, storage)
    batch = max(1, int(getattr(executor, "max_workers", 1)))
    start = time.perf_counter()
    tuning = list(range(plan.seeds))
    while True:
        done = sum(t.state == optuna.trial.TrialState.COMPLETE for t in study.trials)
        over = plan.timeout is not None and time.perf_counter() - start > plan.timeout
        if done >= plan.budget or over:
            break
        trials = [study.ask() for _ in range(min(batch, plan.budget - done))]
        values = [suggest(t, plan.params) for t in trials]
        configs = [apply_params(plan.base, v, plan.params) for v in values]
        jobs = [j for c in configs for j in _jobs(plan, c, tuning)]
        t0 = time.perf_counter()
        results = executor.map(run_job, jobs)
        per = len(jobs) // len(trials)
        for k, (trial, v) in enumerate(zip(trials, values, strict=True)):
            s = summarise(plan.objective, results[k * per:(k + 1) * per])
            for key, value in s.items():
                trial.set_user_attr(key, value)
            trial.set_user_attr("values", json.loads(json.dumps(v)))
            trial.set_user_attr("wall_s", (time.perf_counter() - t0) / len(trials))
            study.tell(trial, s["objective"])
            if progress is not None:
                progress(f"[{done + k + 1}/{plan.budget}] trial {trial.number}: objective "
                         f"{s['objective']:.3f} (survival {s['survival']:.0%}, tracking "
                         f"{s['tracking']:.3f} m/s); best {study.best_value:.3f}")
    wall = time.perf_counter() - start
    return _finish(plan, study, executor, wall, progress)


def _finish(plan: TunePlan, study: Any, executor: Any, wall: float,
            progress: Callable[[str], None] | None) -> dict[str, Any]:
    import optuna

    complete = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    if not complete:
        raise ConfigError("invopt tune: no trial completed within --timeout; raise it",
                          key="timeout")
    best = study.best_trial
    best_config = apply_params(plan.base, best.user_attrs["values"], plan.params)
    holdout = list(range(HOLDOUT_SEED, HOLDOUT_SEED + plan.holdout))
    comparison: dict[str, Any] = {"seeds": holdout}
    if holdout:
        if progress is not None:
            progress(f"held-out seeds {holdout[0]}..{holdout[-1]}: best and base configs ...")
        configs = {"best": best_config, "base": plan.base}
        jobs = {name: _jobs(plan, c, holdout) for name, c in configs.items()}
        runs = executor.map(run_job, jobs["best"] + jobs["base"])
        n = len(jobs["best"])
        comparison["best"] = summarise(plan.objective, runs[:n])
        comparison["base"] = summarise(plan.objective, runs[n:])
        comparison["runs"] = {"best": runs[:n], "base": runs[n:]}
    return {"plan": plan.spec(), "study": plan.study, "budget": plan.budget,
            "trials": len(complete), "wall_s_this_run": wall,
            "wall_s_trials": float(sum(t.user_attrs.get("wall_s", 0.0) for t in complete)),
            "sampler": plan.sampler, "best": {"trial": best.number, "objective": best.value,
                                              "values": best.user_attrs["values"],
                                              **{k: best.user_attrs.get(k) for k in
                                                 ("survival", "tracking", "cot", "torque")}},
            "holdout": comparison, "best_config": best_config,
            "table": trial_table(complete, plan.params)}


def trial_table(trials: Sequence[Any], params: Sequence[Param]) -> list[dict[str, Any]]:
    """One row per complete trial: number, objective, terms, wall time, the values."""
    rows = []
    for t in trials:
        row = {"trial": t.number, "objective": t.value,
               **{k: t.user_attrs.get(k) for k in ("survival", "tracking", "cot", "torque",
                                                   "wall_s")}}
        for p in params:
            v = t.user_attrs["values"].get(p.key)
            row[p.key] = json.dumps(v) if isinstance(v, list) else v
        rows.append(row)
    return rows


def check_out_dir(out: str | Path) -> Path:
    """``out`` as a Path, refused before a run if it is an existing file.

    Raises
    ------
    ConfigError
        When ``out`` exists and is not a folder.
    """
    path = Path(out)
    if path.exists() and not path.is_dir():
        raise ConfigError(f"--out: expected a folder, found the file {str(path)!r}; give a "
                          "folder name", key="out")
    return path


def write_outputs(summary: dict[str, Any], out: str | Path) -> dict[str, Path]:
    """``best.toml``, ``trials.parquet``, ``summary.json`` and ``tune.html`` in ``out``
    (each written to a temporary file and renamed)."""
    import pandas as pd

    from controllers.experiments.scoring_report import write_json
    from invopt.config import to_toml
    from invopt.io import atomic_write
    from reports.tune_page import write_tune_html

    out = check_out_dir(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"best": out / "best.toml", "trials": out / "trials.parquet",
             "summary": out / "summary.json", "html": out / "tune.html"}
    text = to_toml(summary["best_config"])
    atomic_write(paths["best"], lambda tmp: Path(tmp).write_text(text))
    frame = pd.DataFrame(summary["table"])
    atomic_write(paths["trials"], lambda tmp: frame.to_parquet(tmp, index=False))
    content = {k: v for k, v in summary.items() if k not in ("best_config", "table")}
    content["files"] = {k: p.name for k, p in paths.items()}
    write_json(paths["summary"], content)
    write_tune_html(paths["html"], content, summary["table"])
    return paths
