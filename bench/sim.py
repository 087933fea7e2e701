"""Closed-loop real-time factor of the stand controllers against raw MuJoCo stepping.

For each repeat, in the same process and on the same MuJoCo model
(:class:`controllers.sim.Simulator` of the Go2, physics 1 kHz, control 500 Hz):

* ``raw``: ``mj_step(model, data, 2)`` 5000 times with the motors loaded once
  (the physics floor of the harness, no Python per tick beyond the call);
* ``position`` / ``impedance``: the 10 s crouch-to-stand scenario of
  ``invopt simulate`` through the harness (state conversion, MuJoCo's logged
  kinematics, contact measurement, the controller, logging).

Prints and writes ``bench/results/sim.json``: median real-time factors, the ratio
closed-loop / raw, and the median controller step time (``sim.compute_time``).

Run: ``OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/sim.py [--repeats 5] [--duration 10]``
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import mujoco
import numpy as np

from controllers.experiments.registry import make_controller
from controllers.robots import load_robot
from controllers.sim import SimConfig, Simulator
from invopt.io import atomic_write

RESULT = Path(__file__).parent / "results" / "sim.json"
CONTROLLERS = ("position", "impedance")


def raw_rtf(sim: Simulator, duration: float, control_hz: float = 500.0) -> float:
    """Real-time factor of bare ``mj_step`` on the harness's model, motors holding the crouch."""
    sim.reset()
    robot, model, data = sim.robot, sim.model, sim.data
    kp, kd = 140.0, 2.0
    model.actuator_biasprm[:, 1], model.actuator_biasprm[:, 2] = -kp, -kd
    data.ctrl[:] = kp * robot.crouch_q
    nstep = round(sim.config.physics_hz / control_hz)
    ticks = round(duration * control_hz)
    start = time.perf_counter()
    for _ in range(ticks):
        mujoco.mj_step(model, data, nstep)
    return duration / (time.perf_counter() - start)


def main(argv: list[str] | None = None) -> dict:
    """Run the benchmark; return (and write) the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--robot", default="go2")
    args = parser.parse_args(argv)
    robot = load_robot(args.robot)
    sim = Simulator(robot, SimConfig(duration=args.duration))
    samples: dict[str, list[float]] = {"raw": [], **{c: [] for c in CONTROLLERS}}
    step_time: dict[str, list[float]] = {c: [] for c in CONTROLLERS}
    fell = {c: False for c in CONTROLLERS}
    for _ in range(args.repeats):
        samples["raw"].append(raw_rtf(sim, args.duration))
        for name in CONTROLLERS:
            result = sim.run(make_controller(name, robot))
            samples[name].append(result.real_time_factor)
            step_time[name].append(float(np.median(result.log.frame["sim.compute_time"])))
            fell[name] |= result.fell
    raw = statistics.median(samples["raw"])
    out = {
        "robot": args.robot,
        "duration_s": args.duration,
        "repeats": args.repeats,
        "physics_hz": sim.config.physics_hz,
        "control_hz": 500.0,
        "raw_mujoco_rtf_median": raw,
        "machine": {"python": platform.python_version(), "mujoco": mujoco.__version__,
                    "cpus": os.cpu_count()},
    }
    for name in CONTROLLERS:
        med = statistics.median(samples[name])
        out[name] = {
            "rtf_median": med,
            "rtf_samples": samples[name],
            "ratio_to_raw": med / raw,
            "controller_step_median_s": statistics.median(step_time[name]),
            "fell": fell[name],
        }
    out["raw_rtf_samples"] = samples["raw"]
    text = json.dumps(out, indent=2)
    atomic_write(RESULT, lambda tmp: Path(tmp).write_text(text + "\n"))
    print(f"raw MuJoCo stepping: real-time factor {raw:.1f} (median of {args.repeats})")
    for name in CONTROLLERS:
        r = out[name]
        print(f"{name:10s} closed loop: real-time factor {r['rtf_median']:.1f}, "
              f"{100 * r['ratio_to_raw']:.1f} % of raw, controller step "
              f"{1e6 * r['controller_step_median_s']:.0f} us (median)")
    print(f"written to {RESULT}")
    return out


if __name__ == "__main__":
    main()
