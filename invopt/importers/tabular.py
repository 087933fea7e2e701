"""CSV and Parquet logs with a column mapping (reader and writer).

Without a mapping file the columns must carry the Log's own names
(``t``, ``base_pos.x``, ``q.FR_hip_joint``, ``grf.FR.z`` ...; see
:mod:`invopt.log`), and the joint names are read from the ``q.`` columns. With
one, each field's ``columns`` or ``template`` names the source columns, and
``unit``, ``scale``, ``order`` and ``frame`` state the conversion to the Log
(:mod:`invopt.importers.mapping`). The writer applies the inverse conversion,
so ``write_tabular`` then ``read_tabular`` with the same mapping is the identity
(bit-exact: CSV floats are written with 17 significant digits). Numeric extra
columns (``ctrl.``, ``sim.``) pass through both ways under their own names.
"""

from __future__ import annotations

import dataclasses
import itertools
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from invopt.errors import ConfigError, ImportFormatError
from invopt.importers.assemble import Raw, build_log, embedded_meta
from invopt.importers.mapping import FieldSpec, ImportMapping, fill_template
from invopt.importers.robots import FEET
from invopt.io import atomic_write
from invopt.log import EXTRA_PREFIXES, FIELDS, Log, LogMeta
from invopt.rotations import quat_to_rot

__all__ = ["column_names", "read_tabular", "stream_tabular", "write_tabular"]

_META_KEY = b"invopt_meta"  # Parquet schema metadata: the embedded metadata (JSON)


def _default_spec(field: str) -> FieldSpec:
    kind, axes = FIELDS[field]
    if kind == "scalar":
        return FieldSpec(columns=(field,))
    if kind == "base":
        return FieldSpec(template=f"{field}.{{axis}}")
    if kind == "joint":
        return FieldSpec(template=f"{field}.{{joint}}")
    return FieldSpec(template=f"{field}.{{foot}}.{{axis}}" if axes else f"{field}.{{foot}}")


def column_names(
    field: str, spec: FieldSpec, joints: Sequence[str], feet: Sequence[str]
) -> list[str]:
    """Source column names of ``field`` in component order (quaternion: the spec's order)."""
    if spec.columns:
        return list(spec.columns)
    if spec.template is None:
        raise ImportFormatError(f"mapping: fields.{field} needs 'columns' or 'template'")
    kind, axes = FIELDS[field]
    if field == "base_quat":
        axes = tuple(spec.order)
    fill = spec.template
    try:
        if kind == "scalar":
            return [fill_template(fill)]
        if kind == "base":
            return [fill_template(fill, axis=a) for a in axes]
        if kind == "joint":
            return [fill_template(fill, joint=j) for j in joints]
        if axes:
            return [fill_template(fill, foot=f, axis=a) for f in feet for a in axes]
        return [fill_template(fill, foot=f) for f in feet]
    except ConfigError as exc:
        raise ImportFormatError(f"mapping: fields.{field}.{exc}") from None


def _check_distinct(path: Path, names: dict[str, list[str]]) -> None:
    """Refuse a source column mapped to two fields or components (e.g. the time column
    reused as a field): the import would silently duplicate it."""
    seen: dict[str, str] = {}
    for field, cols in names.items():
        for col in cols:
            if col in seen:
                where = (f"twice in fields.{field}" if seen[col] == field else
                         f"to both fields.{seen[col]} and fields.{field}")
                raise ImportFormatError(
                    f"{path}: column {col!r} is mapped {where}; map each source column to "
                    "one field component (fix the mapping file)")
            seen[col] = field


def _specs(mapping: ImportMapping) -> dict[str, tuple[FieldSpec, bool, tuple[str, ...]]]:
    """Field -> (spec, given explicitly, foot labels)."""
    out = {}
    for field in FIELDS:
        spec = getattr(mapping.fields, field, None)
        if spec is None:
            out[field] = (_default_spec(field), False, FEET)
        else:
            out[field] = (spec, True, mapping.joints.feet)
    return out


