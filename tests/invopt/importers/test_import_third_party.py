"""Every import format reads a file that a third-party writer made, not this project's
exporters, so that a convention error made the same way on both sides shows.

Each file holds the reference trot (:func:`synthetic_trot`, 50 ticks), converted to the
source's conventions here, independently of invopt (SciPy's rotations for body frames,
NumPy for units), and written by:

* CSV: Python's ``csv`` module; Parquet: ``pyarrow.parquet`` (foreign column names, ms,
  degrees, x-y-z-w quaternion, body-frame velocities; the committed ``trot_csv.toml``);
* ROS 2 MCAP: the ``mcap`` library's ROS 2 writer (``mcap-ros2-support``: its own CDR
  encoder), from the ROS 2 message definitions written out below;
* LCM: the ``lcm`` package, its ``lcm-gen`` generating the Python encoders of the shipped
  Cheetah-Software types and its ``EventLog`` writing the ``lcm-logger`` file;
* HDF5: a Minari dataset written by ``minari`` (``create_dataset_from_buffers``).

(ROS 1 and ROS 2 sqlite3 bags are written by ``rosbags``, a third party, in
``datasets/make_samples.py``.)
"""

from __future__ import annotations

import csv
import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from invopt.importers import import_log
from invopt.testing.trot import synthetic_trot

FIELDS = ("t", "base_pos", "base_quat", "base_lin_vel", "base_ang_vel", "q", "dq", "tau",
          "foot_pos", "contact", "grf")  # fmt: skip
SRC_JOINTS = [f"{leg}_{i}" for leg in ("FR", "FL", "RR", "RL") for i in range(3)]
LEGS = ("FR", "FL", "RR", "RL")  # the source's foot labels, in the Log's foot order


@pytest.fixture(scope="module")
def ref():
    return synthetic_trot(n=50)


def _xyzw(log) -> np.ndarray:
    return log.field("base_quat")[:, [1, 2, 3, 0]]


def _body(log, v: np.ndarray) -> np.ndarray:
    """World vectors in the base frame, :math:`R^T v` (SciPy's rotation of the quaternion)."""
    return Rotation.from_quat(_xyzw(log)).inv().apply(v)


def _assert_matches(log, ref, float32: bool = False):
    tol = {"rtol": 1e-5, "atol": 1e-5} if float32 else {"rtol": 0, "atol": 1e-9}
    assert log.meta.joint_names == ref.meta.joint_names
    for field in FIELDS:
        np.testing.assert_allclose(log.field(field), ref.field(field), **tol, err_msg=field)


# -- CSV and Parquet -----------------------------------------------------------------
def _foreign_table(ref) -> dict[str, np.ndarray]:
    """The columns of ``datasets/samples/trot_csv.toml``'s foreign layout."""
    cols: dict[str, np.ndarray] = {"time_ms": ref.t * 1e3}
    for a, v in zip("xyz", ref.field("base_pos").T, strict=True):
        cols[f"pos_{a}"] = v
    for a, v in zip("xyzw", _xyzw(ref).T, strict=True):
        cols[f"quat_{a}"] = v
    for name, field in (("vel_body", "base_lin_vel"), ("gyro", "base_ang_vel")):
        for a, v in zip("xyz", _body(ref, ref.field(field)).T, strict=True):
            cols[f"{name}_{a}"] = v
    for suffix, field, scale in (("pos_deg", "q", 180.0 / np.pi), ("vel", "dq", 1.0),
                                 ("torque", "tau", 1.0)):  # fmt: skip
        for j, v in zip(SRC_JOINTS, ref.field(field).T, strict=True):
            cols[f"{j}_{suffix}"] = v * scale
    for i, f in enumerate(ref.meta.feet):
        for a in range(3):
            cols[f"foot_pos.{f}.{'xyz'[a]}"] = ref.field("foot_pos")[:, i, a]
    for i, leg in enumerate(LEGS):
        cols[f"contact_{leg}"] = ref.field("contact")[:, i].astype(int)
        for a in range(3):
            cols[f"force_{leg}_{'xyz'[a]}"] = ref.field("grf")[:, i, a]
    return cols


def test_csv_written_by_the_csv_module(tmp_path, samples, ref):
    cols = _foreign_table(ref)
    path = tmp_path / "foreign.csv"
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(cols)
        writer.writerows(zip(*(v.tolist() for v in cols.values()), strict=True))
    _assert_matches(import_log(path, mapping=samples / "trot_csv.toml", robot="go2"), ref)


