"""Closed-loop real-time factor of the MPC trot, against raw MuJoCo stepping in the same run.

For each repeat, in one process, on the same Go2 MuJoCo model (physics 1 kHz, control
500 Hz):

* ``raw``: bare ``mj_step(model, data, 2)`` per tick (``bench/sim.py``'s floor);
* ``harness``: the harness with a trivial controller (a fixed joint-PD command), i.e.
  state conversion, the logged kinematics (MuJoCo's, from the split first physics step),
  contacts and logging without a controller;
* ``mpc``: the 10 s trot at 1.0 m/s of the ``mpc`` controller (gait, footholds, swing,
  one MPC solve every 13 ticks, leg control, ~500 logged values per tick).

A last MPC run times MuJoCo's own calls inside the closed loop (``mj_step1``,
``mj_subtreeVel``, ``mj_step2``, ``mj_step``): the physics' share of a tick, and the
real-time factor the loop could reach if the controller and the harness cost nothing
(the trotting robot's physics costs about twice the raw stepping of a standing one: its
data leave the caches between ticks).

Prints and writes ``bench/results/sim_mpc.json``: median real-time factors (wall, and
per process CPU second: the machine is shared, so the CPU figure is the steadier), the ratio
mpc / raw, the median controller step, the median MPC solve time, and the wall time per
control tick of the MPC run split into the controller (mean ``sim.compute_time``) and
the rest (physics, harness, logging).

Run: ``OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/sim_mpc.py [--repeats 3]``
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import statistics
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

RESULT = Path(__file__).parent / "results" / "sim_mpc.json"


def _raw_rtf():
    spec = importlib.util.spec_from_file_location("bench_sim", Path(__file__).with_name("sim.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.raw_rtf


class HoldController:
    """Constant joint-PD command at the nominal pose: the harness's cost without a controller."""

    name = "hold"
    control_hz = 500.0

    def __init__(self, robot) -> None:
        from controllers.base import JointCommand

        z = np.zeros(12)
        self.config = None
        self._cmd = JointCommand(z, robot.nominal_q.copy(), z, np.full(12, 40.0), np.ones(12))

    def reset(self, state) -> None:
        """Nothing to reset."""

    def step(self, state):
        """The same command every tick."""
        return self._cmd


def physics_in_loop(sim, controller) -> dict[str, float]:
    """Per control tick, the wall time of MuJoCo's calls in one closed-loop run, s."""
    import types

    import mujoco

    spent: dict[str, float] = {}

    def timed(name: str):
        fn = getattr(mujoco, name)

        def call(*args):
            start = time.perf_counter()
            fn(*args)
            spent[name] = spent.get(name, 0.0) + time.perf_counter() - start
        return call

    names = ("mj_step1", "mj_subtreeVel", "mj_step2", "mj_step")
    wrapped = types.SimpleNamespace(**{n: getattr(mujoco, n) for n in dir(mujoco)
                                       if n.startswith("mj")})
    for name in names:
        setattr(wrapped, name, timed(name))
    sim._mujoco = wrapped
    try:
        result = sim.run(controller)
    finally:
        sim._mujoco = mujoco
    n = len(result.log.frame)
    out = {name: spent.get(name, 0.0) / n for name in names}
    out["total"] = sum(out.values())
    out["tick"] = result.wall_time / n
    return out


def main(argv: list[str] | None = None) -> dict:
    """Run the benchmark; return (and write) the figures."""
    from controllers.experiments.registry import default_config, get_entry, make_controller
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
    cfg = get_entry("mpc").apply_command(default_config("mpc", robot), gait="trot", vx=1.0)
    samples: dict[str, list[float]] = {"raw": [], "harness": [], "mpc": []}
    cpu_rtf: dict[str, list[float]] = {"harness": [], "mpc": []}  # simulated s / process CPU s
    step, solve, fell, tick, ctrl_mean = [], [], False, [], []
    for _ in range(args.repeats):
        samples["raw"].append(raw_rtf(sim, args.duration))
        hold = HoldController(robot)
        hold.config = cfg  # any frozen dataclass: the harness logs it
        cpu = time.process_time()
        samples["harness"].append(sim.run(hold).real_time_factor)
        cpu_rtf["harness"].append(args.duration / (time.process_time() - cpu))
        controller = make_controller("mpc", robot, cfg)
        cpu = time.process_time()
        result = sim.run(controller)
        cpu_rtf["mpc"].append(args.duration / (time.process_time() - cpu))
        samples["mpc"].append(result.real_time_factor)
        frame = result.log.frame
        step.append(float(np.median(frame["sim.compute_time"])))
        ctrl_mean.append(float(np.mean(frame["sim.compute_time"])))
        tick.append(result.wall_time / len(frame))
        solve.append(float(np.median(frame.loc[frame["ctrl.mpc.new_solve"] > 0.5,
                                               "ctrl.mpc.solve_time"])))
        fell |= result.fell
    med = {k: statistics.median(v) for k, v in samples.items()}
    physics = physics_in_loop(sim, make_controller("mpc", robot, cfg))
    out = {
        "command": "OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/sim_mpc.py",
        "scenario": f"mpc trot 1.0 m/s, {args.duration} s, go2, physics 1 kHz, control 500 Hz",
        "repeats": args.repeats,
        "rtf_median": med,
        "rtf_samples": samples,
        "cpu_rtf_median": {k: statistics.median(v) for k, v in cpu_rtf.items()},
        "ratio_mpc_to_raw": med["mpc"] / med["raw"],
        "ratio_harness_to_raw": med["harness"] / med["raw"],
        "controller_step_median_s": statistics.median(step),
        "mpc_solve_median_s": statistics.median(solve),
        "mpc_tick_wall_median_s": statistics.median(tick),
        "mpc_tick_controller_mean_median_s": statistics.median(ctrl_mean),
        "physics_in_loop_per_tick_s": physics,
        "rtf_ceiling_from_physics": 1.0 / (float(cfg.control_hz) * physics["total"]),
        "fell": fell,
        "target_rtf": 20.0,
        "load_average": os.getloadavg()[0],
    }
    text = json.dumps(out, indent=2)
    atomic_write(RESULT, lambda tmp: Path(tmp).write_text(text + "\n"))
    pct = 100 * out["ratio_mpc_to_raw"]
    cpu_med = out["cpu_rtf_median"]
    print(f"CPU-time RTF: harness {cpu_med['harness']:.1f}, MPC trot {cpu_med['mpc']:.1f}")
    print(f"raw MuJoCo RTF {med['raw']:.1f}; harness + trivial controller RTF "
          f"{med['harness']:.1f}; MPC trot RTF {med['mpc']:.1f} ({pct:.1f} % of raw); "
          f"controller step {1e6 * out['controller_step_median_s']:.0f} us, MPC solve "
          f"{1e6 * out['mpc_solve_median_s']:.0f} us (medians); MPC tick "
          f"{1e6 * out['mpc_tick_wall_median_s']:.0f} us wall, of which controller "
          f"{1e6 * out['mpc_tick_controller_mean_median_s']:.0f} us (mean); "
          f"load {out['load_average']:.1f}")
    print(f"in the loop MuJoCo's calls take {1e6 * physics['total']:.0f} us of a "
          f"{1e6 * physics['tick']:.0f} us tick: RTF ceiling with a free controller "
          f"{out['rtf_ceiling_from_physics']:.1f}")
    return out


if __name__ == "__main__":
    main()
