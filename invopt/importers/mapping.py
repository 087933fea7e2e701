"""The mapping file (TOML): which source column, topic or dataset is which Log field.

Example (a CSV with its own column names, degrees and an x-y-z-w quaternion)::

    robot = "go2"
    align = "previous"              # or "linear" (see invopt.importers.align)
    contact_threshold = 1.0         # N: contact = vertical force above this

    [joints]
    names = ["FR_0", "FR_1", ...]   # source joint names, source order
    [joints.rename]                 # source name = robot joint name
    FR_0 = "FR_hip_joint"

    [fields.t]
    columns = ["time_ms"]
    unit = "ms"
    [fields.q]
    template = "pos_{joint}"        # placeholders {joint}, {foot}, {axis}
    unit = "deg"
    [fields.base_quat]
    columns = ["qx", "qy", "qz", "qw"]
    order = "xyzw"
    [fields.base_lin_vel]
    template = "v{axis}"
    frame = "body"                  # converted to world: v_w = R v_b

Values are converted to SI as :math:`x_{SI} = s_{unit} \\cdot scale \\cdot x`
with :math:`s_{unit}` from :data:`UNITS`. Sections ``[ros]``, ``[lcm]`` and
``[hdf5]`` configure those formats (see datasets/README.md).
"""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path
from typing import Literal

from invopt.errors import ConfigError, ImportFormatError
from invopt.robot_data import URDF_LEGS

__all__ = [
    "FIELD_UNITS",
    "MAX_HDF5_TIMEOUT_S",
    "PLACEHOLDERS",
    "UNITS",
    "FieldSpec",
    "Fields",
    "Hdf5Layout",
    "ImportMapping",
    "Joints",
    "LcmChannels",
    "RosTopics",
    "fill_template",
    "load_mapping",
]

UNITS: dict[str, float] = {
    "si": 1.0, "rad": 1.0, "deg": math.pi / 180, "m": 1.0, "cm": 1e-2, "mm": 1e-3,
    "s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9, "N": 1.0, "kN": 1e3, "Nm": 1.0,
    "rad/s": 1.0, "deg/s": math.pi / 180, "m/s": 1.0, "mm/s": 1e-3,
}  # fmt: skip
_TIME, _LENGTH, _ANGLE = ("s", "ms", "us", "ns"), ("m", "cm", "mm"), ("rad", "deg")
_SPEED, _TURN, _FORCE = ("m/s", "mm/s"), ("rad/s", "deg/s"), ("N", "kN")
#: Units each field accepts besides ``si`` (a unit of another quantity is refused).
FIELD_UNITS: dict[str, tuple[str, ...]] = {
    "t": _TIME, "base_pos": _LENGTH, "base_quat": (), "base_lin_vel": _SPEED,
    "base_ang_vel": _TURN, "q": _ANGLE, "dq": _TURN, "tau": ("Nm",), "foot_pos": _LENGTH,
    "contact": (), "grf": _FORCE, "contact_force": _FORCE, "cmd_vel": ("m/s", "rad/s"),
    "com_pos": _LENGTH, "com_vel": _SPEED,
}  # fmt: skip
#: The placeholders of ``template`` (and ``{{``, ``}}`` for literal braces).
PLACEHOLDERS = ("joint", "foot", "axis")
_BRACES = re.compile(r"\{\{|\}\}|\{([^{}]*)\}|[{}]")
#: Longest ``[hdf5] timeout``, s.
MAX_HDF5_TIMEOUT_S = 3600.0


def fill_template(template: str, **values: str) -> str:
    """``template`` with each ``{name}`` replaced by ``values[name]`` (``{{``/``}}``:
    literal braces). Only the names given are substituted: nothing is evaluated.

    Raises
    ------
    ConfigError
        On another placeholder or an unmatched brace.

    Examples
    --------
    >>> fill_template("pos_{joint}", joint="FR_hip")
    'pos_FR_hip'
    """
    def one(m: re.Match) -> str:
        text = m.group(0)
        if text in ("{{", "}}"):
            return text[0]
        name = m.group(1)
        if name is None:
            raise ConfigError(f"template {template!r}: unmatched {text!r}; write {text * 2!r} "
                              "for a literal brace")
        if name not in values:
            valid = ", ".join("{" + v + "}" for v in values) or "none"
            raise ConfigError(f"template {template!r}: unknown placeholder {{{name}}}; this "
                              f"field's placeholders: {valid}")
        return values[name]

    return _BRACES.sub(one, template)