def test_parquet_written_by_pyarrow(tmp_path, samples, ref):
    import pyarrow as pa
    import pyarrow.parquet as pq

    cols = _foreign_table(ref)
    cols.update({k: v.astype(bool) for k, v in cols.items() if k.startswith("contact_")})
    path = tmp_path / "foreign.parquet"
    pq.write_table(pa.table(cols), path)
    _assert_matches(import_log(path, mapping=samples / "trot_csv.toml", robot="go2"), ref)


# -- ROS 2 MCAP ----------------------------------------------------------------------
SEP = "=" * 80 + "\nMSG: "
HEADER = "std_msgs/Header header\n"
DEPS = {
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec\n",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Quaternion": "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n",
    "geometry_msgs/Pose": "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
    "geometry_msgs/PoseWithCovariance": "geometry_msgs/Pose pose\nfloat64[36] covariance\n",
    "geometry_msgs/Twist": "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n",
    "geometry_msgs/TwistWithCovariance": "geometry_msgs/Twist twist\nfloat64[36] covariance\n",
    "geometry_msgs/Wrench": "geometry_msgs/Vector3 force\ngeometry_msgs/Vector3 torque\n",
}
MSGS = {  # ROS 2 Humble interface definitions: (own fields, dependencies)
    "sensor_msgs/msg/JointState": (
        HEADER + "string[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n",
        ("std_msgs/Header", "builtin_interfaces/Time")),
    "nav_msgs/msg/Odometry": (
        HEADER + "string child_frame_id\ngeometry_msgs/PoseWithCovariance pose\n"
        "geometry_msgs/TwistWithCovariance twist\n",
        ("std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/PoseWithCovariance",
         "geometry_msgs/Pose", "geometry_msgs/Point", "geometry_msgs/Quaternion",
         "geometry_msgs/TwistWithCovariance", "geometry_msgs/Twist", "geometry_msgs/Vector3")),
    "geometry_msgs/msg/WrenchStamped": (
        HEADER + "geometry_msgs/Wrench wrench\n",
        ("std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/Wrench",
         "geometry_msgs/Vector3")),
    "std_msgs/msg/Bool": ("bool data\n", ()),
}  # fmt: skip
T0_NS = 1_700_000_000_123_456_789


def _msgdef(name: str) -> str:
    own, deps = MSGS[name]
    return own + "".join(f"{SEP}{d}\n{DEPS[d]}" for d in deps)


def _vec(v) -> dict:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def test_ros2_mcap_written_by_the_mcap_library(tmp_path, samples, ref):
    from mcap_ros2.writer import Writer

    path = tmp_path / "foreign.mcap"
    quat, v_b, w_b = _xyzw(ref), _body(ref, ref.field("base_lin_vel")), _body(
        ref, ref.field("base_ang_vel"))
    with path.open("wb") as fh:
        writer = Writer(fh)
        schemas = {name: writer.register_msgdef(name, _msgdef(name)) for name in MSGS}
        for k in range(len(ref)):
            ns = T0_NS + round(float(ref.t[k]) * 1e9)
            header = {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9}, "frame_id": "odom"}

            def put(topic, kind, msg, ns=ns):
                writer.write_message(topic, schemas[kind], msg, log_time=ns, publish_time=ns)

            put("/joint_states", "sensor_msgs/msg/JointState", {
                "header": header, "name": list(ref.meta.joint_names),
                "position": ref.field("q")[k].tolist(), "velocity": ref.field("dq")[k].tolist(),
                "effort": ref.field("tau")[k].tolist()})
            put("/odom", "nav_msgs/msg/Odometry", {
                "header": header, "child_frame_id": "base",
                "pose": {"pose": {"position": _vec(ref.field("base_pos")[k]),
                                  "orientation": dict(zip("xyzw", quat[k].tolist(), strict=True))},
                         "covariance": [0.0] * 36},
                "twist": {"twist": {"linear": _vec(v_b[k]), "angular": _vec(w_b[k])},
                          "covariance": [0.0] * 36}})
            for i, leg in enumerate(LEGS):
                put(f"/{leg}_foot/wrench", "geometry_msgs/msg/WrenchStamped", {
                    "header": header, "wrench": {"force": _vec(ref.field("grf")[k, i]),
                                                 "torque": _vec(np.zeros(3))}})
                put(f"/{leg}_foot/contact", "std_msgs/msg/Bool",
                    {"data": bool(ref.field("contact")[k, i])})
        writer.finish()
    log = import_log(path, mapping=samples / "trot_ros.toml", robot="go2")
    _assert_matches(log, ref)
    assert log.meta.extra["import"]["t0_ns"] == T0_NS  # the absolute start, kept


