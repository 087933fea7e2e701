"""ROS 1 bags and ROS 2 bags (sqlite3 and MCAP storage), read with ``rosbags`` (no ROS needed).

Topics (configurable in the mapping's ``[ros]`` section, :class:`RosTopics`):

=====================================  =========================================================
``sensor_msgs/JointState``             ``q``, ``dq``, ``tau`` (position, velocity, effort) by name
``nav_msgs/Odometry``                  ``base_pos``, ``base_quat`` (ROS order x-y-z-w), twist
                                       (REP 105: child/body frame, rotated to world)
``sensor_msgs/Imu`` (optional)         ``base_quat`` and body angular velocity, overriding odometry
``geometry_msgs/WrenchStamped`` x 4    force on the robot per foot, FR, FL, RR, RL, world frame:
                                       ``contact_force`` (measured) or ``grf`` (``grf_is_command``)
``std_msgs/Bool`` x 4 (optional)       ``contact`` per foot, FR, FL, RR, RL (receive times)
``unitree_go/msg/LowState``            motors 0-11 (FR, FL, RR, RL x hip, thigh, calf): ``q``,
                                       ``dq``, ``tau_est``; IMU quaternion (w-x-y-z) and gyroscope;
                                       ``foot_force`` x ``foot_force_scale``: vertical contact force
``nav_msgs/Odometry`` (optional,       the controller's reference base state, world frame pose
``reference``)                         and twist: ``ctrl.mpc.ref.0.<roll..vz>`` (ZYX Euler
                                       angles, yaw unwrapped over time)
=====================================  =========================================================

The time base is the stamps of ``time_base`` (default: the joint topic), header
stamps or, with ``stamp = "log"`` (and always for ``LowState``), the bag's
receive times; the other topics are aligned onto it (:mod:`invopt.importers.align`).
"""

from __future__ import annotations

import contextlib
import functools
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from invopt.errors import ImportFormatError
from invopt.importers.align import align, common_span
from invopt.importers.assemble import Raw, build_log
from invopt.importers.mapping import ImportMapping
from invopt.importers.robots import canonical_joints
from invopt.log import Log
from invopt.rotations import rpy_from_quat

__all__ = ["META_TOPIC", "MSGTYPES", "read_rosbag", "typestore"]

MSGTYPES = {
    "joints": "sensor_msgs/msg/JointState",
    "odom": "nav_msgs/msg/Odometry",
    "imu": "sensor_msgs/msg/Imu",
    "wrench": "geometry_msgs/msg/WrenchStamped",
    "contact": "std_msgs/msg/Bool",
    "low": "unitree_go/msg/LowState",
}
META_TOPIC = "/invopt/meta"  # std_msgs/String: metadata embedded by invopt's writer (JSON)
_SUFFIX = {"ros1": ".bag", "mcap": ".mcap", "sqlite3": ".db3"}


@functools.cache
def typestore(ros1: bool = False):
    """A rosbags typestore (Noetic or Humble) with the shipped ``unitree_go`` messages."""
    from importlib.resources import files

    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    types: dict = {}
    folder = files("invopt.importers") / "msgs" / "unitree_go" / "msg"
    for name in ("IMUState", "MotorState", "BmsState", "LowState"):
        text = (folder / f"{name}.msg").read_text()
        types.update(get_types_from_msg(text, f"unitree_go/msg/{name}"))
    store.register(types)
    return store


def _kind(path: Path) -> str:
    if path.is_dir():
        return "dir"
    head = path.read_bytes()[:16] if path.stat().st_size else b""
    if head.startswith(b"#ROSBAG V2.0"):
        return "ros1"
    if head.startswith(b"\x89MCAP0\r\n"):
        return "mcap"
    if head.startswith(b"SQLite format 3\x00"):
        return "sqlite3"
    raise ImportFormatError(
        f"{path} is not a ROS bag: it starts with {head[:12]!r}, not '#ROSBAG V2.0', an MCAP "
        "or an SQLite header; pass a .bag, .mcap, .db3 file or a ROS 2 bag folder"
    )