def template_names(field: str) -> tuple[str, ...]:
    """The placeholders a template of ``field`` must hold (its components' names)."""
    from invopt.log import FIELDS

    kind, axes = FIELDS[field]
    if kind == "scalar":
        return ()
    if kind == "base":
        return ("axis",)
    if kind == "joint":
        return ("joint",)
    return ("foot", "axis") if axes else ("foot",)


@dataclasses.dataclass(frozen=True)
class FieldSpec:
    """Where one Log field comes from.

    Attributes
    ----------
    columns : tuple of str
        Tabular: the column names in component order (x, y, z; joints; feet x axes).
    template : str or None
        Tabular: a name pattern with ``{joint}``, ``{foot}``, ``{axis}`` placeholders.
    dataset : str or None
        HDF5: dataset path (e.g. ``observations``), read from column ``start`` on.
    start : int
        HDF5: first column of the field in ``dataset``.
    unit : str
        Source unit, a key of :data:`UNITS`.
    scale : float
        Extra factor (e.g. sensor counts to newtons).
    order : {"wxyz", "xyzw"}
        Quaternion component order of the source.
    frame : {"world", "body"}
        Frame of a velocity in the source; body velocities are rotated to world.
    """

    columns: tuple[str, ...] = ()
    template: str | None = None
    dataset: str | None = None
    start: int = 0
    unit: str = "si"
    scale: float = 1.0
    order: Literal["wxyz", "xyzw"] = "wxyz"
    frame: Literal["world", "body"] = "world"

    @property
    def factor(self) -> float:
        """SI conversion factor :math:`s_{unit} \\cdot scale`."""
        return UNITS[self.unit] * self.scale


@dataclasses.dataclass(frozen=True)
class Fields:
    """One optional :class:`FieldSpec` per Log field (see :mod:`invopt.log`)."""

    t: FieldSpec | None = None
    base_pos: FieldSpec | None = None
    base_quat: FieldSpec | None = None
    base_lin_vel: FieldSpec | None = None
    base_ang_vel: FieldSpec | None = None
    q: FieldSpec | None = None
    dq: FieldSpec | None = None
    tau: FieldSpec | None = None
    foot_pos: FieldSpec | None = None
    contact: FieldSpec | None = None
    grf: FieldSpec | None = None
    contact_force: FieldSpec | None = None
    cmd_vel: FieldSpec | None = None
    com_pos: FieldSpec | None = None
    com_vel: FieldSpec | None = None


@dataclasses.dataclass(frozen=True)
class Joints:
    """Source joint names (source order), source foot labels, and renames to the robot's names."""

    names: tuple[str, ...] = ()
    feet: tuple[str, ...] = URDF_LEGS
    rename: tuple[tuple[str, str], ...] = ()


@dataclasses.dataclass(frozen=True)
class RosTopics:
    """Topics and conventions of a ROS 1 / ROS 2 bag.

    ``twist_frame`` is the frame of ``nav_msgs/Odometry`` twist (REP 105: the
    child, i.e. body, frame). ``wrench`` lists one ``geometry_msgs/WrenchStamped``
    topic per foot in the order FR, FL, RR, RL (empty: no forces), ``contact`` one
    ``std_msgs/Bool`` topic per foot (empty: contact from the vertical force). With
    ``low_state`` set, joints, IMU and foot forces come from
    ``unitree_go/msg/LowState`` (motor order FR, FL, RR, RL; hip, thigh, calf) and
    ``foot_force_scale`` converts its counts to newtons. ``reference`` is an optional
    ``nav_msgs/Odometry`` topic of the controller's reference (desired) base state,
    pose and twist both in the world frame; it becomes the MPC reference columns
    ``ctrl.mpc.ref.0.<roll..vz>`` that the SRB fit measures the state from (without a
    reference the fit's affine term can absorb only a constant set point).
    """

    joint_states: str = "/joint_states"
    odometry: str = "/odom"
    imu: str | None = None
    low_state: str | None = None
    wrench: tuple[str, ...] = ()
    contact: tuple[str, ...] = ()
    time_base: str | None = None
    stamp: Literal["header", "log"] = "header"
    twist_frame: Literal["body", "world"] = "body"
    grf_is_command: bool = False
    foot_force_scale: float = 1.0
    reference: str | None = None


@dataclasses.dataclass(frozen=True)
class LcmChannels:
    """Channels of a Cheetah-Software LCM event log (``wbc`` optional: contact forces)."""

    leg_control_data: str = "leg_control_data"
    state_estimator: str = "state_estimator"
    wbc: str | None = "wbc_lcm_data"


