"""Cost of perception per control tick, against the blind tick and raw MuJoCo in the same run.

For each repeat, in one process, on the same Go2 MuJoCo model (physics 1 kHz, control
500 Hz), interleaved:

* ``raw``: bare ``mj_step(model, data, 2)`` per tick (``bench/sim.py``'s floor);
* ``blind``: the 10 s MPC trot at 1.0 m/s of ``bench/sim_mpc.py`` (perception off);
* ``perception``: the same trot with ``perception.enabled = true`` (scans at
  ``update_hz``, the elevation map, the logged height map and the terrain-aware footholds,
  swing apex and ground plane of :mod:`controllers.perception`).

The cost is the difference of the mean controller time per tick (``sim.compute_time``,
which includes the simulated sensor's ray casts) of the two trots, and their ratio; the
real-time factors are wall (simulated s per wall s) and CPU (per process CPU s, the
steadier on a shared machine). The scan alone (``HeightScanner.scan`` and the map's
fusion, on the stairs12 world from a standing pose) is timed separately: the best of 5
batches of 200.

A 1 s run of each config first compiles (or loads) the kernels: no repeat includes
compiling. Prints and writes ``bench/results/perception.json`` (medians over repeats; the
host's speed drifts by tens of per cent between windows, so the ratios to raw MuJoCo
stepping of the same repeat are the comparable figures).

Run: ``OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/perception.py [--repeats 3]``
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import os
import statistics
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

RESULT = Path(__file__).parent / "results" / "perception.json"


def _raw_rtf():
    spec = importlib.util.spec_from_file_location("bench_sim", Path(__file__).with_name("sim.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.raw_rtf


def scan_cost(robot, config) -> dict[str, float]:
    """Best-of-5 mean time of one scan and of its fusion into the map, s."""
    import mujoco

    from controllers.perception.terrain_map import TerrainMap
    from controllers.sim.terrain_spec import parse_terrain

    model = robot.mj_model(parse_terrain("stairs12"), False)
    data = mujoco.MjData(model)
    state = robot.standing_state()
    data.qpos[:], data.qvel[:] = robot.mujoco_qpos_qvel(state)
    mujoco.mj_forward(model, data)
    tm = TerrainMap(config, 500.0, robot.nominal_height)
    tm.attach(model, data, model.body(robot.spec.base_link).id)
    R, p = np.eye(3), state.base_pos

    def best(fn) -> float:
        times = []
        for _ in range(5):
            start = time.perf_counter()
            for _ in range(200):
                fn()
            times.append((time.perf_counter() - start) / 200)
        return min(times)

    tm.tick(0, p, R)
    return {"rays": tm.scanner.n, "scan_s": best(tm.scanner.scan),
            "fuse_s": best(lambda: tm.map.fuse(tm.scanner.points, R, p))}


def main(argv: list[str] | None = None) -> dict:
    """Run the benchmark; return (and write) the figures."""
    from controllers.experiments.registry import default_config, get_entry, make_controller
    from controllers.perception.config import PerceptionConfig
    from controllers.robots import load_robot
    from controllers.sim import SimConfig, Simulator
    from invopt.io import atomic_write

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--duration", type=float, default=10.0)
    args = parser.parse_args(argv)
    raw_rtf = _raw_rtf()
    robot = load_robot("go2")
    sim = Simulator(robot, SimConfig(duration=args.duration, initial="stand"))
    blind = get_entry("mpc").apply_command(default_config("mpc", robot), gait="trot", vx=1.0)
    seeing = dataclasses.replace(blind, perception=PerceptionConfig(enabled=True))
    runs = {"blind": blind, "perception": seeing}
    rtf: dict[str, list[float]] = {"raw": [], "blind": [], "perception": []}
    cpu: dict[str, list[float]] = {"blind": [], "perception": []}
    tick: dict[str, list[float]] = {"blind": [], "perception": []}
    fell = {"blind": False, "perception": False}
    warm = Simulator(robot, SimConfig(duration=1.0, initial="stand"))
    for config in runs.values():  # the kernels compiled (or loaded) before any timing
        warm.run(make_controller("mpc", robot, config))
    for _ in range(args.repeats):
        rtf["raw"].append(raw_rtf(sim, args.duration))
        for name, config in runs.items():
            controller = make_controller("mpc", robot, config)
            start = time.process_time()
            result = sim.run(controller)
            cpu[name].append(args.duration / (time.process_time() - start))
            rtf[name].append(result.real_time_factor)
            tick[name].append(float(np.mean(result.log.frame["sim.compute_time"])))
            fell[name] |= result.fell
    med = {k: statistics.median(v) for k, v in rtf.items()}
    cost = [p - b for p, b in zip(tick["perception"], tick["blind"], strict=True)]
    ratio = [p / b for p, b in zip(tick["perception"], tick["blind"], strict=True)]
    out = {
        "command": "OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/perception.py",
        "scenario": f"mpc trot 1.0 m/s on flat ground, {args.duration} s, go2, physics 1 kHz, "
                    "control 500 Hz; perception: the defaults of PerceptionConfig",
        "perception_config": dataclasses.asdict(seeing.perception),
        "repeats": args.repeats,
        "rtf_median": med,
        "rtf_samples": rtf,
        "cpu_rtf_median": {k: statistics.median(v) for k, v in cpu.items()},
        "controller_tick_mean_s": {k: statistics.median(v) for k, v in tick.items()},
        "perception_cost_per_tick_s": statistics.median(cost),
        "perception_cost_samples_s": cost,
        "tick_ratio_perception_to_blind": statistics.median(ratio),
        "rtf_ratio_to_raw_median": {
            k: statistics.median(v / r for v, r in zip(rtf[k], rtf["raw"], strict=True))
            for k in ("blind", "perception")},
        "target_cost_per_tick_s": 2e-4,
        "target_rtf": 20.0,
        "scan": scan_cost(robot, seeing.perception),
        "fell": fell,
        "load_average": os.getloadavg()[0],
        "cpus": os.cpu_count(),
    }
    text = json.dumps(out, indent=2)
    atomic_write(RESULT, lambda tmp: Path(tmp).write_text(text + "\n"))
    s = out["scan"]
    print(f"controller tick (mean): blind {1e6 * out['controller_tick_mean_s']['blind']:.0f} us, "
          f"perception {1e6 * out['controller_tick_mean_s']['perception']:.0f} us: cost "
          f"{1e6 * out['perception_cost_per_tick_s']:.1f} us per tick (target <= 200 us), "
          f"ratio {out['tick_ratio_perception_to_blind']:.3f}")
    print(f"RTF: raw MuJoCo {med['raw']:.1f}, blind trot {med['blind']:.1f}, perception "
          f"{med['perception']:.1f} (target >= 20); CPU RTF blind "
          f"{out['cpu_rtf_median']['blind']:.1f}, perception "
          f"{out['cpu_rtf_median']['perception']:.1f}; load {out['load_average']:.1f}")
    print(f"one scan of {s['rays']} rays {1e6 * s['scan_s']:.0f} us, fusion "
          f"{1e6 * s['fuse_s']:.1f} us")
    print(f"written to {RESULT}")
    return out


if __name__ == "__main__":
    main()
