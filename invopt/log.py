"""The Log: one schema for every run, simulated or imported.

A :class:`Log` is a :class:`pandas.DataFrame` with one row per control tick and
a :class:`LogMeta` record. On disk it is a single Parquet file (zstd, float64
by default) whose schema metadata key ``invopt`` holds the metadata as JSON.
Writes are atomic: a temporary file in the target folder, then a rename.

Columns (``<j>`` a joint name, ``<f>`` a foot name, both listed in the metadata;
everything is SI and expressed in the world frame unless stated):

=========================  =================================================
``t``                      time, s, strictly increasing
``base_pos.{x,y,z}``       base (floating-base frame) position, m
``base_quat.{w,x,y,z}``    base orientation, unit quaternion, scalar first
``base_lin_vel.{x,y,z}``   base linear velocity, m/s, world frame
``base_ang_vel.{x,y,z}``   base angular velocity, rad/s, world frame
``q.<j>``                  joint position, rad
``dq.<j>``                 joint velocity, rad/s
``tau.<j>``                joint torque applied, N m
``foot_pos.<f>.{x,y,z}``   foot position, m
``contact.<f>``            contact flag (bool)
``grf.<f>.{x,y,z}``        commanded ground-reaction force on the robot, N
                           (zeros when the controller commands none; see
                           ``meta.commands_grf``)
=========================  =================================================

Optional standard columns: ``cmd_vel.{x,y,yaw}`` (commanded forward and lateral
velocity in the heading frame, m/s, and yaw rate, rad/s), ``com_pos.{x,y,z}``
and ``com_vel.{x,y,z}`` (centre of mass), ``contact_force.<f>.{x,y,z}``
(measured contact force on the robot). Any other column must start with one of
the prefixes ``ctrl.`` (controller internals, e.g. an MPC plan) or ``sim.``
(simulator truth, e.g. an applied push).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from invopt.errors import LogSchemaError
from invopt.robot_data import FEET

if TYPE_CHECKING:  # pandas loads on first use: the fit path streams Arrow batches
    import pandas as pd

__all__ = [
    "EXTRA_PREFIXES",
    "NUMERIC_PREFIXES",
    "SCHEMA_VERSION",
    "Log",
    "LogMeta",
    "field_columns",
    "iter_batches",
    "read_meta",
]

SCHEMA_VERSION = 1
EXTRA_PREFIXES = ("ctrl.", "sim.")
#: Extra columns the toolkit reads as numbers (the MPC's plans, the command, the simulator's
#: truth): text there is refused; other ``ctrl.`` columns may hold free text.
NUMERIC_PREFIXES = ("ctrl.mpc.", "ctrl.cmd.", "ctrl.qg.", "sim.")
_META_KEY = b"invopt"
XYZ = ("x", "y", "z")

# field name -> (kind, axes). kind: "scalar", "base", "joint", "foot".
_REQUIRED: dict[str, tuple[str, tuple[str, ...]]] = {
    "t": ("scalar", ()),
    "base_pos": ("base", XYZ),
    "base_quat": ("base", ("w", "x", "y", "z")),
    "base_lin_vel": ("base", XYZ),
    "base_ang_vel": ("base", XYZ),
    "q": ("joint", ()),
    "dq": ("joint", ()),
    "tau": ("joint", ()),
    "foot_pos": ("foot", XYZ),
    "contact": ("foot", ()),
    "grf": ("foot", XYZ),
}
_OPTIONAL: dict[str, tuple[str, tuple[str, ...]]] = {
    "cmd_vel": ("base", ("x", "y", "yaw")),
    "com_pos": ("base", XYZ),
    "com_vel": ("base", XYZ),
    "contact_force": ("foot", XYZ),
}
# a log of a plain linear system (no floating base, no feet): states and inputs by name
_SYSTEM: dict[str, tuple[str, tuple[str, ...]]] = {
    "t": ("scalar", ()),
    "x": ("state", ()),
    "u": ("input", ()),
}
FIELDS = {**_REQUIRED, **_OPTIONAL}  # the robot fields (importers map these)
_ALL_FIELDS = {**FIELDS, "x": _SYSTEM["x"], "u": _SYSTEM["u"]}


@dataclasses.dataclass(frozen=True)
class LogMeta:
    """Metadata of a log.

    Attributes
    ----------
    robot : str
        Robot name (``go2``, ``go1``, ``a1`` or a user's name for imported data).
    joint_names : tuple of str
        Joint order of the ``q.``, ``dq.`` and ``tau.`` columns.
    feet : tuple of str
        Foot order of the per-foot columns (MIT order FR, FL, HR, HL for quadrupeds).
    controller : str
        Name of the controller that produced the log (free text for imports).
    controller_config : dict
        The controller's full configuration (as ``invopt config show`` prints it).
    control_hz, physics_hz : float or None
        Control rate and simulator rate (``None`` when unknown).
    seed : int or None
        Seed of all randomness of a simulation.
    source_format : str
        ``simulation`` or the importer's format name.
    mass : float or None
        Total mass, kg.
    inertia_body : tuple of 9 floats or None
        Rotational inertia about the CoM in the base frame at the nominal stance,
        kg m^2, row-major.
    com_offset_body : tuple of 3 floats or None
        CoM position in the base frame at the nominal stance, m.
    commands_grf : bool
        Whether the ``grf`` columns hold forces the controller commanded.
    fall : dict or None
        ``{"t": s, "reason": str}`` when the robot fell (the run stopped there).
    invopt_version : str
        Version of the package that wrote the log.
    extra : dict
        Anything else (scenario, noise levels, importer provenance).
    state_names, input_names : tuple of str
        A log of a plain linear system: the names of its ``x.<s>`` state and ``u.<i>``
        input columns (then only ``t``, ``x`` and ``u`` are required).
    """

    robot: str
    joint_names: tuple[str, ...]
    feet: tuple[str, ...] = FEET
    controller: str = "unknown"
    controller_config: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    control_hz: float | None = None
    physics_hz: float | None = None
    seed: int | None = None
    source_format: str = "simulation"
    mass: float | None = None
    inertia_body: tuple[float, ...] | None = None
    com_offset_body: tuple[float, ...] | None = None
    commands_grf: bool = False
    fall: Mapping[str, Any] | None = None
    invopt_version: str = dataclasses.field(default_factory=lambda: _version())
    extra: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    schema_version: int = SCHEMA_VERSION
    state_names: tuple[str, ...] = ()
    input_names: tuple[str, ...] = ()

    @property
    def is_system(self) -> bool:
        """Whether this is a log of a plain linear system (states and inputs by name)."""
        return bool(self.state_names)

    def to_json(self) -> str:
        """JSON text of the metadata (tuples as lists)."""
        return json.dumps(dataclasses.asdict(self), sort_keys=True, default=_json_default)

    @classmethod
    def from_json(cls, text: str | bytes) -> LogMeta:
        """Parse metadata written by :meth:`to_json`, every key's type checked
        (:func:`invopt.meta_schema.parse_meta`).

        Raises
        ------
        LogSchemaError
            Naming the key, on invalid JSON, a missing or mistyped key, or another
            schema version.
        """
        from invopt.meta_schema import parse_meta

        data = parse_meta(text, SCHEMA_VERSION)
        names = {f.name for f in dataclasses.fields(cls)}
        kwargs = {k: v for k, v in data.items() if k in names}
        for key in ("joint_names", "feet", "inertia_body", "com_offset_body", "state_names",
                    "input_names"):
            if kwargs.get(key) is not None:
                kwargs[key] = tuple(kwargs[key])
        extra = dict(kwargs.get("extra") or {})
        extra.update({k: v for k, v in data.items() if k not in names})
        kwargs["extra"] = extra
        return cls(**kwargs)


def _first_text(values: np.ndarray) -> int:
    """Row of the first value that does not read as a number."""
    for i, v in enumerate(values):
        try:
            float(v)
        except (TypeError, ValueError):
            return i
    return 0


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"metadata value of type {type(obj).__name__} is not JSON-serialisable")


def _version() -> str:
    from invopt import __version__

    return __version__


def field_columns(field: str, meta: LogMeta) -> list[str]:
    """Column names of a field for the joints and feet of ``meta``.

    Examples
    --------
    >>> meta = LogMeta(robot="go2", joint_names=("j0", "j1"), feet=("FR",))
    >>> field_columns("grf", meta)
    ['grf.FR.x', 'grf.FR.y', 'grf.FR.z']
    """
    try:
        kind, axes = _ALL_FIELDS[field]
    except KeyError:
        raise LogSchemaError(
            f"unknown log field {field!r}; fields: {', '.join(_ALL_FIELDS)}", column=field
        ) from None
    if kind == "scalar":
        return [field]
    if kind == "base":
        return [f"{field}.{a}" for a in axes]
    if kind == "joint":
        return [f"{field}.{j}" for j in meta.joint_names]
    if kind == "state":
        return [f"x.{s}" for s in meta.state_names]
    if kind == "input":
        return [f"u.{i}" for i in meta.input_names]
    if axes:
        return [f"{field}.{f}.{a}" for f in meta.feet for a in axes]
    return [f"{field}.{f}" for f in meta.feet]


def _field_shape(field: str, meta: LogMeta) -> tuple[int, ...]:
    kind, axes = _ALL_FIELDS[field]
    if kind == "scalar":
        return ()
    if kind == "base":
        return (len(axes),)
    if kind == "joint":
        return (len(meta.joint_names),)
    if kind == "state":
        return (len(meta.state_names),)
    if kind == "input":
        return (len(meta.input_names),)
    return (len(meta.feet), len(axes)) if axes else (len(meta.feet),)


class Log:
    """A run: one row per control tick, plus metadata.

    Build one with :meth:`from_arrays` (simulators, importers) or :meth:`read`
    (Parquet). :meth:`validate` checks the schema; :meth:`write` stores it
    atomically.

    Parameters
    ----------
    frame : pandas.DataFrame
        The columns described in the module docstring.
    meta : LogMeta
        Metadata.
    """

    def __init__(self, frame: pd.DataFrame, meta: LogMeta) -> None:
        self.frame = frame
        self.meta = meta

    # -- construction ---------------------------------------------------------------
    @classmethod
    def from_arrays(
        cls,
        meta: LogMeta,
        fields: Mapping[str, np.ndarray],
        extra: Mapping[str, np.ndarray] | None = None,
    ) -> Log:
        """Build a log from arrays, one per field.

        Parameters
        ----------
        meta : LogMeta
            Metadata (joint and foot names fix the widths).
        fields : mapping
            Field name -> array of shape ``(N,) + field shape``, e.g. ``q`` of
            shape ``(N, n_joints)`` and ``grf`` of shape ``(N, n_feet, 3)``.
        extra : mapping, optional
            Column name (with a prefix of :data:`EXTRA_PREFIXES`) -> array ``(N,)``.

        Raises
        ------
        LogSchemaError
            On an unknown field, a wrong array width or unequal lengths.
        """
        columns: dict[str, np.ndarray] = {}
        n = None
        for name, values in fields.items():
            arr = np.asarray(values)
            shape = _field_shape(name, meta) if name in _ALL_FIELDS else None
            if shape is None:
                raise LogSchemaError(
                    f"unknown log field {name!r}; fields: {', '.join(FIELDS)}; put "
                    f"controller-specific data in extra columns prefixed {EXTRA_PREFIXES}",
                    column=name,
                )
            if arr.shape[1:] != shape:
                raise LogSchemaError(
                    f"field {name!r}: expected shape (N, {', '.join(map(str, shape))}) for "
                    f"{len(meta.joint_names)} joints and {len(meta.feet)} feet, found "
                    f"{arr.shape}; fix the array or the joint/foot names in the metadata",
                    column=name,
                )
            if n is None:
                n = arr.shape[0]
            elif arr.shape[0] != n:
                raise LogSchemaError(
                    f"field {name!r} has {arr.shape[0]} rows, other fields have {n}",
                    column=name,
                )
            flat = arr.reshape(arr.shape[0], -1) if shape else arr.reshape(-1, 1)
            dtype = bool if name == "contact" else np.float64
            for i, col in enumerate(field_columns(name, meta)):
                columns[col] = np.ascontiguousarray(flat[:, i], dtype=dtype)
        for col, values in (extra or {}).items():
            arr = np.asarray(values)
            if arr.ndim != 1 or (n is not None and arr.shape[0] != n):
                raise LogSchemaError(
                    f"extra column {col!r}: expected shape ({n},), found {arr.shape}", column=col
                )
            columns[col] = arr.astype(np.float64) if arr.dtype.kind in "iuf" else arr
        import pandas as pd

        return cls(pd.DataFrame(columns, copy=False), meta)

    # -- access ---------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.frame)

    def __repr__(self) -> str:
        dur = float(self.t[-1] - self.t[0]) if len(self) else 0.0
        return (
            f"Log(robot={self.meta.robot!r}, controller={self.meta.controller!r}, "
            f"samples={len(self)}, duration={dur:.3f} s, columns={self.frame.shape[1]})"
        )

    @property
    def t(self) -> np.ndarray:
        """Time, s, shape ``(N,)``."""
        return self.frame["t"].to_numpy()

    def columns(self, field: str) -> list[str]:
        """Column names of ``field`` (see :func:`field_columns`)."""
        return field_columns(field, self.meta)

    def has(self, field: str) -> bool:
        """Whether all columns of an (optional) field are present."""
        return all(c in self.frame.columns for c in self.columns(field))

    def field(self, name: str) -> np.ndarray:
        """Array of a field, shape ``(N,) + field shape`` (e.g. ``grf``: ``(N, 4, 3)``)."""
        cols = self.columns(name)
        missing = [c for c in cols if c not in self.frame.columns]
        if missing:
            raise LogSchemaError(
                f"log has no column {missing[0]!r} of field {name!r}", column=missing[0]
            )
        arr = self.frame[cols].to_numpy()
        shape = _field_shape(name, self.meta)
        return arr.reshape((len(self), *shape)) if shape else arr[:, 0]

    def extra(self, prefix: str) -> pd.DataFrame:
        """The extra columns whose names start with ``prefix`` (e.g. ``ctrl.mpc.``)."""
        return self.frame[[c for c in self.frame.columns if c.startswith(prefix)]]

    def equals(self, other: Log) -> bool:
        """Bit-exact equality of columns, dtypes, values and metadata."""
        return (
            self.meta == other.meta
            and self.frame.equals(other.frame)
            and list(self.frame.dtypes) == list(other.frame.dtypes)
        )

    # -- validation -----------------------------------------------------------------
    def validate(self) -> Log:
        """Check the log against the schema; return ``self``.

        Raises
        ------
        LogSchemaError
            Naming the column: a missing required column, an unknown column, a
            non-numeric column, NaN or Inf, time not strictly increasing, a
            non-unit quaternion, or joint/foot names inconsistent with the columns.
        """
        meta, frame = self.meta, self.frame
        if len(set(meta.joint_names)) != len(meta.joint_names):
            raise LogSchemaError("metadata joint_names has duplicates", column="joint_names")
        if len(frame) == 0:
            raise LogSchemaError("log has no rows; a log needs at least one tick", column="t")
        known: set[str] = set()
        if meta.is_system and len(meta.input_names) == 0:
            raise LogSchemaError("a system log (state_names set) needs input_names too",
                                 column="input_names")
        required = _SYSTEM if meta.is_system else _REQUIRED
        for name in required:
            cols = field_columns(name, meta)
            for col in cols:
                if col not in frame.columns:
                    raise LogSchemaError(
                        f"log lacks required column {col!r} (field {name!r}); add it, or fix "
                        "joint_names/feet in the metadata if the columns use other names",
                        column=col,
                    )
            known.update(cols)
        for name in (*_OPTIONAL, *_REQUIRED, *_SYSTEM):
            known.update(field_columns(name, meta))
        for col in frame.columns:
            if col not in known and not col.startswith(EXTRA_PREFIXES):
                raise LogSchemaError(
                    f"unknown column {col!r}; rename it with a prefix {EXTRA_PREFIXES} "
                    "or map it to a schema field",
                    column=col,
                )
        for col in frame.columns:
            values = frame[col].to_numpy()
            if col.startswith("contact.") and values.dtype == bool:
                continue
            if values.dtype.kind not in "fiub":
                if (col.startswith(EXTRA_PREFIXES) and not col.startswith(NUMERIC_PREFIXES)
                        and values.dtype.kind in "OSU"):
                    continue  # free-form controller text (e.g. a solver status)
                if col.startswith(NUMERIC_PREFIXES) and values.dtype.kind in "OSU":
                    row = _first_text(values)
                    raise LogSchemaError(
                        f"column {col!r} holds text ({values[row]!r} at row {row}) where "
                        "numbers are expected; write numbers (or drop the column)",
                        column=col,
                    )
                raise LogSchemaError(
                    f"column {col!r} has dtype {values.dtype}, expected float64", column=col
                )
            if values.dtype.kind == "f":
                bad = ~np.isfinite(values)
                if bad.any():
                    row = int(np.argmax(bad))
                    raise LogSchemaError(
                        f"column {col!r} has a non-finite value ({values[row]}) at row {row} "
                        f"(t = {frame['t'].iloc[row] if 't' in frame else '?'}); drop or "
                        "interpolate those rows before building the log",
                        column=col,
                    )
        t = frame["t"].to_numpy()
        dt = np.diff(t)
        if (dt <= 0).any():
            row = int(np.argmax(dt <= 0)) + 1
            raise LogSchemaError(
                f"column 't' is not strictly increasing at row {row} "
                f"({t[row - 1]} then {t[row]}); sort the rows and drop duplicate stamps",
                column="t",
            )
        if meta.is_system and not self.has("base_quat"):
            return self
        norm = np.linalg.norm(self.field("base_quat"), axis=1)
        if (np.abs(norm - 1.0) > 1e-3).any():
            row = int(np.argmax(np.abs(norm - 1.0) > 1e-3))
            raise LogSchemaError(
                f"base_quat is not a unit quaternion at row {row} (norm {norm[row]:.6f}); "
                "normalise it, and check the quaternion order (w, x, y, z)",
                column="base_quat.w",
            )
        return self

    # -- I/O ------------------------------------------------------------------------
    def to_table(self):
        """The log as a :class:`pyarrow.Table` with the metadata attached."""
        import pyarrow as pa

        table = pa.Table.from_pandas(self.frame, preserve_index=False)
        return table.replace_schema_metadata({_META_KEY: self.meta.to_json().encode()})

    def write(self, path: str | Path, compression: str = "zstd") -> Path:
        """Write the log to Parquet atomically; return the path.

        The file appears at ``path`` complete or not at all: the data go to a
        temporary file in the same folder, which is renamed over ``path``.
        """
        import pyarrow.parquet as pq

        from invopt.io import atomic_write

        path = Path(path)
        table = self.to_table()
        atomic_write(path, lambda tmp: pq.write_table(table, tmp, compression=compression))
        return path

    @classmethod
    def read(cls, path: str | Path, validate: bool = True) -> Log:
        """Read a log written by :meth:`write` (and validate it, by default)."""
        import pyarrow.parquet as pq

        path = Path(path)
        meta = read_meta(path)
        try:
            table = pq.read_table(path)
        except Exception as exc:  # pyarrow raises several types for corrupt files
            raise LogSchemaError(
                f"cannot read {path} as Parquet: {exc}; is it a log written by invopt?",
                column=None,
            ) from exc
        log = cls(table.to_pandas(), meta)
        return log.validate() if validate else log


def read_meta(path: str | Path) -> LogMeta:
    """Read only the metadata of a Parquet log (no data)."""
    import pyarrow.parquet as pq

    path = Path(path)
    if not path.exists():
        raise LogSchemaError(f"log file {path} does not exist", column=None)
    try:
        schema = pq.read_schema(path)
    except Exception as exc:
        raise LogSchemaError(
            f"cannot read {path} as Parquet: {exc}; is it a log written by invopt? "
            "Foreign files go through `invopt import`",
            column=None,
        ) from exc
    raw = (schema.metadata or {}).get(_META_KEY)
    if raw is None:
        raise LogSchemaError(
            f"{path} is Parquet but carries no invopt metadata; convert it with "
            "`invopt import --format parquet --mapping MAP.toml`",
            column="invopt",
        )
    return LogMeta.from_json(raw)


def iter_batches(
    path: str | Path, columns: Sequence[str] | None = None, batch_size: int = 65536
) -> Iterator[pd.DataFrame]:
    """Yield a Parquet log in row batches, so memory does not grow with its length.

    Parameters
    ----------
    path : path
        Log file.
    columns : sequence of str, optional
        Columns to read (default: all).
    batch_size : int
        Rows per batch.
    """
    import pyarrow.parquet as pq

    pf = pq.ParquetFile(path)
    for batch in pf.iter_batches(batch_size=batch_size, columns=list(columns) if columns else None):
        yield batch.to_pandas()