@contextlib.contextmanager
def _reader(path: Path) -> Iterator:
    """An open AnyReader; a file whose suffix hides its kind is linked under the right one."""
    from rosbags.highlevel import AnyReader

    kind = _kind(path)
    with tempfile.TemporaryDirectory(prefix="invopt-bag-") as tmp:
        target = path
        if kind != "dir" and path.suffix != _SUFFIX[kind]:
            target = Path(tmp) / f"bag{_SUFFIX[kind]}"
            target.symlink_to(path.resolve())
        reader = AnyReader([target], default_typestore=typestore(kind == "ros1"))
        reader.open()
        try:
            yield reader
        finally:
            reader.close()


def read_rosbag(path: str | Path, mapping: ImportMapping, robot: str | None = None) -> Log:
    """Import a ROS 1 or ROS 2 bag (see the module docstring).

    Raises
    ------
    ImportFormatError
        On a corrupt bag, a missing topic, a topic of the wrong type, or bad content.
    """
    path = Path(path)
    try:
        with _reader(path) as reader:
            streams = _collect(path, reader, mapping)
            meta_json = _meta(reader)
    except ImportFormatError:
        raise
    except Exception as exc:  # rosbags and its storage back-ends raise many types
        raise ImportFormatError(
            f"{path}: cannot read the bag ({type(exc).__name__}: {exc}); the file is corrupt "
            "or truncated: re-record it, or re-index it (rosbag reindex / ros2 bag reindex)"
        ) from exc
    return _assemble(path, streams, mapping, robot, meta_json)


def _meta(reader) -> str | None:
    conns = [c for c in reader.connections
             if c.topic == META_TOPIC and c.msgtype == "std_msgs/msg/String"]  # fmt: skip
    if not conns:  # a bag from another writer: rosbags reads every topic for no connection
        return None
    for conn, _, data in reader.messages(connections=conns):
        return str(reader.deserialize(data, conn.msgtype).data)
    return None


def _roles(mapping: ImportMapping) -> dict[str, tuple[str, str]]:
    ros = mapping.ros
    roles = {"odom": (ros.odometry, MSGTYPES["odom"])}
    if ros.low_state:
        roles["low"] = (ros.low_state, MSGTYPES["low"])
    else:
        roles["joints"] = (ros.joint_states, MSGTYPES["joints"])
    if ros.imu:
        roles["imu"] = (ros.imu, MSGTYPES["imu"])
    for i, topic in enumerate(ros.wrench):
        roles[f"wrench{i}"] = (topic, MSGTYPES["wrench"])
    for i, topic in enumerate(ros.contact):
        roles[f"contact{i}"] = (topic, MSGTYPES["contact"])
    if ros.reference:
        roles["ref"] = (ros.reference, MSGTYPES["odom"])
    return roles


def _collect(path: Path, reader, mapping: ImportMapping) -> dict[str, tuple[np.ndarray, list]]:
    roles = _roles(mapping)
    for key in ("wrench", "contact"):
        if len(getattr(mapping.ros, key)) not in (0, 4):
            raise ImportFormatError(
                f"mapping: [ros] {key} lists {len(getattr(mapping.ros, key))} topics; give 4 "
                "(FR, FL, RR, RL) or none"
            )
    found = {c.topic: c.msgtype for c in reader.connections}
    for topic, msgtype in roles.values():
        if topic not in found:
            raise ImportFormatError(
                f"{path}: the bag has no topic {topic!r} ({msgtype}); topics: "
                + ", ".join(f"{t} [{m}]" for t, m in sorted(found.items()))
                + "; set the topic names in the [ros] section of the mapping file"
            )
        if found[topic] != msgtype:
            raise ImportFormatError(
                f"{path}: topic {topic!r} carries {found[topic]}, expected {msgtype}; map the "
                "right topic in the [ros] section of the mapping file"
            )
    by_topic = {topic: role for role, (topic, _) in roles.items()}
    out: dict[str, tuple[list, list]] = {role: ([], []) for role in roles}
    conns = [c for c in reader.connections if c.topic in by_topic]
    header = mapping.ros.stamp == "header"
    for conn, stamp, data in reader.messages(connections=conns):
        role = by_topic[conn.topic]
        msg = reader.deserialize(data, conn.msgtype)
        if header and hasattr(msg, "header"):  # LowState and Bool have none: receive time
            stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
        out[role][0].append(stamp)
        out[role][1].append(_EXTRACT[role.rstrip("0123")](msg))
    for role, (stamps, _) in out.items():
        if not stamps:
            raise ImportFormatError(
                f"{path}: topic {roles[role][0]!r} has no messages; record it or map another topic"
            )
    return {role: (np.asarray(s, dtype=np.int64), v) for role, (s, v) in out.items()}