def _infer_joints(columns: Sequence[str], spec: FieldSpec, file: Path) -> tuple[str, ...]:
    if spec.template is None or "{joint}" not in spec.template:
        raise ImportFormatError(
            f"{file}: cannot tell the joint names; list them in the mapping as [joints] names"
        )
    head, _, tail = spec.template.partition("{joint}")
    pattern = re.compile(re.escape(head) + "(.+)" + re.escape(tail) + "$")
    names = tuple(m.group(1) for c in columns if (m := pattern.match(c)))
    if not names:
        raise ImportFormatError(
            f"{file}: no column matches the joint-position pattern {spec.template!r}; "
            "name the columns like the Log (q.<joint>) or give a mapping file with fields.q"
        )
    return names


def _read_frame(path: Path, fmt: str):
    """(frame, embedded metadata JSON or None)."""
    import pandas as pd

    try:
        if fmt == "csv":
            return pd.read_csv(path, engine="c", low_memory=False), None
        import pyarrow.parquet as pq

        table = pq.read_table(path)
        meta = (table.schema.metadata or {}).get(_META_KEY)
        return table.to_pandas(), meta.decode("utf-8", "replace") if meta else None
    except Exception as exc:  # pandas/pyarrow raise many types on corrupt files
        raise ImportFormatError(
            f"{path}: cannot read as {fmt.upper()} ({type(exc).__name__}: {exc}); check that "
            f"the file is a complete {fmt.upper()} file"
        ) from exc


@dataclasses.dataclass(frozen=True)
class _Plan:
    """Which source columns make which field (from the header and the mapping)."""

    joints: tuple[str, ...]
    columns: dict[str, list[str]]  # field -> source columns (present fields only)
    specs: dict[str, FieldSpec]
    body: frozenset[str]
    n_columns: int


def _plan(path: Path, fmt: str, header: list[str], mapping: ImportMapping) -> _Plan:
    specs = _specs(mapping)
    joints = mapping.joints.names or _infer_joints(header, specs["q"][0], path)
    present = set(header)
    names = {field: column_names(field, spec, joints, feet)
             for field, (spec, _, feet) in specs.items()}
    _check_distinct(path, {f: c for f, c in names.items()
                           if specs[f][1] or all(x in present for x in c)})
    columns, body = {}, set()
    for field, (spec, explicit, _) in specs.items():
        cols = names[field]
        absent = [c for c in cols if c not in present]
        if (absent and (explicit or field in ("t", "q"))) or 0 < len(absent) < len(cols):
            raise ImportFormatError(
                f"{path}: field {field!r} needs columns {absent[:6]} which the {fmt} file lacks; "
                "rename the columns or fix the mapping file"
            )
        if absent:
            continue
        columns[field] = cols
        if spec.frame == "body":
            body.add(field)
    return _Plan(tuple(joints), columns, {f: s for f, (s, _, _) in specs.items()},
                 frozenset(body), len(header))


def _raw(path: Path, fmt: str, frame, plan: _Plan, meta_json: str | None) -> Raw:
    """What a reader decoded from the rows of ``frame``."""
    fields = {field: _values(frame, cols, field, plan.specs[field], path)
              for field, cols in plan.columns.items()}
    t = fields.pop("t")
    extras = {c: frame[c].to_numpy() for c in frame.columns
              if c.startswith(EXTRA_PREFIXES) and frame[c].dtype.kind in "biuf"}  # fmt: skip
    return Raw(path, fmt, t, fields, plan.joints, set(plan.body), commands_grf="grf" in fields,
               extra={"columns": plan.n_columns}, meta_json=meta_json, columns=extras)


def read_tabular(
    path: str | Path, fmt: str, mapping: ImportMapping, robot: str | None = None
) -> Log:
    """Import a CSV (``fmt="csv"``) or Parquet (``fmt="parquet"``) file as a Log.

    Raises
    ------
    ImportFormatError
        On an unreadable file, missing or non-numeric columns, or unmatched joints.
    """
    path = Path(path)
    frame, meta_json = _read_frame(path, fmt)
    if len(frame) == 0:
        raise ImportFormatError(f"{path}: the {fmt} file has no rows; export a non-empty log")
    plan = _plan(path, fmt, list(frame.columns), mapping)
    return build_log(_raw(path, fmt, frame, plan, meta_json), mapping, robot)


