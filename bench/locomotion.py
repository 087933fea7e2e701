"""Acceptance measurements of the locomotion stack (issue 3) on the Go2.

Runs every scenario of the acceptance list for 10 s (trot at 0.5 / 1.0 / 1.5
m/s, lateral 0.3 m/s, yaw 1 rad/s, every gait of the table at 0.5 m/s -- pronk
and stand in place --, leg-utility stepping at 0.5 m/s, a 50 N 0.1 s lateral
push during a 0.5 m/s trot) and prints and records, per scenario: fall, the
mean command-tracking error over the last 8 s (relative to the command), the
base-height error (mean over the last 8 s, and the largest), lift-offs, MPC
fallbacks and the real-time factor. Figures go to ``bench/results/locomotion.json``.

Usage: ``OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/locomotion.py [NAME ...]``
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).parent / "results" / "locomotion.json"

# name -> (controller, gait, vx, vy, yaw_rate, push)
SCENARIOS: dict[str, tuple[str, str, float, float, float, bool]] = {
    "trot_0.5": ("mpc", "trot", 0.5, 0.0, 0.0, False),
    "trot_1.0": ("mpc", "trot", 1.0, 0.0, 0.0, False),
    "trot_1.5": ("mpc", "trot", 1.5, 0.0, 0.0, False),
    "lateral_0.3": ("mpc", "trot", 0.0, 0.3, 0.0, False),
    "yaw_1.0": ("mpc", "trot", 0.0, 0.0, 1.0, False),
    "trot_running_0.5": ("mpc", "trot_running", 0.5, 0.0, 0.0, False),
    "bound_0.5": ("mpc", "bound", 0.5, 0.0, 0.0, False),
    "pronk_0.0": ("mpc", "pronk", 0.0, 0.0, 0.0, False),
    "pace_0.5": ("mpc", "pace", 0.5, 0.0, 0.0, False),
    "gallop_0.5": ("mpc", "gallop", 0.5, 0.0, 0.0, False),
    "walk_0.5": ("mpc", "walk", 0.5, 0.0, 0.0, False),
    "stand_0.0": ("mpc", "stand", 0.0, 0.0, 0.0, False),
    "leg_utility_0.5": ("leg-utility", "trot", 0.5, 0.0, 0.0, False),
    "push_trot_0.5": ("mpc", "trot", 0.5, 0.0, 0.0, True),
}
DURATION = 10.0
SETTLE = 2.0  # the errors are over the last 8 s


def heading_velocity(log) -> np.ndarray:
    """Base velocity in the heading (yaw) frame (vx, vy) and yaw rate, shape (N, 3)."""
    from invopt.rotations import heading_velocity as heading

    vh = heading(log.field("base_lin_vel"), log.field("base_quat"))
    return np.column_stack([vh, log.field("base_ang_vel")[:, 2]])


def measure(name: str, duration: float = DURATION, seed: int = 0) -> dict:
    """Run one scenario; return its figures."""
    from controllers.experiments.registry import default_config, get_entry, make_controller
    from controllers.robots import load_robot
    from controllers.sim import Push, SimConfig, run

    controller, gait, vx, vy, wz, push = SCENARIOS[name]
    robot = load_robot("go2")
    entry = get_entry(controller)
    config = entry.apply_command(default_config(controller, robot), gait=gait, vx=vx, vy=vy,
                                 yaw_rate=wz)
    pushes = (Push(t=5.0, duration=0.1, force_w=(0.0, 50.0, 0.0)),) if push else ()
    sim = SimConfig(duration=duration, seed=seed, initial="stand", pushes=pushes)
    ctrl = make_controller(controller, robot, config)
    result = run(ctrl, robot, sim)
    log = result.log
    tail = log.t >= SETTLE
    if not tail.any():  # fell before the settling time: score the whole run
        tail = np.ones(len(log), bool)
    hv = heading_velocity(log)[tail].mean(axis=0)
    cmd = np.array([vx, vy, wz])
    err = {}
    for i, key in enumerate(("vx", "vy", "yaw_rate")):
        e = abs(hv[i] - cmd[i])
        err[key] = {"command": cmd[i], "mean": float(hv[i]), "abs_error": float(e),
                    "rel_error": float(e / abs(cmd[i])) if cmd[i] != 0 else None}
    z = log.field("base_pos")[:, 2][tail]
    z_ref = float(ctrl.z_base_ref)
    frame = log.frame
    lift = [c for c in frame.columns if c.startswith("ctrl.lu.liftoff.")]
    out_push = None
    if push:
        vy = heading_velocity(log)[:, 1]
        after = log.t >= 5.0
        peak = int(np.argmax(np.abs(vy) * after))
        settled = np.flatnonzero((log.t > log.t[peak]) & (np.abs(vy) < 0.05))
        out_push = {"force_N": 50.0, "duration_s": 0.1, "t_s": 5.0,
                    "peak_lateral_velocity": float(vy[peak]), "t_peak_s": float(log.t[peak]),
                    "recovered_below_0.05_at_s": float(log.t[settled[0]]) if settled.size
                    else None,
                    "lateral_drift_m": float(log.field("base_pos")[-1, 1]
                                             - log.field("base_pos")[after][0, 1])}
    return {
        "push": out_push,
        "controller": controller, "gait": gait, "fell": bool(result.fell),
        "fall": dict(log.meta.fall) if log.meta.fall else None,
        "duration": float(log.t[-1] + 1 / log.meta.control_hz),
        "tracking": err,
        "base_height": {"reference": z_ref, "mean_error": float(z.mean() - z_ref),
                        "max_abs_error": float(np.abs(z - z_ref).max())},
        "liftoffs": int(frame[lift].to_numpy().sum()) if lift else None,
        "mpc_fallbacks": int(frame["ctrl.mpc.fallback_count"].iloc[-1]),
        "mpc_solve_time_median_s": float(np.median(frame["ctrl.mpc.solve_time"])),
        "real_time_factor": float(result.real_time_factor),
    }


def main(names: list[str]) -> dict:
    """Measure ``names`` (default: all), merge into the results file, print a table."""
    from invopt.io import atomic_write

    names = names or list(SCENARIOS)
    out = json.loads(RESULTS.read_text()) if RESULTS.exists() else {}
    out.setdefault("scenarios", {})
    for name in names:
        r = measure(name)
        out["scenarios"][name] = r
        t = r["tracking"]
        errs = ", ".join(f"{k} {v['mean']:+.3f}/{v['command']:+.2f}"
                         + (f" ({100 * v['rel_error']:.1f} %)" if v["rel_error"] is not None
                            else "") for k, v in t.items()
                         if v["command"] != 0 or k == "vx")
        print(f"{name:18s} fell={r['fell']!s:5s} {errs}; z err mean "
              f"{r['base_height']['mean_error']:+.4f} max {r['base_height']['max_abs_error']:.4f}"
              f" m; lift-offs {r['liftoffs']}; fallbacks {r['mpc_fallbacks']}; "
              f"RTF {r['real_time_factor']:.1f}", flush=True)
    out["command"] = "OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/locomotion.py"
    out["duration_s"] = DURATION
    text = json.dumps(out, indent=2, sort_keys=True, default=float)
    atomic_write(RESULTS, lambda tmp: Path(tmp).write_text(text))
    return out


if __name__ == "__main__":
    main(sys.argv[1:])
