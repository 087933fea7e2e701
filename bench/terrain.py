"""Terrains crossed blind and with perception: survival per seed, tracking, per-tick cost.

Every row runs one controller config on one terrain preset over seeds (each seed draws
the preset: the feature starts at another offset, so the feet meet the edges at another
phase; :mod:`controllers.sim.terrain_spec`), walking straight ahead at 0.5 m/s until
every foot is past the feature (:mod:`controllers.experiments.tune_eval`, the runs of ``invopt
tune``; the MPC's wall-clock fallback is off so that the machine's load does not change
the runs). A run counts when the robot survived *and* crossed. Configs:

* ``blind``: the controller's defaults (``invopt config show``);
* ``blind + contact detection``: ``bench/configs/contact.toml``;
* ``perception``: ``bench/configs/perception.toml`` (height scanner, elevation map,
  terrain-aware footholds, apex and ground plane, and the gait and swing it needs).

Each terrain's blind rows are in the same table as its perception rows, run in the same
process. The perception cost per tick is the difference of the mean controller time per
tick (``sim.compute_time``, the ray casts included) of the perception and blind runs on
the same terrains and seeds; the flat-ground figures against raw MuJoCo are
``bench/perception.py``'s, run here too.

Prints and writes ``bench/results/terrain.json``.

Run: ``OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/terrain.py [--seeds 10] [--workers 2]``
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import statistics
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

HERE = Path(__file__).parent
RESULT = HERE / "results" / "terrain.json"
CONFIGS = {"blind": None, "blind + contact detection": HERE / "configs" / "contact.toml",
           "perception": HERE / "configs" / "perception.toml"}
# (controller, terrain, configs, target of the perception row: survived and crossed of 10)
ROWS = [
    ("mpc", "stairs8", ("blind", "blind + contact detection", "perception"), None),
    ("mpc", "stairs12", ("blind", "blind + contact detection", "perception"), 10),
    ("mpc", "stairs15", ("blind", "blind + contact detection", "perception"), 8),
    ("mpc", "slope20", ("blind", "perception"), None),
    ("leg-utility", "slope20", ("blind", "perception"), 10),
    ("mpc", "rough5", ("blind", "perception"), None),
    ("mpc", "gaps10", ("blind", "perception"), None),
    ("mpc", "mix", ("blind", "perception"), None),
]
TARGET_BLIND_CD = ("stairs8", 10)  # blind with contact detection: 8 cm stairs, 10 of 10


def _config(controller: str, name: str):
    from controllers.experiments.registry import get_entry
    from controllers.robots import load_robot
    from invopt.config import load_toml

    entry = get_entry(controller)
    base = entry.default_config(load_robot("go2"))
    path = CONFIGS[name]
    return base if path is None else load_toml(path, entry.config_class, base=base)


def _perception_bench(repeats: int) -> dict:
    spec = importlib.util.spec_from_file_location("bench_perception", HERE / "perception.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.main(["--repeats", str(repeats)])


def _row(controller: str, terrain: str, name: str, runs: list[dict]) -> dict:
    ok = [r["survived"] and r["crossed"] for r in runs]
    finite = [r["tracking"] for r in runs if r["survived"] and r["tracking"] == r["tracking"]]
    return {"controller": controller, "terrain": terrain, "config": name,
            "config_file": None if CONFIGS[name] is None else f"bench/configs/"
            f"{CONFIGS[name].name}", "seeds": [r["seed"] for r in runs],
            "survived_and_crossed": int(sum(ok)), "of": len(runs),
            "survived": int(sum(r["survived"] for r in runs)),
            "fall_times_s": [r["fall_time"] for r in runs if r["fall_time"] is not None],
            "tracking_mean_m_s": statistics.mean(finite) if finite else None,
            "tick_mean_s": statistics.median(r["tick_s"] for r in runs),
            "rtf_median": statistics.median(r["rtf"] for r in runs),
            "errors": [r["error"] for r in runs if r["error"]]}


def main(argv: list[str] | None = None) -> dict:
    """Run the benchmark; return (and write) the figures."""
    from controllers.experiments.tune_eval import TuneJob, run_job
    from invopt.io import atomic_write
    from invopt.parallel import make_executor

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=3, help="of bench/perception.py")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    jobs, keys = [], []
    for controller, terrain, names, _ in ROWS:
        for name in names:
            config = _config(controller, name)
            for seed in range(args.seeds):
                jobs.append(TuneJob(controller, "go2", config, terrain, 0.5, seed))
                keys.append((controller, terrain, name))
    runs = make_executor(args.workers).map(run_job, jobs)
    rows = []
    for controller, terrain, names, target in ROWS:
        for name in names:
            rs = [r for r, k in zip(runs, keys, strict=True) if k == (controller, terrain, name)]
            row = _row(controller, terrain, name, rs)
            if name == "perception" and target is not None:
                row["target"] = f">= {target} of 10"
                row["met"] = row["survived_and_crossed"] >= target * args.seeds / 10
            if (terrain, name) == (TARGET_BLIND_CD[0], "blind + contact detection"):
                row["target"] = f">= {TARGET_BLIND_CD[1]} of 10"
                row["met"] = row["survived_and_crossed"] >= TARGET_BLIND_CD[1] * args.seeds / 10
            rows.append(row)
    cost = {}
    for terrain in ("stairs8", "stairs12", "stairs15"):
        blind = next(r for r in rows if (r["terrain"], r["config"]) == (terrain, "blind"))
        seen = next(r for r in rows if (r["terrain"], r["config"]) == (terrain, "perception"))
        cost[terrain] = {"blind_tick_s": blind["tick_mean_s"],
                         "perception_tick_s": seen["tick_mean_s"],
                         "difference_s": seen["tick_mean_s"] - blind["tick_mean_s"],
                         "ratio": seen["tick_mean_s"] / blind["tick_mean_s"]}
    out = {
        "command": "OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/terrain.py",
        "scenario": "go2, physics 1 kHz, control 500 Hz, 0.5 m/s straight ahead, each run "
                    "until every foot is past the feature; counted: survived and crossed",
        "configs": {k: None if v is None else f"bench/configs/{v.name}"
                    for k, v in CONFIGS.items()},
        "seeds": args.seeds, "rows": rows, "perception_cost_on_stairs": cost,
        "perception_flat": _perception_bench(args.repeats),
        "wall_s": time.perf_counter() - start, "load_average": os.getloadavg()[0],
    }
    text = json.dumps(out, indent=2, default=str)
    atomic_write(RESULT, lambda tmp: Path(tmp).write_text(text + "\n"))
    for r in rows:
        flag = "" if "met" not in r else f"  (target {r['target']}: " \
            f"{'met' if r['met'] else 'NOT met'})"
        track = r["tracking_mean_m_s"]
        print(f"{r['controller']:12s} {r['terrain']:9s} {r['config']:26s} "
              f"{r['survived_and_crossed']:2d} of {r['of']}  tracking "
              f"{'-' if track is None else f'{track:.3f}'} m/s  tick "
              f"{1e6 * r['tick_mean_s']:.0f} us{flag}")
    for terrain, c in cost.items():
        print(f"perception cost on {terrain}: {1e6 * c['difference_s']:.1f} us per tick "
              f"(x{c['ratio']:.2f} the blind tick)")
    print(f"written to {RESULT} ({out['wall_s']:.0f} s)")
    return out


if __name__ == "__main__":
    main()