def _batches(path: Path, fmt: str, batch_size: int):
    """(frames of ``batch_size`` rows, embedded metadata JSON or None), read lazily."""
    import pandas as pd

    if fmt == "csv":
        return pd.read_csv(path, engine="c", chunksize=batch_size), None
    import pyarrow.parquet as pq

    pf = pq.ParquetFile(path, pre_buffer=False)
    meta = (pf.schema_arrow.metadata or {}).get(_META_KEY)
    frames = (b.to_pandas() for b in pf.iter_batches(batch_size=batch_size))
    return frames, meta.decode("utf-8", "replace") if meta else None


def _time_column(path: Path, fmt: str, mapping: ImportMapping) -> np.ndarray:
    """The time column alone, SI (first pass: the measured rate needs all of it)."""
    spec = _specs(mapping)["t"][0]
    col = column_names("t", spec, (), ())[0]
    try:
        if fmt == "csv":
            import pandas as pd

            t = pd.read_csv(path, engine="c", usecols=[col])[col].to_numpy(np.float64)
        else:
            import pyarrow.parquet as pq

            t = pq.read_table(path, columns=[col]).column(0).to_numpy().astype(np.float64)
    except (KeyError, ValueError) as exc:
        raise ImportFormatError(f"{path}: field 't' needs column {col!r} ({exc}); rename the "
                                "column or fix the mapping file") from None
    return t * spec.factor


def stream_tabular(path: str | Path, fmt: str, mapping: ImportMapping, out: str | Path,
                   robot: str | None = None, batch_size: int = 16384) -> tuple[int, LogMeta]:
    """Import a CSV or Parquet file straight into the Parquet log ``out``, ``batch_size``
    rows at a time, so that memory does not grow with the file; the same log as
    ``read_tabular(...).write(out)`` (every batch validated, time increasing across
    batches). Returns the number of rows and the metadata.

    Raises
    ------
    ImportFormatError
        As :func:`read_tabular`, naming the rows of the batch at fault.
    """
    import pyarrow.parquet as pq

    from invopt.importers.assemble import measured_rate
    from invopt.io import atomic_write

    path = Path(path)
    try:
        rate = measured_rate(_time_column(path, fmt, mapping))
        frames, meta_json = _batches(path, fmt, batch_size)
        first = next(iter(frames), None)
    except ImportFormatError:
        raise
    except Exception as exc:  # pandas/pyarrow raise many types on corrupt files
        raise ImportFormatError(
            f"{path}: cannot read as {fmt.upper()} ({type(exc).__name__}: {exc}); check that "
            f"the file is a complete {fmt.upper()} file") from exc
    if first is None or len(first) == 0:
        raise ImportFormatError(f"{path}: the {fmt} file has no rows; export a non-empty log")
    plan = _plan(path, fmt, list(first.columns), mapping)
    state: dict = {"rows": 0, "meta": None}

    def write(tmp: str) -> None:
        writer, last_t = None, -np.inf
        try:
            for frame in itertools.chain([first], frames):
                if len(frame) == 0:
                    continue
                start = state["rows"]
                try:
                    log = build_log(_raw(path, fmt, frame, plan, meta_json), mapping, robot)
                except ImportFormatError as exc:
                    raise ImportFormatError(f"{exc} (in rows {start} to "
                                            f"{start + len(frame) - 1} of the file)") from None
                if not log.t[0] > last_t:
                    raise ImportFormatError(
                        f"{path}: column 't' is not strictly increasing at row {start} "
                        f"({last_t} then {log.t[0]}); sort the rows and drop duplicate stamps")
                last_t = float(log.t[-1])
                if writer is None:
                    meta = log.meta if rate is None or not _rate_measured(log, meta_json,
                                                                          mapping) else \
                        dataclasses.replace(log.meta, control_hz=rate)
                    state["meta"] = meta
                    table = Log(log.frame, meta).to_table()
                    writer = pq.ParquetWriter(tmp, table.schema, compression="zstd")
                else:
                    table = Log(log.frame, state["meta"]).to_table().cast(writer.schema)
                writer.write_table(table)
                state["rows"] += len(frame)
        except ImportFormatError:
            raise
        except (ValueError, TypeError) as exc:  # a later chunk that does not parse alike
            raise ImportFormatError(f"{path}: rows from {state['rows']} on do not read like the "
                                    f"first ones ({type(exc).__name__}: {exc}); check that the "
                                    "file is complete and consistent") from None
        finally:
            if writer is not None:
                writer.close()

    atomic_write(out, write)
    return state["rows"], state["meta"]


