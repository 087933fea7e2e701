"""``invopt score`` end to end: wall time per controller, and the Q-gradient acceptance figures.

1. **Wall time.** For each controller (default mpc, leg-utility, impedance, position; mpc
   also with ``--vx 1.0``), ``invopt score --controller NAME --out TMP`` with the standard
   evaluation (8 pushes, 2 noise levels, 4 terrains, 4 s trials) as a subprocess, and as
   the baseline in the same run ``invopt simulate`` of the same scenario: wall times,
   the ratio score / simulate, the per-step timings of ``scorecard.json`` and whether it
   is under the 2-minute target.
2. **Q-gradient vs MPC** (issue 5 acceptance). The MPC trots 10 s at 1 m/s; the log is
   fitted (``InverseLQR(model="srb")``); the Q-gradient controller of the fitted Q
   function and, as an oracle, of the CARE of the MPC's own weights
   (:func:`controllers.qgradient.care_q_function`) trot 10 s at 0.5 and 1.0 m/s beside
   the MPC (same scenario and seed): survival, mean velocity error from t = 1 s, and
   the ratio to the MPC's (target <= 1.5), with the fit's r2 (target >= 0.8) and tau.

3. **Cold and warm kernel cache** (issue 14). ``invopt score --controller mpc`` twice in
   the same run, first with an empty Numba cache (a fresh ``XDG_CACHE_HOME``: every
   kernel compiles, as on a machine's first run after ``pip install``), then with the
   cache it filled (every later run), and warm with ``--workers 1`` (the evaluation
   trials in the same process, before the fits, instead of on a pool beside them: the
   baseline of the default's parallelism), three times in alternation: medians of the wall
   time, of the CPU time of the process (what the load of a shared machine does not
   inflate) and of the first simulation, and the CPU-time difference (what compiling
   costs); target: cold <= 15 s.

Prints and writes ``bench/results/score.json``. Single runs (the simulations are
deterministic; wall times vary with the machine's load, recorded beside them).

Run: ``OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/score.py [--controllers mpc,position]
[--parts wall,qgradient,cold_warm]`` (a subset of parts updates only those keys of the
result file).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from controllers.experiments.scoring_report import write_json

RESULT = Path(__file__).parent / "results" / "score.json"
INVOPT = [sys.executable, "-c", "import sys; from cli import main; sys.exit(main())"]
TARGET_S = 120.0


COLD_TARGET_S = 15.0


def _timed(args: list[str], env: dict | None = None) -> tuple[float, int, str]:
    """Wall time, exit status and stderr tail of ``invopt ARGS`` (``env``: the whole
    environment of the process, default this one's)."""
    start = time.perf_counter()
    done = subprocess.run(INVOPT + args, capture_output=True, text=True, env=env)
    return time.perf_counter() - start, done.returncode, done.stderr[-2000:]


def _cpu_timed(args: list[str], env: dict) -> tuple[float, float, int, str]:
    """:func:`_timed` plus the CPU time (user + system) of the process: on a shared
    machine the CPU time is the figure its load does not inflate."""
    import resource

    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    wall, rc, err = _timed(args, env)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, rc, err


def _cold_warm(tmp: Path, repeats: int = 3) -> dict:
    """``invopt score --controller mpc`` with an empty kernel cache, then with the cache it
    filled, ``repeats`` times in alternation (medians: single runs vary with the load)."""
    import statistics

    import matplotlib

    runs: dict[str, list[dict]] = {"cold": [], "warm": [], "warm_sequential": []}
    for i in range(repeats):
        env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
        env.update(XDG_CACHE_HOME=str(tmp / f"cache{i}"),  # fresh: no compiled kernel in it
                   MPLCONFIGDIR=matplotlib.get_cachedir())
        for label in ("cold", "warm", "warm_sequential"):
            folder = tmp / f"score_{label}{i}"
            extra = ["--workers", "1"] if label == "warm_sequential" else []
            wall, cpu, rc, err = _cpu_timed(["score", "--controller", "mpc", *extra, "--out",
                                             str(folder)], env)
            row = {"wall_s": wall, "cpu_s": cpu, "exit_status": rc,
                   "load_average": os.getloadavg()[0]}
            if rc == 0:
                row["timings_s"] = json.loads((folder / "scorecard.json").read_text())[
                    "timings_s"]
            else:
                row["stderr_tail"] = err
            runs[label].append(row)
            first = row.get("timings_s", {}).get("simulate", 0.0)
            print(f"score --controller mpc, {label} kernel cache: wall {wall:5.1f} s, CPU "
                  f"{cpu:5.1f} s, first simulation {first:.1f} s (load "
                  f"{row['load_average']:.1f})")
    out: dict = {"runs": runs, "repeats": repeats, "cold_target_s": COLD_TARGET_S}
    for label in ("cold", "warm", "warm_sequential"):
        for key in ("wall_s", "cpu_s"):
            out[f"{label}_{key}_median"] = statistics.median(r[key] for r in runs[label])
        out[f"{label}_first_simulation_s_median"] = statistics.median(
            r["timings_s"]["simulate"] for r in runs[label] if "timings_s" in r)
    out["compile_cpu_s"] = out["cold_cpu_s_median"] - out["warm_cpu_s_median"]
    out["cold_under_target"] = out["cold_wall_s_median"] <= COLD_TARGET_S
    out["warm_wall_ratio_to_sequential"] = (out["warm_wall_s_median"]
                                            / out["warm_sequential_wall_s_median"])
    print(f"medians: cold wall {out['cold_wall_s_median']:.1f} s, CPU "
          f"{out['cold_cpu_s_median']:.1f} s; warm wall {out['warm_wall_s_median']:.1f} s, CPU "
          f"{out['warm_cpu_s_median']:.1f} s; warm with --workers 1 (the evaluation in "
          f"this process, before the fits) wall {out['warm_sequential_wall_s_median']:.1f} s, "
          f"CPU {out['warm_sequential_cpu_s_median']:.1f} s; "
          f"compiling costs {out['compile_cpu_s']:.1f} s of CPU (target: cold <= "
          f"{COLD_TARGET_S:g} s)")
    return out


def _wall_times(controllers: list[str], tmp: Path) -> dict:
    cases = [(name, []) for name in controllers]
    if "mpc" in controllers:
        cases.append(("mpc", ["--vx", "1.0"]))
    out = {}
    for name, extra in cases:
        key = " ".join([name, *extra])
        sim_s, sim_rc, _ = _timed(["simulate", "--controller", name, *extra,
                                   "--out", str(tmp / f"{name}.parquet")])
        folder = tmp / key.replace(" ", "_")
        score_s, rc, err = _timed(["score", "--controller", name, *extra, "--out", str(folder)])
        row = {"command": f"invopt score --controller {key} --out DIR", "wall_s": score_s,
               "exit_status": rc, "simulate_wall_s": sim_s, "simulate_exit_status": sim_rc,
               "ratio_score_to_simulate": score_s / sim_s, "under_target": score_s < TARGET_S,
               "files": sorted(p.name for p in folder.glob("*")) if folder.exists() else []}
        if rc == 0:
            card = json.loads((folder / "scorecard.json").read_text())
            row.update(timings_s=card["timings_s"], r2=card["r2"], tau=card["tau"],
                       model=card["model"], fit_error=card.get("fit_error"))
        else:
            row["stderr_tail"] = err
        print(f"{key:22s} score {score_s:6.1f} s  simulate {sim_s:5.1f} s  exit {rc}  "
              f"r2 {row.get('r2')}")
        out[key] = row
    return out


def _run(robot, config, controller, sim) -> dict:
    from controllers.experiments.evaluation import trial_metrics
    from controllers.sim import Simulator

    start = time.perf_counter()
    result = Simulator(robot, sim).run(controller)
    wall = time.perf_counter() - start
    m = trial_metrics(result.log, robot, config, None, 1.0)
    return {"fell": result.fell, "fall": result.log.meta.fall, "vel_err_mean": m[0],
            "height_err_mean": m[2], "wall_s": wall, "log": result.log}


def _qgradient() -> dict:
    from controllers.experiments.registry import get_entry
    from controllers.qgradient import QFunction, QGradientController, care_q_function
    from controllers.robots import load_robot
    from controllers.sim import SimConfig
    from invopt.inverse.estimator import InverseLQR

    robot, entry = load_robot("go2"), get_entry("mpc")
    sim = SimConfig(duration=10.0, initial="stand")
    base = entry.default_config(robot)
    trot = entry.apply_command(base, vx=1.0)
    mpc_log = _run(robot, trot, entry.make(robot, trot), sim)["log"]
    start = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        est = InverseLQR(model="srb").fit(mpc_log)
    fit = {"r2": est.r2_, "tau": est.tau_, "residual": est.residual_,
           "explained": est.explained_, "wall_s": time.perf_counter() - start,
           "weights": est.weights_, "warnings": sorted({str(w.message)[:120] for w in caught})}
    print(f"fit of the 10 s MPC trot at 1 m/s: r2 {est.r2_:.4f}  tau {est.tau_:.4g} s")
    try:
        fitted = QFunction.from_estimator(est)
    except Exception as exc:  # a non-finite fit: recorded, not hidden
        fitted, fit["q_function_error"] = None, str(exc)
    speeds = {}
    for vx in (0.5, 1.0):
        config = entry.apply_command(base, vx=vx)
        mpc = _run(robot, config, entry.make(robot, config), sim)
        row = {"mpc": {k: v for k, v in mpc.items() if k != "log"}}
        for label, qf in (("qgradient_fitted", fitted),
                          ("qgradient_care_oracle", care_q_function(robot, config.mpc))):
            if qf is None:
                row[label] = {"not_run": fit["q_function_error"]}
                continue
            q = _run(robot, config, QGradientController(robot, config, qf), sim)
            q.pop("log")
            q["ratio_to_mpc"] = q["vel_err_mean"] / mpc["vel_err_mean"]
            q["accepted"] = bool(not q["fell"] and q["ratio_to_mpc"] <= 1.5)
            row[label] = q
            print(f"vx {vx:.1f}: {label:22s} fell {q['fell']!s:5s}  vel err "
                  f"{q['vel_err_mean']:.4f} m/s  x{q['ratio_to_mpc']:.2f} of the MPC's "
                  f"{mpc['vel_err_mean']:.4f}")
        speeds[f"{vx:.1f}"] = row
    return {"scenario": "go2, trot, 10 s from standing, seed 0; errors from t = 1 s",
            "fit": fit, "speeds": speeds}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controllers", default="mpc,leg-utility,impedance,position")
    parser.add_argument("--parts", default="wall,qgradient,cold_warm")
    args = parser.parse_args()
    controllers = [c for c in args.controllers.split(",") if c]
    parts = set(args.parts.split(","))
    result = json.loads(RESULT.read_text()) if RESULT.exists() and parts != {
        "wall", "qgradient", "cold_warm"} else {}
    with tempfile.TemporaryDirectory() as tmp:
        if "cold_warm" in parts:
            result["cold_warm"] = _cold_warm(Path(tmp))
        if "wall" in parts:
            result["score"] = _wall_times(controllers, Path(tmp))
    if "qgradient" in parts:
        result["qgradient_vs_mpc"] = _qgradient()
    result.update({
        "command": "OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/score.py",
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                    "load_average": os.getloadavg()[0]},
        "target_s": TARGET_S,
    })
    write_json(RESULT, result)
    print(f"written {RESULT}")


if __name__ == "__main__":
    main()