def _xyz(v) -> list[float]:
    return [v.x, v.y, v.z]


_EXTRACT = {
    "joints": lambda m: (tuple(m.name), m.position, m.velocity, m.effort),
    "odom": lambda m: (
        _xyz(m.pose.pose.position),
        [m.pose.pose.orientation.w, *_xyz(m.pose.pose.orientation)],
        _xyz(m.twist.twist.linear) + _xyz(m.twist.twist.angular),
    ),
    "imu": lambda m: (
        [m.orientation.w, *_xyz(m.orientation)], _xyz(m.angular_velocity)
    ),
    "wrench": lambda m: _xyz(m.wrench.force),
    "ref": lambda m: _EXTRACT["odom"](m),
    "contact": lambda m: float(m.data),
    "low": lambda m: (
        [(s.q, s.dq, s.tau_est) for s in m.motor_state[:12]],
        m.imu_state.quaternion, m.imu_state.gyroscope, m.foot_force,
    ),
}


def _array(path: Path, rows: list, what: str) -> np.ndarray:
    try:
        return np.asarray(rows, dtype=np.float64)
    except ValueError:
        raise ImportFormatError(
            f"{path}: {what} changes size between messages; every message must list the same "
            "joints"
        ) from None


def _time_base(path, streams, mapping: ImportMapping) -> str:
    """Role whose stamps are the ticks (``[ros] time_base`` or the joint topic)."""
    if not mapping.ros.time_base:
        return "low" if "low" in streams else "joints"
    roles = {t: r for r, (t, _) in _roles(mapping).items()}
    if mapping.ros.time_base not in roles:
        raise ImportFormatError(
            f"{path}: [ros] time_base {mapping.ros.time_base!r} is none of the mapped topics "
            f"({', '.join(roles)}); name one of them"
        )
    return roles[mapping.ros.time_base]