# -- LCM -----------------------------------------------------------------------------
def _lcm_types(tmp_path: Path) -> dict:
    """Python encoders that ``lcm-gen`` generates from the shipped type definitions."""
    from importlib.resources import files

    exe = Path(sys.executable).with_name("lcm-gen")
    folder = files("invopt.importers") / "msgs" / "lcm"
    names = ("leg_control_data_lcmt", "state_estimator_lcmt", "wbc_test_data_t")
    out = tmp_path / "lcmgen"
    subprocess.run([str(exe), "-p", "--ppath", str(out),
                    *(str(folder / f"{n}.lcm") for n in names)], check=True)  # fmt: skip
    types = {}
    for n in names:
        spec = importlib.util.spec_from_file_location(n, out / f"{n}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        types[n] = getattr(module, n)
    return types


def test_lcm_log_written_by_the_lcm_package(tmp_path, ref):
    import lcm

    types = _lcm_types(tmp_path)
    path = tmp_path / "cheetah.lcmlog"
    log = lcm.EventLog(str(path), "w", overwrite=True)
    t0_us = 1_700_000_000_000_000
    for k in range(len(ref)):
        utime = t0_us + round(float(ref.t[k]) * 1e6)
        leg = types["leg_control_data_lcmt"]()  # FR, FL, HR, HL x (ab/ad, hip, knee)
        leg.q, leg.qd, leg.tau_est = (ref.field(f)[k].tolist() for f in ("q", "dq", "tau"))
        se = types["state_estimator_lcmt"]()
        se.p, se.vWorld = ref.field("base_pos")[k].tolist(), ref.field("base_lin_vel")[k].tolist()
        se.omegaWorld = ref.field("base_ang_vel")[k].tolist()
        se.quat = ref.field("base_quat")[k].tolist()  # w, x, y, z
        wbc = types["wbc_test_data_t"]()
        wbc.contact_est = ref.field("contact")[k].astype(int).tolist()
        wbc.Fr_des = ref.field("grf")[k].reshape(-1).tolist()
        wbc.foot_pos = ref.field("foot_pos")[k].reshape(-1).tolist()  # world
        for channel, msg in (("leg_control_data", leg), ("state_estimator", se),
                             ("wbc_lcm_data", wbc)):  # fmt: skip
            log.write_event(utime, channel, msg.encode())
    log.close()
    got = import_log(path, robot="go2")
    _assert_matches(got, ref, float32=True)
    assert got.meta.extra["import"]["t0_us"] == t0_us


# -- HDF5: Minari --------------------------------------------------------------------
def test_minari_dataset_written_by_minari(tmp_path, monkeypatch, ref):
    """Minari's observation is the default layout of the importer (base_pos, base_quat
    w-x-y-z, base_lin_vel, base_ang_vel, q, dq, foot_pos, contact, grf), N + 1 rows; the
    actions are the torques; ``infos/time`` the time."""
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    import warnings

    import minari
    from gymnasium import spaces
    from minari.data_collector.episode_buffer import EpisodeBuffer

    n = len(ref)
    obs = np.hstack([ref.field(f).reshape(n, -1).astype(float) for f in (
        "base_pos", "base_quat", "base_lin_vel", "base_ang_vel", "q", "dq", "foot_pos",
        "contact", "grf")])  # fmt: skip
    obs = np.vstack([obs, obs[-1:]])  # the observation after the last action
    t = np.append(ref.t, ref.t[-1] + 0.002)
    episode = EpisodeBuffer(observations=obs, actions=ref.field("tau"), rewards=np.zeros(n),
                            terminations=np.zeros(n, bool), truncations=np.zeros(n, bool),
                            infos={"time": t})  # fmt: skip
    with warnings.catch_warnings():  # minari asks for a description and an environment
        warnings.simplefilter("ignore", UserWarning)
        dataset = minari.create_dataset_from_buffers(
            "invopt/trot-v0", [episode], observation_space=spaces.Box(-np.inf, np.inf, (65,)),
            action_space=spaces.Box(-np.inf, np.inf, (12,)), algorithm_name="synthetic trot",
            author="invopt tests", author_email="tests@invalid", code_permalink="none",
            data_format="hdf5")
    assert dataset.total_episodes == 1 and dataset.total_steps == n
    files = list((tmp_path / "minari").rglob("*.hdf5"))
    assert len(files) == 1
    _assert_matches(import_log(files[0], robot="go2"), ref)
