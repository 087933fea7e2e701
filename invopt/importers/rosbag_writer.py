"""Export a Log as a ROS 1 bag or a ROS 2 bag (MCAP or sqlite3), with ``rosbags``' writers.

Topics written (names from :class:`~invopt.importers.mapping.RosTopics`, the
wrench topics defaulting to :data:`DEFAULT_WRENCH`): ``sensor_msgs/JointState``
(or, with ``low_state=True``, ``unitree_go/msg/LowState`` in float32),
``nav_msgs/Odometry`` (twist in the body frame, :math:`v_b = R^T v_w`, as REP 105
states), one ``geometry_msgs/WrenchStamped`` per foot holding ``grf``, one
``std_msgs/Bool`` per foot holding ``contact`` (:data:`DEFAULT_CONTACT`), one
``std_msgs/String`` on ``/invopt/meta`` with the embedded metadata (JSON) and, when
the log has the MPC reference columns ``ctrl.mpc.ref.0.<roll..vz>``, a
``nav_msgs/Odometry`` of that reference (world-frame pose and twist) on
``topics.reference`` (default :data:`DEFAULT_REFERENCE`). Stamps are
``t0_ns + round(t * 1e9)`` in the header and as the receive time.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path
from typing import Literal

import numpy as np

from invopt.errors import ImportFormatError
from invopt.importers.assemble import embedded_meta
from invopt.importers.mapping import RosTopics
from invopt.importers.robots import URDF_LEGS
from invopt.importers.rosbag import META_TOPIC, MSGTYPES, typestore
from invopt.log import Log
from invopt.models import MPC_STATE_NAMES, REF_PREFIX
from invopt.rotations import quat_from_rpy, quat_to_rot

__all__ = ["DEFAULT_CONTACT", "DEFAULT_REFERENCE", "DEFAULT_WRENCH", "STORAGES", "write_rosbag"]

STORAGES = ("mcap", "sqlite3", "ros1")
DEFAULT_WRENCH = tuple(f"/{leg}_foot/wrench" for leg in URDF_LEGS)
DEFAULT_CONTACT = tuple(f"/{leg}_foot/contact" for leg in URDF_LEGS)
DEFAULT_REFERENCE = "/reference"


def write_rosbag(
    log: Log,
    path: str | Path,
    storage: Literal["mcap", "sqlite3", "ros1"] = "mcap",
    topics: RosTopics | None = None,
    low_state: bool = False,
    t0_ns: int = 0,
    imu: bool = False,
) -> Path:
    """Write ``log`` as a bag at ``path`` (a folder for ROS 2, a file for ROS 1), atomically.

    Parameters
    ----------
    log : Log
        The log.
    path : path
        Output folder (ROS 2) or ``.bag`` file (ROS 1); replaced if it exists.
    storage : {"mcap", "sqlite3", "ros1"}
        Bag kind.
    topics : RosTopics, optional
        Topic names (``wrench`` empty: :data:`DEFAULT_WRENCH`; ``low_state`` default
        ``/lowstate``).
    low_state : bool
        Write ``unitree_go/msg/LowState`` instead of ``JointState`` (foot forces as
        int16 counts of ``topics.foot_force_scale`` newtons).
    t0_ns : int
        Stamp of ``t = 0``, ns.
    imu : bool
        Also write ``sensor_msgs/Imu`` (orientation, body angular velocity) on
        ``topics.imu`` (default ``/imu``).
    """
    if storage not in STORAGES:
        raise ImportFormatError(f"unknown bag storage {storage!r}; use one of {STORAGES}")
    path, topics = Path(path), topics or RosTopics()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", dir=path.parent))
    target = tmp / ("bag.bag" if storage == "ros1" else "bag")
    try:
        _write(log, target, storage, topics, (low_state, imu), t0_ns)
        if path.is_dir():
            shutil.rmtree(path)
        os.replace(target, path)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return path


def _write(log: Log, target: Path, storage: str, topics: RosTopics, kinds, t0: int) -> None:
    low, imu = kinds
    ros1 = storage == "ros1"
    store = typestore(ros1)
    if ros1:
        from rosbags.rosbag1 import Writer

        writer = Writer(target)
        serialize = store.serialize_ros1
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        writer = Writer(target, version=9, storage_plugin=plugin)
        serialize = store.serialize_cdr
    wrench = topics.wrench or DEFAULT_WRENCH
    stamps = t0 + np.round(log.t * 1e9).astype(np.int64)
    build = _Messages(log, store, ros1, topics.foot_force_scale)
    plan = [(topics.low_state or "/lowstate", MSGTYPES["low"], build.low_state) if low
            else (topics.joint_states, MSGTYPES["joints"], build.joint_state),
            (topics.odometry, MSGTYPES["odom"], build.odometry)]  # fmt: skip
    plan += [(w, MSGTYPES["wrench"], lambda i, s, f=f: build.wrench(i, s, f))
             for f, w in enumerate(wrench)]  # fmt: skip
    plan += [(c, MSGTYPES["contact"], lambda i, s, f=f: build.contact(i, f))
             for f, c in enumerate(topics.contact or DEFAULT_CONTACT)]  # fmt: skip
    if imu:
        plan.append((topics.imu or "/imu", MSGTYPES["imu"], build.imu))
    if build.ref is not None:
        plan.append((topics.reference or DEFAULT_REFERENCE, MSGTYPES["odom"], build.reference))
    with writer:
        conns = [(writer.add_connection(topic, mt, typestore=store), mt, make)
                 for topic, mt, make in plan]  # fmt: skip
        meta = writer.add_connection(META_TOPIC, "std_msgs/msg/String", typestore=store)
        text = store.types["std_msgs/msg/String"](data=embedded_meta(log))
        writer.write(meta, int(stamps[0]), serialize(text, "std_msgs/msg/String"))
        for i, stamp in enumerate(stamps):
            for conn, mt, make in conns:
                writer.write(conn, int(stamp), serialize(make(i, int(stamp)), mt))


class _Messages:
    """Builders of the messages of tick ``i`` (stamp ``ns``)."""

    def __init__(self, log: Log, store, ros1: bool, force_scale: float) -> None:
        self.log, self.t, self.ros1, self.scale = log, store.types, ros1, force_scale
        rot = quat_to_rot(log.field("base_quat"))
        self.v_b = np.einsum("nji,nj->ni", rot, log.field("base_lin_vel"))
        self.w_b = np.einsum("nji,nj->ni", rot, log.field("base_ang_vel"))
        self.f = {k: log.field(k) for k in ("q", "dq", "tau", "base_pos", "base_quat", "grf")}
        self.names = list(log.meta.joint_names)
        self.contacts = log.columns("contact")
        ref_cols = [REF_PREFIX + name for name in MPC_STATE_NAMES]
        has_ref = all(c in log.frame.columns for c in ref_cols)
        self.ref = log.frame[ref_cols].to_numpy(float) if has_ref else None
        self.ref_quat = None if self.ref is None else quat_from_rpy(self.ref[:, :3]).tolist()

    def header(self, ns: int, frame: str = ""):
        stamp = self.t["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
        kw = {"seq": 0} if self.ros1 else {}
        return self.t["std_msgs/msg/Header"](stamp=stamp, frame_id=frame, **kw)

    def vec(self, v, name: str = "Vector3"):
        return self.t[f"geometry_msgs/msg/{name}"](x=float(v[0]), y=float(v[1]), z=float(v[2]))

    def joint_state(self, i: int, ns: int):
        f = self.f
        return self.t[MSGTYPES["joints"]](
            header=self.header(ns), name=self.names,
            position=f["q"][i].copy(), velocity=f["dq"][i].copy(), effort=f["tau"][i].copy(),
        )  # fmt: skip

    def odometry(self, i: int, ns: int):
        t, w = self.t, self.f["base_quat"][i]
        quat = t["geometry_msgs/msg/Quaternion"](x=w[1], y=w[2], z=w[3], w=w[0])
        pose = t["geometry_msgs/msg/Pose"](position=self.vec(self.f["base_pos"][i], "Point"),
                                           orientation=quat)  # fmt: skip
        twist = t["geometry_msgs/msg/Twist"](linear=self.vec(self.v_b[i]),
                                             angular=self.vec(self.w_b[i]))  # fmt: skip
        return t[MSGTYPES["odom"]](
            header=self.header(ns, "odom"), child_frame_id="base",
            pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
            twist=t["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=np.zeros(36)),
        )

    def reference(self, i: int, ns: int):
        """The reference base state as world-frame Odometry (ZYX Euler angles to a
        quaternion; twist linear = (vx, vy, vz), angular = (wx, wy, wz))."""
        t, r, (w, x, y, z) = self.t, self.ref[i], self.ref_quat[i]
        quat = t["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w)
        pose = t["geometry_msgs/msg/Pose"](position=self.vec(r[3:6], "Point"), orientation=quat)
        twist = t["geometry_msgs/msg/Twist"](linear=self.vec(r[9:12]), angular=self.vec(r[6:9]))
        return t[MSGTYPES["odom"]](
            header=self.header(ns, "odom"), child_frame_id="",
            pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
            twist=t["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=np.zeros(36)),
        )

    def imu(self, i: int, ns: int):
        t, w = self.t, self.f["base_quat"][i]
        return t[MSGTYPES["imu"]](
            header=self.header(ns, "imu"),
            orientation=t["geometry_msgs/msg/Quaternion"](x=w[1], y=w[2], z=w[3], w=w[0]),
            orientation_covariance=np.zeros(9), angular_velocity=self.vec(self.w_b[i]),
            angular_velocity_covariance=np.zeros(9), linear_acceleration=self.vec(np.zeros(3)),
            linear_acceleration_covariance=np.zeros(9),
        )  # fmt: skip

    def contact(self, i: int, foot: int):
        return self.t[MSGTYPES["contact"]](data=bool(self.log.frame[self.contacts[foot]].iat[i]))

    def wrench(self, i: int, ns: int, foot: int):
        t = self.t
        w = t["geometry_msgs/msg/Wrench"](force=self.vec(self.f["grf"][i, foot]),
                                          torque=self.vec(np.zeros(3)))  # fmt: skip
        return t[MSGTYPES["wrench"]](header=self.header(ns, URDF_LEGS[foot] + "_foot"), wrench=w)

    def low_state(self, i: int, ns: int):
        t, f = self.t, self.f
        motor = t["unitree_go/msg/MotorState"]
        motors = [motor(mode=1, q=float(f["q"][i, k]), dq=float(f["dq"][i, k]), ddq=0.0,
                        tau_est=float(f["tau"][i, k]), q_raw=0.0, dq_raw=0.0, ddq_raw=0.0,
                        temperature=0, lost=0, reserve=np.zeros(2, np.uint32))
                  if k < 12 else _zero_motor(motor) for k in range(20)]  # fmt: skip
        imu = t["unitree_go/msg/IMUState"](
            quaternion=f["base_quat"][i].astype(np.float32),
            gyroscope=self.w_b[i].astype(np.float32),
            accelerometer=np.zeros(3, np.float32), rpy=np.zeros(3, np.float32), temperature=0,
        )  # fmt: skip
        bms = t["unitree_go/msg/BmsState"](
            version_high=0, version_low=0, status=0, soc=0, current=0, cycle=0,
            bq_ntc=np.zeros(2, np.int8), mcu_ntc=np.zeros(2, np.int8),
            cell_vol=np.zeros(15, np.uint16),
        )  # fmt: skip
        counts = np.clip(np.round(f["grf"][i, :, 2] / self.scale), -32768, 32767).astype(np.int16)
        u8, u16, u32 = (lambda n, d=d: np.zeros(n, d) for d in (np.uint8, np.uint16, np.uint32))
        return t[MSGTYPES["low"]](
            head=u8(2), level_flag=0, frame_reserve=0, sn=u32(2), version=u32(2), bandwidth=0,
            imu_state=imu, motor_state=motors, bms_state=bms, foot_force=counts,
            foot_force_est=counts.copy(), tick=i % 2**32, wireless_remote=u8(40), bit_flag=0,
            adc_reel=0.0, temperature_ntc1=0, temperature_ntc2=0, power_v=0.0, power_a=0.0,
            fan_frequency=u16(4), reserve=0, crc=0,
        )  # fmt: skip


def _zero_motor(motor):
    return motor(mode=0, q=0.0, dq=0.0, ddq=0.0, tau_est=0.0, q_raw=0.0, dq_raw=0.0, ddq_raw=0.0,
                 temperature=0, lost=0, reserve=np.zeros(2, np.uint32))  # fmt: skip