def _assemble(path, streams, mapping: ImportMapping, robot: str | None, meta_json) -> Log:
    base_role = _time_base(path, streams, mapping)
    order = {r: np.argsort(s, kind="stable") for r, (s, _) in streams.items()}
    stamps = {r: s[order[r]] for r, (s, _) in streams.items()}
    ns0 = int(stamps[base_role][0])
    if len(stamps[base_role]) > 1 and not np.all(np.diff(stamps[base_role]) > 0):
        topic = _roles(mapping)[base_role][0]
        raise ImportFormatError(
            f"{path}: topic {topic!r} has repeated stamps (header stamps unset?); use the "
            'receive times with [ros] stamp = "log", or another time_base topic'
        )
    sec = {r: (s - ns0) * 1e-9 for r, s in stamps.items()}
    t = sec[base_role]
    t = t[common_span(t, [v for r, v in sec.items() if r != base_role], mapping.align, path)]

    def get(role: str, values, quaternion: bool = False) -> np.ndarray:
        arr = _array(path, values, f"topic {_roles(mapping)[role][0]!r}")[order[role]]
        return align(t, sec[role], arr, mapping.align, quaternion)

    fields, body = _base_fields(streams, mapping, get)
    if "low" in streams:
        names = tuple(mapping.joints.names or canonical_joints(robot or mapping.robot or "go2"))
        low = streams["low"][1]
        motors = get("low", [m[0] for m in low])
        fields["q"], fields["dq"], fields["tau"] = motors[:, :, 0], motors[:, :, 1], motors[:, :, 2]
        fields["base_quat"] = get("low", [m[1] for m in low], quaternion=True)
        fields["base_ang_vel"] = get("low", [m[2] for m in low])
        body.add("base_ang_vel")
        fz = get("low", [m[3] for m in low]) * mapping.ros.foot_force_scale
        fields["contact_force"] = np.stack([np.zeros_like(fz), np.zeros_like(fz), fz], axis=2)
    else:
        names, fields_j = _joints(path, streams["joints"][1], lambda v: get("joints", v))
        fields.update(fields_j)
    commands = bool(mapping.ros.wrench) and mapping.ros.grf_is_command
    if mapping.ros.contact:
        flags = [get(f"contact{i}", streams[f"contact{i}"][1]) for i in range(4)]
        fields["contact"] = np.stack(flags, axis=1) > 0.5
    if mapping.ros.wrench:
        force = np.stack([get(f"wrench{i}", streams[f"wrench{i}"][1]) for i in range(4)], axis=1)
        fields["grf" if commands else "contact_force"] = force
    extra = {"t0_ns": ns0, "topics": {r: tp for r, (tp, _) in _roles(mapping).items()}}
    columns = _reference_columns(streams["ref"][1], get) if "ref" in streams else {}
    raw = Raw(path, "rosbag", t, fields, names, body, commands, extra, meta_json, columns)
    return build_log(raw, mapping, robot)


def _reference_columns(ref: list, get) -> dict[str, np.ndarray]:
    """``ctrl.mpc.ref.0.<roll..vz>`` from a reference Odometry stream (world frame)."""
    from invopt.models import MPC_STATE_NAMES, REF_PREFIX

    pos = get("ref", [o[0] for o in ref])
    rpy = rpy_from_quat(get("ref", [o[1] for o in ref], quaternion=True))
    rpy[:, 2] = np.unwrap(rpy[:, 2])
    twist = get("ref", [o[2] for o in ref])  # linear, angular
    state = np.hstack([rpy, pos, twist[:, 3:], twist[:, :3]])
    return {REF_PREFIX + name: state[:, k] for k, name in enumerate(MPC_STATE_NAMES)}


def _base_fields(streams, mapping: ImportMapping, get) -> tuple[dict, set[str]]:
    """Base pose and twist from odometry (and orientation, angular velocity from an IMU)."""
    fields: dict[str, np.ndarray] = {}
    body: set[str] = set()
    odom = streams["odom"][1]
    fields["base_pos"] = get("odom", [o[0] for o in odom])
    fields["base_quat"] = get("odom", [o[1] for o in odom], quaternion=True)
    twist = get("odom", [o[2] for o in odom])
    fields["base_lin_vel"], fields["base_ang_vel"] = twist[:, :3], twist[:, 3:]
    if mapping.ros.twist_frame == "body":
        body |= {"base_lin_vel", "base_ang_vel"}
    if "imu" in streams:
        imu = streams["imu"][1]
        fields["base_quat"] = get("imu", [m[0] for m in imu], quaternion=True)
        fields["base_ang_vel"] = get("imu", [m[1] for m in imu])
        body.add("base_ang_vel")
    return fields, body


def _joints(path, rows, get) -> tuple[tuple[str, ...], dict[str, np.ndarray]]:
    names = rows[0][0]
    if any(r[0] != names for r in rows):
        raise ImportFormatError(
            f"{path}: the JointState messages do not all list the joints {list(names)}; "
            "record one joint set per topic"
        )
    out = {}
    for k, field in ((1, "q"), (2, "dq"), (3, "tau")):
        if len(rows[0][k]) == 0:
            continue
        if len(rows[0][k]) != len(names):
            raise ImportFormatError(
                f"{path}: JointState has {len(names)} names but {len(rows[0][k])} values of "
                f"{field}; fix the recorder"
            )
        out[field] = get([r[k] for r in rows])
    return names, out