@dataclasses.dataclass(frozen=True)
class Hdf5Layout:
    """HDF5 layout (``auto`` detects Minari, D4RL or Isaac Lab), episode, time step, and
    the time limit of reading the file, s (libhdf5 can loop on a corrupt file)."""

    layout: Literal["auto", "minari", "d4rl", "isaaclab"] = "auto"
    episode: str | None = None
    dt: float | None = None
    timeout: float = 120.0


@dataclasses.dataclass(frozen=True)
class ImportMapping:
    """The whole mapping file.

    ``mass`` (kg), ``inertia_body`` (9 values, kg m^2, about the CoM in the base
    frame, row-major) and ``com_offset_body`` (m) go to the log metadata (the SRB
    model of ``invopt fit`` needs them); they override metadata embedded by
    invopt's own writers.
    """

    robot: str | None = None
    align: Literal["previous", "linear"] = "previous"
    contact_threshold: float = 1.0
    controller: str = "unknown"
    control_hz: float | None = None
    mass: float | None = None
    inertia_body: tuple[float, ...] | None = None
    com_offset_body: tuple[float, ...] | None = None
    joints: Joints = dataclasses.field(default_factory=Joints)
    fields: Fields = dataclasses.field(default_factory=Fields)
    ros: RosTopics = dataclasses.field(default_factory=RosTopics)
    lcm: LcmChannels = dataclasses.field(default_factory=LcmChannels)
    hdf5: Hdf5Layout = dataclasses.field(default_factory=Hdf5Layout)

    @property
    def rename(self) -> dict[str, str]:
        """Source joint name -> robot joint name."""
        return dict(self.joints.rename)


def load_mapping(path: str | Path | None) -> ImportMapping:
    """Read a mapping file (``None``: the defaults).

    Raises
    ------
    ImportFormatError
        If the file is missing, not TOML, or has an unknown key or a bad value
        (the message names the key).
    """
    from invopt.config import from_dict

    if path is None:
        return ImportMapping()
    from invopt.config import read_toml

    path = Path(path)
    try:
        data = read_toml(path, "mapping file")
    except ConfigError as exc:
        raise ImportFormatError(str(exc)) from None
    joints = data.get("joints")
    if isinstance(joints, dict) and isinstance(joints.get("rename"), dict):
        joints["rename"] = [[k, v] for k, v in joints["rename"].items()]
    try:
        mapping = from_dict(data, ImportMapping)
    except ConfigError as exc:
        raise ImportFormatError(f"mapping file {path}: {exc}") from exc
    for key, size in (("inertia_body", 9), ("com_offset_body", 3)):
        value = getattr(mapping, key)
        if value is not None and len(value) != size:
            raise ImportFormatError(
                f"mapping file {path}: {key} needs {size} numbers, found {len(value)}"
            )
    for name in (f.name for f in dataclasses.fields(Fields)):
        spec = getattr(mapping.fields, name)
        if spec is not None:
            _check_spec(path, name, spec)
    timeout = mapping.hdf5.timeout
    if not 0 < timeout <= MAX_HDF5_TIMEOUT_S:
        raise ImportFormatError(
            f"mapping file {path}: hdf5.timeout: expected a time limit in (0, "
            f"{MAX_HDF5_TIMEOUT_S:g}] s, found {timeout!r}")
    return mapping


def _check_spec(path: Path, name: str, spec: FieldSpec) -> None:
    """The unit fits the field's quantity; the template holds its placeholders only."""
    if spec.unit not in UNITS:
        raise ImportFormatError(
            f"mapping file {path}: fields.{name}.unit {spec.unit!r} is unknown; "
            f"units: {', '.join(UNITS)}"
        )
    allowed = ("si", *FIELD_UNITS[name])
    if spec.unit not in allowed:
        raise ImportFormatError(
            f"mapping file {path}: fields.{name}.unit {spec.unit!r} is not a unit of this "
            f"field; expected one of {', '.join(allowed)}")
    if not math.isfinite(spec.scale) or spec.scale == 0:
        raise ImportFormatError(
            f"mapping file {path}: fields.{name}.scale: expected a finite non-zero factor, "
            f"found {spec.scale!r}")
    if spec.template is None:
        return
    needed = template_names(name)
    try:
        fill_template(spec.template, **dict.fromkeys(needed, "x"))
    except ConfigError as exc:
        raise ImportFormatError(f"mapping file {path}: fields.{name}.{exc}") from None
    missing = [n for n in needed if "{" + n + "}" not in spec.template.replace("{{", "")]
    if missing:
        raise ImportFormatError(
            f"mapping file {path}: fields.{name}.template {spec.template!r} lacks "
            f"{', '.join('{' + n + '}' for n in missing)}: without it every component maps "
            "to the same column")
