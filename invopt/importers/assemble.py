"""Turn what a reader decoded (:class:`Raw`) into a validated :class:`invopt.log.Log`.

Every reader produces SI arrays on one time base, quaternions scalar first, with
joint fields in the source's joint order. :func:`build_log` then

1. maps joints to the robot by name (:func:`invopt.importers.robots.match_joints`);
2. rotates body-frame velocities to the world frame, :math:`v_w = R(q_b) v_b`;
3. fills what the source lacks: ``grf`` zeros (``meta.commands_grf = False``),
   ``contact`` from the vertical force (:math:`f_z > f_{min}`, the mapping's
   ``contact_threshold``), ``foot_pos`` by forward kinematics of the robot's URDF;
4. validates the log, turning any schema fault into an
   :class:`~invopt.errors.ImportFormatError` that names the file.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from invopt.errors import ImportFormatError, LogSchemaError
from invopt.importers.mapping import ImportMapping
from invopt.importers.robots import FEET, canonical_joints, foot_positions, match_joints
from invopt.log import Log, LogMeta
from invopt.rotations import quat_to_rot as _rot

__all__ = ["EMBEDDED", "REQUIRED_SOURCE", "Raw", "build_log", "embedded_meta"]

# Metadata that invopt's writers embed and its readers restore (physical and provenance).
EMBEDDED = ("controller", "controller_config", "control_hz", "physics_hz", "seed", "mass",
            "inertia_body", "com_offset_body", "fall")  # fmt: skip

REQUIRED_SOURCE = ("base_pos", "base_quat", "base_lin_vel", "base_ang_vel", "q", "dq", "tau")
_JOINT_FIELDS = ("q", "dq", "tau")


@dataclasses.dataclass
class Raw:
    """Decoded source data, before joint matching and defaults.

    Attributes
    ----------
    file : Path
        The imported file (named in every error).
    fmt : str
        Format name (``csv``, ``parquet``, ``rosbag``, ``lcm``, ``hdf5``).
    t : (N,) array
        Time, s.
    fields : dict
        Log field -> array ``(N,) + shape``, SI, quaternion (w, x, y, z).
    joint_names : tuple of str
        Source joint names, in the column order of the joint fields.
    body_frame : set of str
        Fields whose vectors are in the base frame (rotated to world).
    commands_grf : bool
        Whether ``fields["grf"]`` holds commanded forces.
    extra : dict
        Provenance stored in ``meta.extra["import"]``.
    meta_json : str or None
        Metadata embedded by invopt's writers (:data:`EMBEDDED` keys are restored).
    columns : dict
        Extra columns (names prefixed ``ctrl.`` or ``sim.``) -> arrays ``(N,)``, kept as
        they are (controller internals such as an MPC reference).
    """

    file: Path
    fmt: str
    t: np.ndarray
    fields: dict[str, np.ndarray]
    joint_names: tuple[str, ...]
    body_frame: set[str] = dataclasses.field(default_factory=set)
    commands_grf: bool = False
    extra: dict[str, Any] = dataclasses.field(default_factory=dict)
    meta_json: str | None = None
    columns: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)


def build_log(raw: Raw, mapping: ImportMapping, robot: str | None = None) -> Log:
    """Build and validate the Log of ``raw`` (see the module docstring).

    Parameters
    ----------
    raw : Raw
        Decoded data.
    mapping : ImportMapping
        The mapping (joint renames, contact threshold, alignment method).
    robot : str, optional
        Target robot (overrides ``mapping.robot``); without one, joint names are kept.

    Raises
    ------
    ImportFormatError
        On missing fields, unmatched joint names or a schema fault.
    """
    robot = robot or mapping.robot
    fields = dict(raw.fields)
    missing = [f for f in REQUIRED_SOURCE if f not in fields]
    if missing:
        raise ImportFormatError(
            f"{raw.file}: the {raw.fmt} source has no {', '.join(missing)}; map "
            f"{'them' if len(missing) > 1 else 'it'} in the mapping file "
            "(see datasets/README.md, 'Importing other formats')"
        )
    if len(raw.t) == 0:
        raise ImportFormatError(f"{raw.file}: the {raw.fmt} source holds no samples")
    target = canonical_joints(robot) if robot else tuple(
        mapping.rename.get(n, n) for n in raw.joint_names
    )
    idx = match_joints(raw.joint_names, target, raw.file, mapping.rename)
    if not np.array_equal(idx, np.arange(len(idx))):
        for name in _JOINT_FIELDS:
            fields[name] = fields[name][:, idx]
    fields["base_quat"] = quat = _normalised(fields["base_quat"])
    _finite(raw, fields)
    if raw.body_frame:
        rot = _rot(quat)
        for name in raw.body_frame:
            fields[name] = np.einsum("nij,nj->ni", rot, fields[name])
    commands_grf = raw.commands_grf and "grf" in fields
    _fill_defaults(raw, fields, mapping, robot)
    fields["t"] = raw.t
    meta = LogMeta(
        robot=robot or "unknown",
        joint_names=tuple(target),
        source_format=raw.fmt,
        commands_grf=commands_grf,
        extra={"import": {"file": raw.file.name, "align": mapping.align, **raw.extra}},
        **_meta_values(raw, mapping),
    )
    try:
        return Log.from_arrays(meta, fields, raw.columns).validate()
    except LogSchemaError as exc:
        raise ImportFormatError(
            f"{raw.file}: the imported data break the log schema: {exc}"
        ) from exc


def _normalised(quat: np.ndarray) -> np.ndarray:
    """Quaternions scaled to unit norm when off by more than 1e-9 (float32 sources)."""
    quat = np.asarray(quat, dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        norm = np.linalg.norm(quat, axis=1, keepdims=True)
        if np.any(np.abs(norm - 1.0) > 1e-9):
            quat = quat / norm  # a zero or overflowing quaternion becomes NaN: caught later
    return quat


def _fill_defaults(raw: Raw, fields: dict, mapping: ImportMapping, robot: str | None) -> None:
    """Zero ``grf``, ``contact`` from the vertical force, ``foot_pos`` by kinematics."""
    fields.setdefault("grf", np.zeros((len(raw.t), len(FEET), 3)))
    if "contact" not in fields:
        force = fields.get("contact_force", fields["grf"])
        fields["contact"] = force[:, :, 2] > mapping.contact_threshold
    if "foot_pos" not in fields:
        if not robot:
            raise ImportFormatError(
                f"{raw.file}: the source has no foot positions and no robot is known to "
                "compute them; pass --robot go2|go1|a1 (or map foot_pos)"
            )
        fields["foot_pos"] = foot_positions(
            robot, fields["base_pos"], fields["base_quat"], fields["q"]
        )


def _meta_values(raw: Raw, mapping: ImportMapping) -> dict[str, Any]:
    """Metadata: measured rate, then embedded metadata, then what the mapping states."""
    meta: dict[str, Any] = {"controller": mapping.controller, "control_hz": _rate(raw.t)}
    meta.update(_restore(raw))
    for key in ("control_hz", "mass", "inertia_body", "com_offset_body"):
        if getattr(mapping, key) is not None:
            meta[key] = getattr(mapping, key)
    if mapping.controller != "unknown":
        meta["controller"] = mapping.controller
    return meta


def _finite(raw: Raw, fields: dict[str, np.ndarray]) -> None:
    for name, values in [("t", raw.t), *fields.items()]:
        arr = np.asarray(values)
        if arr.dtype.kind == "f" and not np.isfinite(arr).all():
            row = int(np.argmax(~np.isfinite(arr.reshape(len(arr), -1)).all(axis=1)))
            raise ImportFormatError(
                f"{raw.file}: field {name!r} has a non-finite value at sample {row} (a corrupt "
                "or zero quaternion, a NaN or an overflow); repair the file or drop those samples"
            )


def measured_rate(t: np.ndarray) -> float | None:
    """Control rate of time stamps ``t``: one over the median step, Hz (None: unknown)."""
    step = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    return 1.0 / step if step > 0 else None


_rate = measured_rate


def embedded_meta(log: Log) -> str:
    """JSON of the :data:`EMBEDDED` metadata of ``log`` (what the writers store)."""
    import json

    full = json.loads(log.meta.to_json())
    return json.dumps({k: full[k] for k in EMBEDDED if full.get(k) is not None}, sort_keys=True)


def _restore(raw: Raw) -> dict[str, Any]:
    """The :data:`EMBEDDED` keys of ``raw.meta_json`` (ignored when unreadable)."""
    import json

    if not raw.meta_json:
        return {}
    try:
        data = json.loads(raw.meta_json)
    except (ValueError, UnicodeDecodeError):
        raise ImportFormatError(
            f"{raw.file}: the embedded invopt metadata are not valid JSON (damaged file?); "
            "re-export the log"
        ) from None
    out = {k: data[k] for k in EMBEDDED if isinstance(data, dict) and data.get(k) is not None}
    sizes = {"inertia_body": 9, "com_offset_body": 3}
    for key, value in out.items():
        if key in sizes:
            ok = isinstance(value, list) and len(value) == sizes[key] and all(map(_number, value))
            out[key] = tuple(float(v) for v in value) if ok else None
        elif key in ("mass", "control_hz", "physics_hz"):
            out[key] = float(value) if _number(value) else None
        elif key == "seed":
            out[key] = value if isinstance(value, int) and not isinstance(value, bool) else None
        elif key in ("controller_config", "fall"):
            out[key] = value if isinstance(value, dict) else None
        else:
            out[key] = str(value)
    return {k: v for k, v in out.items() if v is not None}


def _number(value: Any) -> bool:
    import math

    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
