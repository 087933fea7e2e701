"""The Rerun recording: an offline ``.rrd`` with the robot animated, forces and plots.

:func:`write_recording` writes, on the timeline ``time`` (seconds of the log):

==============================  ===============================================
``/world/robot/<geometry>``     the robot's collision meshes (STL from the URDF,
                                static ``Asset3D``) with their world poses from
                                Pinocchio forward kinematics of the logged base
                                pose and joint angles (``Transform3D``), ~50 Hz
``/world/grf/<foot>``           logged ground-reaction force as an arrow at the
                                foot, 0.3 m per ``m g`` newtons
``/world/grf_reproduced/<f>``   the fitted policy's force, grey (when given)
``/world/feet``                 foot positions, coloured by contact
``/world/footholds``            touchdown points (static)
``/world/base_path``            base trajectory (static)
``/plots/forces/<trace>/<l>``   every line of ``data.forces`` (full rate)
``/plots/tracking/<trace>/<l>`` every line of ``data.tracking`` (full rate)
``/report/verdict``             the verdict text (static)
==============================  ===============================================

with a blueprint: the 3D view and the verdict on the left, tabs of time-series
views on the right. Entity names are the trace names and labels made path-safe
(:func:`slug`). :func:`recording_summary` reads a file back for verification.

Nothing from ``controllers`` is used: link poses are computed here, lazily, with
Pinocchio from the URDF of ``example-robot-data``.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from invopt.errors import RecordingError
from invopt.log import Log
from reports.data import ReportData, Trace
from reports.poses import ROBOT_URDFS, PoseError, Poses, link_poses, robot_urdf

__all__ = [
    "ROBOT_URDFS",
    "PoseError",
    "RecordingError",
    "RecordingSummary",
    "recording_summary",
    "robot_urdf",
    "slug",
    "write_recording",
]

TIMELINE = "time"
FLUSH_TIMEOUT_S = 120.0  # bound on encoding the recording in memory
_FOOT_COLORS = np.array([[230, 57, 70], [69, 123, 157], [244, 162, 97], [42, 157, 143]])


def slug(name: str) -> str:
    """Path-safe entity name: runs of characters other than ``[A-Za-z0-9_-]`` become ``_``.

    Examples
    --------
    >>> slug("FR f_z")
    'FR_f_z'
    """
    return re.sub(r"[^A-Za-z0-9_-]+", "_", str(name)).strip("_") or "unnamed"


def _unique_slugs(names: Sequence[str]) -> list[str]:
    out: list[str] = []
    for name in names:
        base = s = slug(name)
        k = 2
        while s in out:
            s, k = f"{base}_{k}", k + 1
        out.append(s)
    return out


def _frame_rows(t: np.ndarray, hz: float) -> np.ndarray:
    """Log rows closest to a grid of rate ``hz`` (every row when the log is slower)."""
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    stride = max(1, round(1.0 / (hz * dt)))
    return np.arange(0, len(t), stride)


def _log_robot(rec: Any, t: np.ndarray, poses: Poses) -> None:
    import rerun as rr

    times = [rr.TimeColumn(TIMELINE, duration=t)]
    for g, name in enumerate(poses.names):
        entity = f"/world/robot/{slug(name)}"
        rec.log(entity, rr.Asset3D(path=poses.meshes[g], albedo_factor=[0.75, 0.77, 0.8, 1.0]),
                static=True)
        scale = poses.scales[g]
        if not np.allclose(scale, 1.0):
            rec.log(entity, rr.Transform3D(scale=scale), static=True)
        rec.send_columns(entity, indexes=times, columns=rr.Transform3D.columns(
            translation=poses.translations[g], quaternion=poses.quaternions[g]))


def _log_contacts(
    rec: Any, log: Log, rows: np.ndarray, reproduced: np.ndarray | None = None
) -> None:
    import rerun as rr

    feet = log.field("foot_pos")
    contact = log.field("contact")
    mass = log.meta.mass or 15.0
    scale = 0.3 / (mass * 9.81)  # m g  ->  0.3 m arrow
    times = [rr.TimeColumn(TIMELINE, duration=log.t[rows])]
    n = len(rows)
    forces = [("grf", log.field("grf"), None)]
    if reproduced is not None:
        forces.append(("grf_reproduced", reproduced, np.array([120, 120, 120])))
    for i, foot in enumerate(log.meta.feet):
        color = _FOOT_COLORS[i % len(_FOOT_COLORS)]
        for group, grf, arrow_color in forces:
            c = color if arrow_color is None else arrow_color
            rec.send_columns(
                f"/world/{group}/{slug(foot)}", indexes=times,
                columns=rr.Arrows3D.columns(origins=feet[rows, i], vectors=grf[rows, i] * scale,
                                            colors=np.tile(c, (n, 1))).partition([1] * n))
        touch = np.flatnonzero(contact[1:, i] & ~contact[:-1, i]) + 1
        if contact[0, i]:
            touch = np.r_[0, touch]
        if len(touch):
            rec.log(f"/world/footholds/{slug(foot)}",
                    rr.Points3D(feet[touch, i], colors=color, radii=0.012), static=True)
    on = contact[rows]
    colors = np.where(on[..., None], np.array([20, 20, 20]), np.array([200, 200, 200]))
    rec.send_columns("/world/feet", indexes=times, columns=rr.Points3D.columns(
        positions=feet[rows].reshape(-1, 3), colors=colors.reshape(-1, 3),
        radii=np.full(n * feet.shape[1], 0.02)).partition([feet.shape[1]] * n))
    rec.log("/world/base_path", rr.LineStrips3D([log.field("base_pos")[rows]],
                                                colors=[[31, 78, 121]]), static=True)


def _trace_paths(group: str, traces: Sequence[Trace]) -> list[str]:
    """Entity path of each trace: ``/plots/<group>/<unique slug of its name>``."""
    return [f"/plots/{group}/{name}" for name in _unique_slugs([tr.name for tr in traces])]


def _log_traces(rec: Any, group: str, traces: Sequence[Trace]) -> None:
    import rerun as rr

    colors = ([20, 20, 20], [209, 73, 91], [46, 139, 87], [237, 174, 73], [106, 76, 147])
    for trace, base in zip(traces, _trace_paths(group, traces), strict=True):
        times = [rr.TimeColumn(TIMELINE, duration=trace.t)]
        labels = [label for label, _ in trace.lines]
        for k, ((label, y), leaf) in enumerate(zip(trace.lines, _unique_slugs(labels),
                                                   strict=True)):
            entity = f"{base}/{leaf}"
            rec.log(entity, rr.SeriesLines(names=label, colors=colors[k % len(colors)]),
                    static=True)
            rec.send_columns(entity, indexes=times, columns=rr.Scalars.columns(scalars=y))


def _blueprint(data: ReportData) -> Any:
    import rerun.blueprint as rrb

    forces = _trace_paths("forces", data.forces)
    tracking = _trace_paths("tracking", data.tracking)

    def tabs(paths: list[str], traces: Sequence[Trace], name: str) -> Any:
        views = [rrb.TimeSeriesView(origin=p, name=tr.name) for p, tr in
                 zip(paths, traces, strict=True)]
        return rrb.Tabs(*views, name=name)

    right = [tabs(p, tr, n) for p, tr, n in
             ((forces, data.forces, "forces"), (tracking, data.tracking, "tracking")) if p]
    left = rrb.Vertical(
        rrb.Spatial3DView(origin="/world", name="robot", line_grid=rrb.LineGrid3D(visible=True)),
        rrb.TextDocumentView(origin="/report/verdict", name="verdict"),
        row_shares=[4, 1],
    )
    layout = rrb.Horizontal(left, rrb.Vertical(*right), column_shares=[3, 2]) if right else left
    return rrb.Blueprint(layout, collapse_panels=False)


def write_recording(
    path: str | Path,
    data: ReportData,
    log: Log,
    *,
    urdf: str | Path | None = None,
    hz: float = 50.0,
    reproduced_grf: np.ndarray | None = None,
) -> Path:
    """Write the offline Rerun recording of a report (atomically).

    Parameters
    ----------
    path : path
        Output ``.rrd`` file.
    data : ReportData
        The report (its force and tracking traces become plots, its verdict a text).
    log : Log
        The run: base pose, joint angles, feet, contacts and forces animate the robot.
    urdf : path, optional
        The robot's URDF (default: the example-robot-data URDF of ``log.meta.robot``).
    hz : float
        Rate of the 3D animation (the log is subsampled to it; plots keep full rate).
    reproduced_grf : numpy.ndarray, optional
        Forces the fitted policy reproduces, shape ``(N, n_feet, 3)``, N; drawn as grey
        arrows ``/world/grf_reproduced/<foot>`` next to the logged ones.

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    RecordingError
        If ``hz`` is not positive, the log is empty, the URDF file is missing, or
        ``reproduced_grf`` has the wrong shape.
    PoseError
        If the log's joints are not joints of the URDF.

    A robot that is not one of :data:`ROBOT_URDFS` (and no ``urdf``) is recorded without
    its body: feet, forces, base path and plots, with a note in the verdict text.
    """
    from invopt.io import atomic_write as _atomic_write

    if not (isinstance(hz, int | float) and math.isfinite(hz) and hz > 0):
        raise RecordingError(f"hz: expected an animation rate > 0 Hz, found {hz!r}")
    if len(log) == 0:
        raise RecordingError("the log has no rows; record a run of at least one tick")
    if reproduced_grf is not None:
        reproduced_grf = np.asarray(reproduced_grf, dtype=float)
        expected = (len(log), len(log.meta.feet), 3)
        if reproduced_grf.shape != expected:
            raise RecordingError(
                f"reproduced_grf: expected shape {expected} like the log's grf, found "
                f"{reproduced_grf.shape}"
            )
    rows = _frame_rows(log.t, hz)
    poses = None  # a robot without a known URDF: forces, feet and plots without its model
    if urdf is not None or log.meta.robot in ROBOT_URDFS:
        urdf_path = Path(urdf) if urdf is not None else robot_urdf(log.meta.robot)
        if not urdf_path.is_file():
            raise RecordingError(f"URDF {urdf_path} does not exist; pass an existing file")
        poses = link_poses(log, rows, urdf_path)  # fails before anything is written
    path = Path(path)
    blob = _record(data, log, rows, poses, reproduced_grf)
    _atomic_write(path, lambda tmp: Path(tmp).write_bytes(blob))
    return path


def _record(
    data: ReportData, log: Log, rows: np.ndarray, poses: Poses | None,
    reproduced_grf: np.ndarray | None,
) -> bytes:
    """The recording's bytes (RRD), encoded in memory: Rerun's file sink blocks without
    bound on a full disk, so the file is written by :func:`invopt.outputs.atomic_write`,
    whose errors are one line."""
    import rerun as rr

    rec = rr.RecordingStream(f"invopt_{slug(data.controller)}")
    stream = rec.binary_stream()
    rec.send_blueprint(_blueprint(data), make_active=False, make_default=True)
    rec.log("/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    if poses is not None:
        _log_robot(rec, log.t[rows], poses)
    _log_contacts(rec, log, rows, reproduced_grf)
    _log_traces(rec, "forces", data.forces)
    _log_traces(rec, "tracking", data.tracking)
    note = [] if poses is not None else [
        f"(robot {log.meta.robot!r} has no known URDF ({', '.join(ROBOT_URDFS)}): its "
        "body is not drawn, only feet, forces and base path)", ""]
    text = "\n".join([data.title, f"controller: {data.controller}",
                      f"model: {data.model}; reward class: {data.reward_class}", "",
                      *note, *data.verdict])
    rec.log("/report/verdict", rr.TextDocument(text, media_type=rr.MediaType.TEXT), static=True)
    try:
        blob = stream.read(flush=True, flush_timeout_sec=FLUSH_TIMEOUT_S)
    except Exception as exc:  # Rerun raises its own error type on a timeout
        raise RecordingError(f"encoding the recording did not finish within "
                             f"{FLUSH_TIMEOUT_S:g} s ({exc})") from exc
    finally:
        rec.disconnect()
    return blob or b""


@dataclasses.dataclass(frozen=True)
class RecordingSummary:
    """What a recording holds.

    Attributes
    ----------
    entities : dict
        Entity path -> number of distinct time points on the ``time`` timeline
        (0 for static-only entities).
    static : frozenset of str
        Entities with static data.
    has_blueprint : bool
        Whether the file carries a blueprint.
    application_id : str
        Application id of the recording.
    views : tuple of (str, str)
        The blueprint's views as (kind, origin), e.g. ``("3D", "/world")``, sorted.
    """

    entities: dict[str, int]
    static: frozenset[str]
    has_blueprint: bool
    application_id: str
    views: tuple[tuple[str, str], ...] = ()


def recording_summary(path: str | Path) -> RecordingSummary:
    """Read a ``.rrd`` file back and summarise its entities and time points.

    Raises
    ------
    RecordingError
        If the file is missing or not a Rerun recording.
    """
    from rerun.chunk import RrdReader

    path = Path(path)
    if not path.is_file():
        raise RecordingError(f"recording {path} does not exist; write it with write_recording")
    try:
        reader = RrdReader(path)
        recordings = reader.recordings()
    except Exception as exc:  # the reader raises several types on a corrupt file
        raise RecordingError(f"cannot read {path} as a Rerun recording: {exc}") from exc
    if not recordings:
        raise RecordingError(f"{path} holds no recording (only {reader.blueprints()})")
    times: dict[str, set[int]] = {}
    static: set[str] = set()
    for chunk in reader.stream(store=recordings[0]):
        entity = chunk.entity_path
        seen = times.setdefault(entity, set())
        if chunk.is_static:
            static.add(entity)
            continue
        if TIMELINE in chunk.timeline_names:
            batch = chunk.to_record_batch()
            column = batch.column(batch.schema.get_field_index(TIMELINE))
            seen.update(column.cast("int64").to_numpy(zero_copy_only=False).tolist())
    blueprints = reader.blueprints()
    return RecordingSummary(
        entities={e: len(v) for e, v in times.items()},
        static=frozenset(static),
        has_blueprint=bool(blueprints),
        application_id=recordings[0].application_id,
        views=_views(reader, blueprints[0]) if blueprints else (),
    )


def _views(reader: Any, blueprint: Any) -> tuple[tuple[str, str], ...]:
    """(kind, origin) of every view of a blueprint store."""
    kind_col, origin_col = "ViewBlueprint:class_identifier", "ViewBlueprint:space_origin"
    views = []
    for chunk in reader.stream(store=blueprint):
        batch = chunk.to_record_batch()
        names = batch.schema.names
        if kind_col in names and origin_col in names:
            kinds = batch.column(names.index(kind_col)).to_pylist()
            origins = batch.column(names.index(origin_col)).to_pylist()
            views.extend((k[0], o[0]) for k, o in zip(kinds, origins, strict=True) if k and o)
    return tuple(sorted(views))
