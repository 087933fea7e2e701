"""The ``invopt`` command line: thin glue over ``invopt``, ``controllers`` and ``reports``.

Nothing heavy is imported at start-up (``invopt --help`` must answer in well
under a second): each command imports what it needs when it runs. Errors the
user can cause (:class:`invopt.errors.InvoptError`) are printed as one message
with exit status 2, never as a traceback.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

__all__ = ["build_parser", "main"]

ROBOT_HELP = "robot: go2 (default), go1, a1"
TERRAIN_HELP = ("terrain: flat, slope, stairs, rough, gaps, mix, a preset (stairs8, stairs12, "
                "stairs15, slope20, rough5, gaps10), or NAME:key=value, ... (e.g. "
                "'stairs:rise=0.1, steps=4'); presets are drawn from --seed")
Runner = Callable[[argparse.Namespace], int]


class _Parser(argparse.ArgumentParser):
    """An argument parser whose subcommands refuse unknown arguments themselves, with
    their own usage and the nearest valid option ("did you mean --controller?"), instead
    of the top-level usage."""

    def parse_known_args(self, args=None, namespace=None):
        leaf = not any(isinstance(a, argparse._SubParsersAction) for a in self._actions)
        if leaf:  # before argparse's own checks (a missing --controller would mask the typo)
            unknown = [a for a in _flags(args or []) if not self._knows(a)]
            if unknown:
                self.error(_unrecognised(self, unknown))
        namespace, extras = super().parse_known_args(args, namespace)
        if extras and leaf:
            self.error(_unrecognised(self, extras))
        return namespace, extras

    def _knows(self, flag: str) -> bool:
        """An option of this parser, or an unambiguous abbreviation of one."""
        options = self._option_string_actions
        return flag in options or len([o for o in options if o.startswith(flag)]) == 1


def _flags(args: Sequence[str]) -> list[str]:
    """The long options in ``args`` (up to ``--``), without ``=value``."""
    out = []
    for a in args:
        if a == "--":
            break
        if a.startswith("--"):
            out.append(a.split("=", 1)[0])
    return out


def _unrecognised(parser: argparse.ArgumentParser, extras: list[str]) -> str:
    import difflib

    text = f"unrecognized arguments: {' '.join(extras)}"
    flags = [f for f in parser._option_string_actions if f.startswith("--")]
    for extra in extras:
        if extra.startswith("-"):
            near = difflib.get_close_matches(extra.split("=", 1)[0], flags, n=1, cutoff=0.6)
            if near:
                return f"{text}; did you mean {near[0]}?"
    return text


def _duration_arg(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number of seconds, found {text!r}")
    return value


def _seed_arg(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, found {text!r}")
    return value


def _add_simulate(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "simulate",
        help="run a controller in closed loop in MuJoCo and write its log",
        description="Run a controller in closed loop in MuJoCo (physics 1 kHz, controller at "
        "its own rate) and write every control tick to a Parquet log.",
    )
    p.add_argument("--controller", required=True,
                   help="controller name: position, impedance, mpc, leg-utility "
                   "(see `invopt config list`)")
    p.add_argument("--robot", default="go2", help=ROBOT_HELP)
    p.add_argument("--duration", type=_duration_arg, default=None,
                   help="seconds (default: the scenario's)")
    p.add_argument("--seed", type=_seed_arg, default=0, help="seed of all randomness (default 0)")
    p.add_argument(
        "--config", default=None, metavar="FILE.toml", help="controller config overrides"
    )
    p.add_argument("--gait", default=None, help="gait name for locomotion controllers")
    p.add_argument("--vx", type=float, default=None, help="forward velocity command, m/s")
    p.add_argument("--vy", type=float, default=None, help="lateral velocity command, m/s")
    p.add_argument("--yaw-rate", type=float, default=None, help="yaw-rate command, rad/s")
    p.add_argument("--terrain", default=None, metavar="SPEC", help=TERRAIN_HELP)
    p.add_argument("--out", required=True, metavar="LOG.parquet", help="where to write the log")
    p.set_defaults(run=_run_simulate)


def _run_simulate(args: argparse.Namespace) -> int:
    from controllers.experiments.scenario import simulate_command
    from invopt.outputs import check_file

    check_file(args.out, inputs=[args.config])
    result = simulate_command(
        controller=args.controller,
        robot=args.robot,
        duration=args.duration,
        seed=args.seed,
        config_path=args.config,
        gait=args.gait,
        vx=args.vx,
        vy=args.vy,
        yaw_rate=args.yaw_rate,
        terrain=args.terrain,
    )
    path = result.log.write(args.out)
    print(result.summary())
    print(f"log written to {path.resolve()}")
    return 0


def _add_config(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("config", help="show controllers' default configurations as TOML")
    csub = p.add_subparsers(dest="config_command", required=True, metavar="{show,list}")
    show = csub.add_parser("show", help="print a controller's default config as commented TOML")
    show.add_argument("name", help="controller name")
    show.add_argument("--robot", default="go2", help=ROBOT_HELP)
    show.set_defaults(run=_run_config_show)
    lst = csub.add_parser("list", help="list the controller names")
    lst.set_defaults(run=_run_config_list)


def _run_config_show(args: argparse.Namespace) -> int:
    from controllers.experiments.config_doc import commented_toml
    from controllers.experiments.registry import default_config, get_entry

    summary = get_entry(args.name).summary
    config = default_config(args.name, robot=args.robot)
    print(commented_toml(config, f"invopt config show {args.name} --robot {args.robot}: the "
                                 f"default config of {args.name} ({summary}). Every key is "
                                 "optional in a --config file."), end="")
    return 0


def _run_config_list(args: argparse.Namespace) -> int:
    from controllers.experiments.registry import CONTROLLERS

    for name, entry in CONTROLLERS.items():
        print(f"{name:12s} {entry.summary}")
    return 0


def _add_import(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "import",
        help="convert a foreign log (CSV, Parquet, ROS bag, MCAP, LCM, HDF5) to an invopt log",
        description="Read a log recorded elsewhere and write it as an invopt Parquet log. The "
        "format is detected from the content; a TOML mapping file says which column, topic or "
        "dataset is which field (see datasets/README.md, 'Importing other formats').",
    )
    p.add_argument("path", metavar="PATH", help="the file (or ROS 2 bag folder) to import")
    p.add_argument(
        "--format",
        default="auto",
        choices=("auto", "csv", "parquet", "rosbag", "lcm", "hdf5"),
        help="source format (default: detect from the content)",
    )
    p.add_argument("--mapping", default=None, metavar="MAP.toml", help="column/topic mapping")
    p.add_argument("--robot", default=None, help="robot the joints map to: go2, go1, a1")
    p.add_argument("--out", required=True, metavar="LOG.parquet", help="where to write the log")
    p.set_defaults(run=_run_import)


def _run_import(args: argparse.Namespace) -> int:
    from invopt.importers import import_to_parquet
    from invopt.outputs import check_file

    path = check_file(args.out, inputs=[args.path, args.mapping])
    rows, meta = import_to_parquet(args.path, args.out, format=args.format,
                                   mapping=args.mapping, robot=args.robot)
    print(f"{rows} ticks of {meta.robot} ({meta.controller}) imported from {args.path} "
          f"({meta.source_format})")
    print(f"log written to {path}")
    return 0


def _tau_arg(text: str) -> str | float:
    if text == "auto":
        return text
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not value > 0:
        raise argparse.ArgumentTypeError(
            f"expected 'auto' or a positive number of seconds, found {text!r}"
        )
    return value


def _add_fit(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "fit",
        help="fit the reward weights, horizon and Q function a controller optimises",
        description="Inverse LQR on a log (streamed): policy regression, weight SDP, output-error "
        "refinement; writes weights, identifiability intervals, tau and r2 to FIT.json.",
    )
    p.add_argument("log", metavar="LOG.parquet", help="log written by invopt (simulate or import)")
    p.add_argument("--model", choices=("srb", "joint", "linear", "mpc"), default="srb",
                   help="reduced model: single rigid body (default), joint space, linear "
                   "(any linear system given by --system), or mpc (the MPC's own weights)")
    p.add_argument("--system", default=None, metavar="SYSTEM.toml",
                   help="--model linear: A, B (optional T), state and input names and units, "
                   "as TOML or .npz (see datasets/README.md)")
    p.add_argument("--structure", choices=("diagonal", "block", "full"), default="diagonal",
                   help="reward structure (default diagonal)")
    p.add_argument("--tau", type=_tau_arg, default="auto", metavar="auto|SECONDS",
                   help="discount time constant: auto (estimated, default) or seconds")
    p.add_argument("--out", required=True, metavar="FIT.json", help="where to write the fit")
    p.set_defaults(run=_run_fit)


def _run_fit(args: argparse.Namespace) -> int:
    from invopt.inverse.report import fit_log
    from invopt.outputs import check_file

    check_file(args.out, inputs=[args.log])
    if args.model == "mpc":
        return _run_fit_mpc(args)
    pin_model = system = None
    if args.system is not None and args.model != "linear":
        from invopt.errors import ConfigError

        raise ConfigError("--system describes a linear system: use it with --model linear",
                          key="system")
    if args.model == "joint":
        from controllers.robots import load_robot
        from invopt.log import read_meta

        pin_model = load_robot(read_meta(args.log).robot).pin_model
    if args.model == "linear":
        from invopt.linear_system import SystemModel

        if args.system is None:
            from invopt.errors import ConfigError

            raise ConfigError("--model linear needs --system SYSTEM.toml (or .npz) with A, B "
                              "and the state and input names; see datasets/README.md",
                              key="system")
        system = SystemModel.read(args.system)
    report = fit_log(args.log, args.out, model=args.model, structure=args.structure,
                     tau=args.tau, pin_model=pin_model, system=system)
    _print_fit(report, args.out)
    return 0


def _print_fit(report: dict, out: str) -> None:
    """The fit as ``invopt report`` of the written file shows it (the same renderer of the
    same JSON content), then the output path."""
    import json

    from invopt.io import dumps
    from reports.console import render_console
    from reports.load import from_fit

    print(render_console(from_fit(json.loads(dumps(report)))), end="")
    print(f"fit written to {out}")


def _run_fit_mpc(args: argparse.Namespace) -> int:
    from invopt.inverse.kkt_log import has_plans
    from invopt.inverse.report import write_fit
    from invopt.log import Log

    if args.structure != "diagonal" or args.tau != "auto":
        from invopt.errors import ConfigError

        raise ConfigError(
            "--model mpc fits the MPC's diagonal state_weights and force_weight over its own "
            "finite horizon: drop --structure and --tau"
        )
    log = Log.read(args.log)
    if has_plans(log):
        from invopt.inverse.kkt import InverseKKT

        report = InverseKKT().fit(log).summary()
        report["method"] = "inverse KKT: " + report["method"]
        head = (f"inverse KKT on {report['n_solves']} MPC solves ({report['source']}): "
                f"median KKT residual {report['kkt_residual_median']:.3g}, "
                f"r2 {report['r2']:.4f}")
    else:
        from controllers.mpc.replay import StackReplay
        from invopt.inverse.mpc import InverseMPC

        report = InverseMPC(replay=StackReplay).fit(log).summary()
        report["method"] = "inverse MPC: " + report["method"]
        head = (f"inverse MPC (the log has no plans: first-step output error, inputs "
                f"{report['source']}) on {report['n_solves']} solves, horizon "
                f"{report['horizon']} x {report['dt'] * 1e3:.4g} ms")
    report["provenance"]["file"] = Path(args.log).name
    write_fit(report, args.out)
    verdict = report.get("verdict") or (
        f"{'explained' if report['explained'] else 'not explained'} by the MPC class")
    print(f"{head}: {verdict}")
    _print_fit(report, args.out)
    return 0


def _add_score(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "score",
        help="score a controller (or a log): what it optimises and how well",
        description="Simulate a controller's standard scenario (or read a log), evaluate it "
        "under pushes, noise and terrains, fit the reward it optimises, run the Q-gradient "
        "controller of the fitted Q function, and write DIR/report.html, DIR/recording.rrd "
        "and DIR/scorecard.json.",
    )
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--controller", help="controller name (see `invopt config list`)")
    src.add_argument("--log", metavar="LOG.parquet", help="score this log instead")
    p.add_argument("--robot", default="go2", help=ROBOT_HELP)
    p.add_argument("--duration", type=_duration_arg, default=None,
                   help="seconds (default: the scenario's)")
    p.add_argument("--seed", type=_seed_arg, default=0, help="seed of all randomness (default 0)")
    p.add_argument("--config", default=None, metavar="FILE.toml",
                   help="controller config overrides")
    p.add_argument("--gait", default=None, help="gait name for locomotion controllers")
    p.add_argument("--vx", type=float, default=None, help="forward velocity command, m/s")
    p.add_argument("--vy", type=float, default=None, help="lateral velocity command, m/s")
    p.add_argument("--yaw-rate", type=float, default=None, help="yaw-rate command, rad/s")
    p.add_argument("--terrain", default=None, metavar="SPEC", help=TERRAIN_HELP)
    p.add_argument("--trials", choices=("standard", "short", "none"), default="standard",
                   help="evaluation size: standard (8 pushes, 2 noise levels, 4 terrains, 4 s "
                   "trials), short (2 pushes, 1 noise level, flat and slope, 2.5 s), none")
    p.add_argument("--workers", type=int, default=None,
                   help="processes for the evaluation trials, run beside the fits (default: "
                   "one per spare core, at most 4; 1: in this process, before the fits)")
    p.add_argument("--dask", default=None, metavar="ADDRESS",
                   help="run the evaluation trials on the Dask scheduler at ADDRESS")
    p.add_argument("--no-plans", action="store_true",
                   help="hide the MPC's logged plans: the MPC class is then fitted from the "
                   "closed-loop data alone (as for a robot's log) instead of by inverse KKT")
    p.add_argument("--no-protocol", action="store_true",
                   help="skip the identification protocol (command steps and pushes) of a "
                   "locomotion controller: fit on the standard scenario alone")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.set_defaults(run=_run_score)


def _run_score(args: argparse.Namespace) -> int:
    from controllers.experiments.scoring import score_controller, score_log, settings_for
    from reports.console import render_console

    settings = settings_for(args.trials, args.workers, args.dask, plans=not args.no_plans,
                            protocol=not args.no_protocol)
    if args.log is not None:
        given = [f for f in ("duration", "config", "gait", "vx", "vy", "yaw_rate", "terrain")
                 if getattr(args, f) is not None]
        if given:
            from invopt.errors import ConfigError

            raise ConfigError(f"--log scores the log as it is, found simulate options "
                              f"{', '.join('--' + g.replace('_', '-') for g in given)}; drop "
                              "them, or use --controller", key=given[0])
        result = score_log(args.log, args.out, settings)
    else:
        result = score_controller(
            args.controller, args.out, robot=args.robot, duration=args.duration,
            seed=args.seed, config_path=args.config, gait=args.gait, vx=args.vx, vy=args.vy,
            yaw_rate=args.yaw_rate, terrain=args.terrain, settings=settings)
    print(render_console(result.data), end="")
    for path in result.paths.values():
        print(f"written {path}")
    return 0


def _add_sweep(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sweep",
        help="run a controller over a grid of commands, terrains, seeds and config values",
        description="Run a controller's standard scenario at every point of a grid (the "
        "Cartesian product of the lists given) and write one table row per point: "
        "survival, tracking errors, speed and, with --fit, the fitted weights. Runs in this "
        "process by default, on a local process pool with --workers N, or on a Dask cluster "
        "with --dask ADDRESS.",
    )
    p.add_argument("--controller", required=True, help="controller name (see `invopt config list`)")
    p.add_argument("--robot", default="go2", help=ROBOT_HELP)
    p.add_argument("--gait", default=None, metavar="G1,G2", help="gait names")
    p.add_argument("--vx", default=None, metavar="V1,V2", help="forward velocities, m/s")
    p.add_argument("--vy", default=None, metavar="V1,V2", help="lateral velocities, m/s")
    p.add_argument("--yaw-rate", default=None, metavar="W1,W2", help="yaw rates, rad/s")
    p.add_argument("--terrain", default=None, metavar="T1,T2", help="terrain names or presets "
                   "(comma-separated; see `invopt simulate --help`)")
    p.add_argument("--seed", default="0", metavar="S1,S2", help="seeds (default 0)")
    p.add_argument("--duration", type=_duration_arg, default=None,
                   help="seconds (default: the scenario's)")
    p.add_argument("--config", default=None, metavar="FILE.toml", help="config overrides")
    p.add_argument("--grid", action="append", default=[], metavar="'KEY=[v1, v2]'",
                   help="a config key and a TOML array of its values (repeatable)")
    p.add_argument("--fit", choices=("none", "srb", "mpc"), default="none",
                   help="fit each log: srb (reward class) or mpc (inverse KKT)")
    p.add_argument("--workers", type=int, default=1, help="local processes (default 1)")
    p.add_argument("--dask", default=None, metavar="ADDRESS",
                   help="run on the Dask scheduler at ADDRESS (tcp://host:port)")
    p.add_argument("--max-points", type=int, default=None, metavar="N",
                   help="allow a grid of more than 10000 points (up to N)")
    p.add_argument("--logs", default=None, metavar="DIR", help="also write each point's log")
    p.add_argument("--out", required=True, metavar="TABLE.parquet", help=".parquet or .csv")
    p.set_defaults(run=_run_sweep)


def _run_sweep(args: argparse.Namespace) -> int:
    from controllers.experiments import sweep
    from controllers.sim.terrain_spec import split_specs
    from invopt.outputs import check_file, check_folder
    from invopt.parallel import make_executor

    sweep.check_table_path(args.out)
    check_file(args.out, inputs=[args.config])
    if args.logs is not None:
        check_folder(args.logs, flag="--logs", owned=None)
    executor = make_executor(args.workers, args.dask)
    grid = sweep.parse_grid(args.grid)
    points = sweep.sweep_points(
        args.controller, args.robot, gaits=sweep.parse_values(args.gait, str, "--gait"),
        vx=sweep.parse_values(args.vx, float, "--vx"),
        vy=sweep.parse_values(args.vy, float, "--vy"),
        yaw_rate=sweep.parse_values(args.yaw_rate, float, "--yaw-rate"),
        terrains=[None] if args.terrain is None else split_specs(args.terrain),
        seeds=sweep.parse_values(args.seed, int, "--seed"), duration=args.duration,
        config_path=args.config, grid=grid, fit=args.fit, logs=args.logs,
        max_points=args.max_points, progress=lambda text: print(text, file=sys.stderr,
                                                                flush=True))
    print(f"sweep: {len(points)} points on {type(executor).__name__}", file=sys.stderr)
    rows = sweep.run_sweep(points, executor, progress=lambda done, total: print(
        f"[{done}/{total}] points done", file=sys.stderr, flush=True))
    path = sweep.write_table(rows, args.out)
    print("\n".join(sweep.summary_lines(rows, list(grid))))
    print(f"table written to {path}")
    return 0


def _add_tune(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "tune",
        help="find the config that works best on given terrains (Bayesian optimisation)",
        description="Optimise config keys (of `invopt config show NAME`) for survival, then "
        "tracking, cost of transport and peak torque on the given terrains and seeds (Optuna, "
        "resumable from its journal file), then compare the best config with the base one on "
        "held-out seeds. Writes DIR/best.toml, DIR/trials.parquet, DIR/summary.json and "
        "DIR/tune.html.",
    )
    p.add_argument("--controller", required=True, help="locomotion controller: mpc, leg-utility")
    p.add_argument("--robot", default="go2", help=ROBOT_HELP)
    p.add_argument("--terrain", required=True, metavar="T1,T2", help="terrain names or presets")
    p.add_argument("--vx", default="0.5", metavar="V1,V2", help="forward speeds, m/s (0.5)")
    p.add_argument("--param", action="append", default=[], metavar="KEY=RANGE",
                   help="a key and its range: LOW:HIGH, log:LOW:HIGH, A|B, xLOW:HIGH (factors "
                   "of an array key); repeatable (default: the controller's space)")
    p.add_argument("--objective", default=None, metavar="'survival=10, tracking=1, ...'",
                   help="weights of survival, tracking, cot and torque")
    p.add_argument("--budget", type=int, default=60, help="trials (default 60)")
    p.add_argument("--timeout", type=float, default=None, help="stop after SECONDS")
    p.add_argument("--seeds", type=int, default=3, help="seeds per terrain in each trial (3)")
    p.add_argument("--holdout", type=int, default=10, help="held-out seeds at the end (10)")
    p.add_argument("--sampler", default="tpe", help="tpe (default), cmaes or random")
    p.add_argument("--seed", type=int, default=0, help="sampler seed (default 0)")
    p.add_argument("--config", default=None, metavar="FILE.toml", help="base config overrides")
    p.add_argument("--storage", default=None, metavar="STUDY.journal",
                   help="Optuna journal file; run again to resume (default DIR/study.journal)")
    p.add_argument("--study", default="invopt-tune", help="study name in the storage")
    p.add_argument("--workers", type=int, default=1, help="local processes (default 1)")
    p.add_argument("--dask", default=None, metavar="ADDRESS", help="run on a Dask scheduler")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.set_defaults(run=_run_tune)


def _run_tune(args: argparse.Namespace) -> int:
    from controllers.experiments import sweep, tune
    from controllers.sim.terrain_spec import split_specs
    from invopt.parallel import make_executor

    out = tune.check_out_dir(args.out)
    executor = make_executor(args.workers, args.dask)
    plan = tune.plan_tune(
        args.controller, split_specs(args.terrain), robot=args.robot,
        vx=sweep.parse_values(args.vx, float, "--vx"), params=args.param,
        objective=args.objective, config_path=args.config, seeds=args.seeds,
        holdout=args.holdout, budget=args.budget, timeout=args.timeout, sampler=args.sampler,
        seed=args.seed, study=args.study)
    storage = args.storage or out / "study.journal"
    print(f"tune: {len(plan.params)} keys, budget {plan.budget} trials, storage {storage}",
          file=sys.stderr)
    summary = tune.run_tune(plan, storage, executor,
                            progress=lambda text: print(text, file=sys.stderr, flush=True))
    for name, path in tune.write_outputs(summary, out).items():
        print(f"{name:8s} written to {path}")
    b, h = summary["best"], summary["holdout"]
    print(f"best trial {b['trial']} of {summary['trials']}: objective {b['objective']:.4g}")
    for name in ("best", "base"):
        if name in h:
            r = h[name]
            print(f"  held-out {name}: survived and crossed {r['survival']:.0%} of {r['runs']}, "
                  f"tracking {r['tracking']:.4g} m/s, cost of transport {r['cot']:.4g}")
    return 0


def _add_report(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "report",
        help="show the verdict of a score folder or a FIT.json (and write its HTML)",
        description="Print the verdict table of an `invopt score` folder (its scorecard.json) "
        "or of a FIT.json of `invopt fit`; with --out, also write DIR/report.html (without "
        "time series: those need the log, use `invopt score --log`).",
    )
    p.add_argument("path", metavar="DIR_or_FIT", help="score folder, scorecard.json or FIT.json")
    p.add_argument("--out", default=None, metavar="DIR", help="write DIR/report.html too")
    p.set_defaults(run=_run_report)


def _run_report(args: argparse.Namespace) -> int:
    from pathlib import Path

    from invopt.outputs import check_file, check_folder
    from reports.console import render_console
    from reports.load import report_from_file

    if args.out is not None:
        check_folder(args.out, owned=None)
        given = Path(args.path)
        check_file(Path(args.out) / "report.html",
                   inputs=[given, given / "scorecard.json", given / "report.html"])
    data = report_from_file(args.path)
    print(render_console(data), end="")
    if args.out is not None:
        from reports.html import write_html

        Path(args.out).mkdir(parents=True, exist_ok=True)
        print(f"written {write_html(Path(args.out) / 'report.html', data)}")
    return 0


COMMANDS: tuple[Callable[[argparse._SubParsersAction], None], ...] = (
    _add_simulate,
    _add_config,
    _add_import,
    _add_fit,
    _add_score,
    _add_sweep,
    _add_tune,
    _add_report,
)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``invopt`` command."""
    from invopt import __version__

    parser = _Parser(
        prog="invopt",
        description="What is this legged-robot controller optimising, and how well? "
        "Simulate Cheetah-style controllers, fit the reward and Q function they optimise, "
        "and score them.",
    )
    parser.add_argument("--version", action="version", version=f"invopt {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in COMMANDS:
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``invopt`` console command; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    from invopt.errors import InvoptError

    try:
        return int(args.run(args) or 0)
    except InvoptError as exc:
        print(f"invopt {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into `head` and the like
        sys.stderr.close()
        return 0
    except OSError as exc:  # the system's (a file that vanished, a full disk): one line
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"invopt {args.command}: error: {where}{exc.strerror or exc} [Errno {exc.errno}]",
              file=sys.stderr)
        return 1
    except MemoryError:
        print(f"invopt {args.command}: error: out of memory; give a shorter run or a smaller "
              "input", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"invopt {args.command}: interrupted; no output was written", file=sys.stderr)
        return 130


def console() -> int:
    """The ``invopt`` console script: :func:`main`, then ``gc.freeze()`` so that the
    interpreter's exit does not walk every object a fit created (cvxpy's expression
    trees): 0.1-0.15 s of a 2 s ``invopt fit``."""
    import gc

    status = main()
    gc.freeze()
    return status


if __name__ == "__main__":
    sys.exit(console())