def _rate_measured(log: Log, meta_json: str | None, mapping: ImportMapping) -> bool:
    """Whether the log's control rate is the measured one (not embedded or mapped)."""
    if mapping.control_hz is not None:
        return False
    if meta_json:
        import json

        try:
            return json.loads(meta_json).get("control_hz") is None
        except (ValueError, AttributeError):
            return True
    return True


def _values(frame, cols: list[str], field: str, spec: FieldSpec, path: Path) -> np.ndarray:
    kind, axes = FIELDS[field]
    block = frame[cols]
    if field == "contact":
        arr = block.to_numpy()
        if arr.dtype != bool:
            if arr.dtype.kind not in "iuf":
                raise ImportFormatError(
                    f"{path}: the contact columns hold missing or non-boolean values (is the "
                    "file truncated?); they must be true/false or 0/1"
                )
            arr = arr != 0
        return arr
    bad = [c for c, d in zip(cols, block.dtypes, strict=True) if d.kind not in "iuf"]
    if bad:
        raise ImportFormatError(
            f"{path}: column {bad[0]!r} of field {field!r} is not numeric (dtype "
            f"{block[bad[0]].dtype}); fix the file or map another column"
        )
    arr = block.to_numpy(dtype=np.float64)
    if spec.factor != 1.0:
        arr = arr * spec.factor
    if field == "base_quat" and spec.order == "xyzw":
        arr = arr[:, [3, 0, 1, 2]]
    if kind == "scalar":
        return arr[:, 0]
    if kind == "foot" and axes:
        return arr.reshape(len(arr), -1, len(axes))
    return arr


def write_tabular(
    log: Log, path: str | Path, fmt: str, mapping: ImportMapping | None = None
) -> Path:
    """Export ``log`` to CSV or Parquet with the inverse of ``mapping``'s conversions.

    The file is written atomically. Joint columns use the source names
    (the inverse of ``[joints.rename]``); velocities with ``frame = "body"`` are
    rotated :math:`v_b = R^T v_w`.
    """
    import pandas as pd

    path, mapping = Path(path), mapping or ImportMapping()
    inverse = {v: k for k, v in mapping.rename.items()}
    joints = [inverse.get(j, j) for j in log.meta.joint_names]
    rot = quat_to_rot(log.field("base_quat"))
    data: dict[str, np.ndarray] = {}
    for field, (spec, _, feet) in _specs(mapping).items():
        if not log.has(field):
            continue
        arr = log.field(field)
        if spec.frame == "body":
            arr = np.einsum("nji,nj->ni", rot, arr)
        if field == "base_quat" and spec.order == "xyzw":
            arr = arr[:, [1, 2, 3, 0]]
        if field != "contact" and spec.factor != 1.0:
            arr = arr / spec.factor
        flat = arr.reshape(len(arr), -1)
        for i, col in enumerate(column_names(field, spec, joints, feet)):
            data[col] = flat[:, i]
    for col in log.frame.columns:  # numeric controller/simulator extras pass through
        if col.startswith(EXTRA_PREFIXES) and log.frame[col].dtype.kind in "biuf":
            data[col] = log.frame[col].to_numpy()
    frame = pd.DataFrame(data)
    if fmt == "csv":
        atomic_write(path, lambda tmp: frame.to_csv(tmp, index=False, float_format="%.17g"))
    else:
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.Table.from_pandas(frame, preserve_index=False)
        table = table.replace_schema_metadata({_META_KEY: embedded_meta(log).encode()})
        atomic_write(path, lambda tmp: pq.write_table(table, tmp, compression="zstd"))
    return path
