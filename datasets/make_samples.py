"""Regenerate ``datasets/samples/``: one small file of each foreign format, with mappings.

Every sample holds the same synthetic trot (:func:`invopt.testing.trot.synthetic_trot`,
50 ticks at 500 Hz on the Go2) written by the real writers: pandas/pyarrow (CSV,
Parquet), ``rosbags`` (ROS 1 bag, ROS 2 MCAP and sqlite3 bags, Unitree LowState),
the LCM event-log layout, and ``h5py`` (Minari, D4RL, Isaac Lab). Run::

    .venv/bin/python datasets/make_samples.py [OUT_DIR]
"""

from __future__ import annotations

import sys
from pathlib import Path

from invopt.importers import export_log
from invopt.importers.mapping import load_mapping
from invopt.testing.trot import synthetic_trot

__all__ = ["SAMPLES", "make_samples"]

N_TICKS = 50
WRENCH = '["/FR_foot/wrench", "/FL_foot/wrench", "/RR_foot/wrench", "/RL_foot/wrench"]'
CONTACT = '["/FR_foot/contact", "/FL_foot/contact", "/RR_foot/contact", "/RL_foot/contact"]'
MAPPINGS = {
    "trot_csv.toml": """# A foreign CSV: own names, ms, degrees, x-y-z-w, body-frame velocity.
robot = "go2"
[joints]
names = ["FR_0", "FR_1", "FR_2", "FL_0", "FL_1", "FL_2",
         "RR_0", "RR_1", "RR_2", "RL_0", "RL_1", "RL_2"]
feet = ["FR", "FL", "RR", "RL"]
[joints.rename]
FR_0 = "FR_hip_joint"
FR_1 = "FR_thigh_joint"
FR_2 = "FR_calf_joint"
FL_0 = "FL_hip_joint"
FL_1 = "FL_thigh_joint"
FL_2 = "FL_calf_joint"
RR_0 = "RR_hip_joint"
RR_1 = "RR_thigh_joint"
RR_2 = "RR_calf_joint"
RL_0 = "RL_hip_joint"
RL_1 = "RL_thigh_joint"
RL_2 = "RL_calf_joint"
[fields.t]
columns = ["time_ms"]
unit = "ms"
[fields.base_pos]
template = "pos_{axis}"
[fields.base_quat]
columns = ["quat_x", "quat_y", "quat_z", "quat_w"]
order = "xyzw"
[fields.base_lin_vel]
template = "vel_body_{axis}"
frame = "body"
[fields.base_ang_vel]
template = "gyro_{axis}"
frame = "body"
[fields.q]
template = "{joint}_pos_deg"
unit = "deg"
[fields.dq]
template = "{joint}_vel"
[fields.tau]
template = "{joint}_torque"
[fields.grf]
template = "force_{foot}_{axis}"
[fields.contact]
template = "contact_{foot}"
""",
    "trot_ros.toml": f"""# ROS bags: JointState, Odometry, a WrenchStamped and a Bool per foot.
robot = "go2"
[ros]
joint_states = "/joint_states"
odometry = "/odom"
wrench = {WRENCH}
grf_is_command = true
contact = {CONTACT}
""",
    "trot_lowstate.toml": """# Unitree LowState (motors, IMU, foot forces), Odometry for the base.
robot = "go2"
[ros]
low_state = "/lowstate"
odometry = "/odom"
foot_force_scale = 1.0
""",
}
SAMPLES = {
    "trot.csv": ("csv", {"mapping": "trot_csv.toml"}),
    "trot.parquet": ("parquet", {}),
    "trot_ros1.bag": ("rosbag", {"storage": "ros1"}),
    "trot_ros2_mcap": ("rosbag", {"storage": "mcap"}),
    "trot_ros2_sqlite3": ("rosbag", {"storage": "sqlite3"}),
    "trot_lowstate_mcap": ("rosbag", {"storage": "mcap", "low_state": True}),
    "trot_cheetah.lcmlog": ("lcm", {}),
    "trot_minari.h5": ("hdf5", {"layout": "minari"}),
    "trot_d4rl.hdf5": ("hdf5", {"layout": "d4rl"}),
    "trot_isaaclab.hdf5": ("hdf5", {"layout": "isaaclab"}),
}


def make_samples(out: str | Path) -> list[Path]:
    """Write the mapping files and every sample into ``out``; return the sample paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for name, text in MAPPINGS.items():
        (out / name).write_text(text)
    log = synthetic_trot(n=N_TICKS)
    paths = []
    for name, (fmt, options) in SAMPLES.items():
        options = dict(options)
        if "mapping" in options:
            options["mapping"] = load_mapping(out / options["mapping"])
        paths.append(export_log(log, out / name, fmt, **options))
    return paths


if __name__ == "__main__":
    target = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).parent / "samples"
    for p in make_samples(target):
        print(p)
