"""Parameter sweeps: one closed-loop run (and optionally a fit) per point of a grid.

A sweep is the Cartesian product of the locomotion command (gaits, ``vx``, ``vy``, yaw
rates), terrains, seeds and any config keys (``--grid 'KEY=[v1, v2]'``, the keys of
``invopt config show``; nested keys with dots, e.g. ``swing.height``). Every point's
config is built and validated here before anything runs, so a typo fails in a second,
not after an hour. Each point runs the controller's standard scenario and is reduced to
one table row: its labels, survival and the tracking errors of
:func:`controllers.experiments.evaluation.trial_metrics` (velocity error in the heading frame,
height
error, tilt, over :math:`t \\ge` ``settle``), the real-time factor, the controller's
mean compute time per tick and, for the MPC, its fallbacks (late or failed solves), and
with ``fit`` the fitted weights (``fit.w.<term>``) and their quality (``mpc``: inverse
KKT on the logged plans; ``srb``: the discounted-LQR reward class, with ``fit.tau``).
A point that fails with a toolkit error (a fall is not an error) keeps its row, with the
message in ``error``.

Points are independent and seeded, so the table does not depend on the executor
(:mod:`invopt.parallel`: in this process, a local process pool, or a Dask cluster); wall
times aside.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import time
import tomllib
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Literal

from controllers.experiments.registry import get_entry
from controllers.sim.config import SimConfig
from invopt.errors import ConfigError, InvoptError

__all__ = [
    "MAX_POINTS",
    "SweepPoint",
    "check_table_path",
    "parse_grid",
    "parse_values",
    "run_point",
    "run_sweep",
    "summary_lines",
    "sweep_points",
    "write_table",
]

FitModel = Literal["none", "srb", "mpc"]
TABLE_SUFFIXES = (".parquet", ".csv")
#: Largest grid run without ``max_points`` (``--max-points``).
MAX_POINTS = 10_000


@dataclasses.dataclass(frozen=True)
class SweepPoint:
    """One run of a sweep (picklable: names, frozen configs and plain values).

    ``labels`` are the row's first columns (point index, controller, robot, command,
    terrain, seed, duration and the grid keys' values, non-scalars as JSON text).
    """

    labels: dict[str, Any]
    controller: str
    robot: str
    config: Any
    sim: SimConfig
    terrain: str | None
    fit: FitModel = "none"
    log_path: str | None = None
    settle: float = 1.0


def parse_values(text: str | None, kind: Callable[[str], Any], flag: str) -> list[Any]:
    """``"0.5,1.0"`` -> ``[0.5, 1.0]`` (``None`` -> ``[None]``: the option not given).

    Raises
    ------
    ConfigError
        On an empty item or one ``kind`` does not read.
    """
    if text is None:
        return [None]
    out = []
    for item in str(text).split(","):
        item = item.strip()
        try:
            if not item:
                raise ValueError("empty item")
            out.append(kind(item))
        except ValueError:
            raise ConfigError(f"{flag}: expected comma-separated values such as "
                              f"{'0.5,1.0' if kind is float else 'a,b'}, found {text!r}",
                              key=flag.lstrip("-")) from None
    return out


def parse_grid(items: Sequence[str]) -> dict[str, list[Any]]:
    """``["force_weight=[1e-5, 4e-5]", ...]`` -> ``{"force_weight": [1e-5, 4e-5], ...}``.

    The text after ``=`` is a TOML array of the values to sweep (so a value can itself be
    an array: ``state_weights=[[...], [...]]``).

    Raises
    ------
    ConfigError
        On a missing ``=``, a repeated key, or a value that is not a non-empty TOML array.
    """
    grid: dict[str, list[Any]] = {}
    for item in items:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"--grid: expected KEY=[v1, v2, ...], found {item!r}", key="grid")
        if key in grid:
            raise ConfigError(f"--grid: key {key!r} given twice; list all its values in one "
                              "array", key=key)
        try:
            values = tomllib.loads(f"v = {value.strip()}")["v"]
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"--grid {key}: expected a TOML array such as [1e-5, 4e-5], "
                              f"found {value.strip()!r} ({exc})", key=key) from None
        if not isinstance(values, list) or not values:
            raise ConfigError(f"--grid {key}: expected a non-empty TOML array of values, found "
                              f"{value.strip()!r}", key=key)
        grid[key] = values
    return grid


def _nested(key: str, value: Any) -> dict[str, Any]:
    out: Any = value
    for part in reversed(key.split(".")):
        out = {part: out}
    return out


def _label(value: Any) -> Any:
    return value if value is None or isinstance(value, bool | int | float | str) else (
        json.dumps(value))


def sweep_points(
    controller: str,
    robot: str = "go2",
    gaits: Sequence[str | None] = (None,),
    vx: Sequence[float | None] = (None,),
    vy: Sequence[float | None] = (None,),
    yaw_rate: Sequence[float | None] = (None,),
    terrains: Sequence[str | None] = (None,),
    seeds: Sequence[int] = (0,),
    duration: float | None = None,
    config_path: str | Path | None = None,
    grid: dict[str, list[Any]] | None = None,
    fit: FitModel = "none",
    logs: str | Path | None = None,
    settle: float = 1.0,
    max_points: int | None = None,
    progress: Callable[[str], None] | None = None,
) -> list[SweepPoint]:
    """The points of a sweep, every config built and validated before any runs.

    Each point's config goes through :func:`controllers.experiments.limits.check_config` (every
    check the controller's constructor runs, and the limits) and its run settings through
    :meth:`SimConfig.steps_per_tick`, so that a bad value at any point fails here, naming
    the point.

    Parameters
    ----------
    max_points : int, optional
        Largest grid accepted (default :data:`MAX_POINTS`); the size is checked before
        any point is built.
    progress : callable, optional
        Called with a line of text while a large grid is validated.

    Raises
    ------
    UnknownNameError
        On an unknown controller, robot, gait or terrain.
    ConfigError
        On a bad config file, grid key or value, a command for a controller without one,
        an unknown ``fit``, a grid larger than ``max_points``, or a point that fails its
        checks.
    """
    from controllers.experiments.scenario import scenario_config
    from controllers.robots import load_robot
    from controllers.sim.terrain_spec import parse_terrain
    from invopt.config import from_dict, load_toml

    if fit not in ("none", "srb", "mpc"):
        raise ConfigError(f"--fit: expected none, srb or mpc, found {fit!r}", key="fit")
    entry = get_entry(controller)
    bot = load_robot(robot)
    base: Any = entry.default_config(bot)
    if config_path is not None:
        base = load_toml(config_path, entry.config_class, base=base)
    for name in terrains:
        if name is not None:
            parse_terrain(name)  # refuses an unknown name or a bad spec before anything runs
    grid = dict(grid or {})
    axes = [list(gaits), list(vx), list(vy), list(yaw_rate), list(terrains), list(seeds),
            *grid.values()]
    total = _check_size(axes, max_points)
    if progress is not None and total > 100:
        progress(f"sweep: validating {total} points ...")
    points = []
    checked: set[Any] = set()
    for index, combo in enumerate(itertools.product(*axes)):
        gait, vx_i, vy_i, w_i, terrain, seed, *values = combo
        config = base
        for key, value in zip(grid, values, strict=True):
            config = from_dict(_nested(key, value), entry.config_class, base=config,
                               validate=False)  # checked by _check_point, naming the point
        command = {"gait": gait, "vx": vx_i, "vy": vy_i, "yaw_rate": w_i}
        given = [k for k, v in command.items() if v is not None]
        if entry.command is None and given:
            raise ConfigError(f"controller {controller!r} takes no locomotion command, found "
                              f"{', '.join('--' + k.replace('_', '-') for k in given)}; drop "
                              "them, or sweep a locomotion controller", key=given[0])
        if entry.command is not None:
            config = entry.apply_command(config, **command)
        sim = scenario_config(controller, duration, int(seed))
        gait_cfg, cmd = getattr(config, "gait", None), getattr(config, "command", None)
        labels = {"point": index, "controller": controller, "robot": robot,
                  "gait": None if gait_cfg is None else gait_cfg.name,  # the effective ones
                  "vx": None if cmd is None else cmd.vx, "vy": None if cmd is None else cmd.vy,
                  "yaw_rate": None if cmd is None else cmd.yaw_rate,
                  "terrain": terrain or "flat floor",
                  "seed": int(seed), "duration": sim.duration,
                  **{key: _label(v) for key, v in zip(grid, values, strict=True)}}
        _check_point(index, labels, config, sim, checked)
        if progress is not None and total > 100 and (index + 1) % 10000 == 0:
            progress(f"sweep: {index + 1} of {total} points validated")
        log_path = None if logs is None else str(Path(logs) / f"point_{index:04d}.parquet")
        points.append(SweepPoint(labels, controller, robot, config, sim, terrain, fit,
                                 log_path, float(settle)))
    return points


def _check_size(axes: Sequence[Sequence[Any]], max_points: int | None) -> int:
    """The number of points of the grid ``axes``, refused above ``max_points``."""
    total = math.prod(len(a) for a in axes)
    limit = MAX_POINTS if max_points is None else int(max_points)
    if total > limit:
        sizes = " x ".join(str(len(a)) for a in axes if len(a) > 1)
        hint = ("pass --max-points " + str(total) + " to run it"
                if max_points is None else f"raise --max-points to {total} or shrink the grid")
        raise ConfigError(f"the sweep has {total} points ({sizes}), more than {limit}; {hint}",
                          key="max_points")
    return total


def _check_point(index: int, labels: dict[str, Any], config: Any, sim: SimConfig,
                 checked: set[Any]) -> None:
    """Every check of a run of ``config`` and ``sim``, naming the point on a failure."""
    from controllers.experiments.limits import check_config

    try:
        key = hash((config, sim))
    except TypeError:  # an unhashable value: check every time
        key = None
    if key is not None and key in checked:
        return
    try:
        check_config(config)
        sim.steps_per_tick(getattr(config, "control_hz", 500.0))
    except InvoptError as exc:
        shown = {k: v for k, v in labels.items()
                 if k not in ("point", "controller", "robot") and v is not None}
        raise ConfigError(f"sweep point {index} ({', '.join(f'{k}={v}' for k, v in shown.items())})"
                          f": {exc}; nothing was run", key=getattr(exc, "key", None)) from None
    if key is not None:
        checked.add(key)


def run_point(point: SweepPoint) -> dict[str, Any]:
    """Run one point; its table row (module docstring)."""
    import numpy as np

    from controllers.experiments.evaluation import trial_metrics
    from controllers.robots import load_robot
    from controllers.sim.runner import Simulator

    row: dict[str, Any] = dict(point.labels)
    try:
        bot = load_robot(point.robot)
        world = None
        if point.terrain is not None:
            from controllers.sim.terrain_spec import parse_terrain

            world = parse_terrain(point.terrain, seed=point.sim.seed)
        entry = get_entry(point.controller)
        start = time.perf_counter()
        result = Simulator(bot, point.sim, world).run(entry.make(bot, point.config))
        wall = time.perf_counter() - start
        log = result.log
        fall = log.meta.fall
        names = ("vel_err_mean", "vel_err_max", "height_err_mean", "height_err_max",
                 "tilt_mean", "tilt_max", "distance")
        row.update(survived=not result.fell,
                   fall_time=None if fall is None else float(fall["t"]),
                   fall_reason=None if fall is None else str(fall["reason"]),
                   **dict(zip(names, trial_metrics(log, bot, point.config, world, point.settle),
                              strict=True)),
                   real_time_factor=result.real_time_factor, wall_time=wall,
                   compute_time_mean=float(np.mean(log.frame["sim.compute_time"])))
        if "ctrl.mpc.fallback_count" in log.frame:  # late or failed MPC solves
            row["mpc_fallbacks"] = int(log.frame["ctrl.mpc.fallback_count"].iloc[-1])
        if point.log_path is not None:
            row["log"] = str(log.write(point.log_path))
        if point.fit != "none":
            row.update(_fit_row(log, point.fit))
    except InvoptError as exc:
        row["error"] = f"{type(exc).__name__}: {exc}"
    return row


def _fit_row(log: Any, model: FitModel) -> dict[str, Any]:
    """``fit.*`` columns: weights as ``fit.w.<term>``, r2, and tau (srb) or the KKT residual
    and whether the plans are explained (mpc); ``fit.error`` when the fit fails."""
    try:
        if model == "mpc":
            from invopt.inverse.kkt import InverseKKT

            report = InverseKKT().fit(log).summary()
            extra = {"fit.kkt_residual_median": report["kkt_residual_median"],
                     "fit.explained": bool(report["explained"])}
        else:
            from invopt.inverse.estimator import InverseLQR
            from invopt.inverse.report import fit_report

            report = fit_report(InverseLQR(model="srb").fit(log), log.meta)
            extra = {"fit.tau": report["tau"]}
    except InvoptError as exc:
        return {"fit.error": f"{type(exc).__name__}: {exc}"}
    r2 = report.get("r2")
    return {"fit.r2": None if r2 is None else float(r2), **extra,
            **{f"fit.w.{term}": float(v) for term, v in report["weights"].items()}}


def check_table_path(path: str | Path) -> Path:
    """``path`` as a Path, refused before a sweep runs unless it ends in .parquet or .csv.

    Raises
    ------
    ConfigError
        On another suffix.
    """
    path = Path(path)
    if path.suffix.lower() not in TABLE_SUFFIXES:
        raise ConfigError(f"--out: expected a .parquet or .csv table, found {str(path)!r}; "
                          "name the file TABLE.parquet or TABLE.csv", key="out")
    return path


def write_table(rows: Sequence[dict[str, Any]], path: str | Path) -> Path:
    """Write the rows as a Parquet or CSV table (by suffix; temporary file, then rename).

    Raises
    ------
    ConfigError
        If ``path`` is not a .parquet or .csv path.
    OutputError
        If a column holds values Parquet cannot store (pyarrow's error, wrapped), or the
        file system refuses the file.
    """
    import pandas as pd
    import pyarrow as pa

    from invopt.errors import OutputError
    from invopt.io import atomic_write

    path = check_table_path(path)
    frame = pd.DataFrame(list(rows))
    if path.suffix.lower() == ".csv":
        atomic_write(path, lambda tmp: frame.to_csv(tmp, index=False))
        return path
    try:
        atomic_write(path, lambda tmp: frame.to_parquet(tmp, index=False))
    except (pa.ArrowException, ValueError, TypeError) as exc:
        raise OutputError(f"{path}: cannot write the table as Parquet: {exc}; write it as "
                          "CSV instead (--out TABLE.csv)", path=str(path)) from exc
    return path


def run_sweep(points: Sequence[SweepPoint], executor: Any = None,
              progress: Callable[[int, int], None] | None = None) -> list[dict[str, Any]]:
    """Rows of all points, in point order (``executor``: :mod:`invopt.parallel`)."""
    from invopt.parallel import SequentialExecutor

    return (executor or SequentialExecutor()).map(run_point, list(points), progress=progress)


def summary_lines(rows: Sequence[dict[str, Any]], grid_keys: Sequence[str] = ()) -> list[str]:
    """A console table: each point's labels that vary, survival, errors and fit r2."""
    if not rows:
        return []
    label_keys = [k for k in ("gait", "vx", "vy", "yaw_rate", "terrain", "seed", *grid_keys)
                  if len({json.dumps(r.get(k), default=str) for r in rows}) > 1]

    def cell(value: Any) -> str:
        if isinstance(value, float):
            return "nan" if math.isnan(value) else f"{value:.4g}"
        return "-" if value is None else str(value)

    header = ["point", *label_keys, "survived", "vel_err_mean", "height_err_mean"]
    if any("fit.r2" in r for r in rows):
        header.append("fit.r2")
    header.append("error")

    def error(r: dict[str, Any]) -> str | None:  # the run's, else the fit's (shortened)
        text = r.get("error") or (r.get("fit.error") and f"fit: {r['fit.error']}")
        return text if not text or len(text) <= 60 else text[:57] + "..."

    table = [header] + [[cell(error(r) if k == "error" else r.get(k)) for k in header]
                        for r in rows]
    width = [max(len(line[i]) for line in table) for i in range(len(header))]
    return ["  ".join(c.ljust(w) for c, w in zip(line, width, strict=True)).rstrip()
            for line in table]
