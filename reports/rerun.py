"""The Rerun recording: an offline ``.rrd`` with the robot animated, forces and plots.

:func:`write_recording` writes, on the timeline ``time`` (seconds of the log):

==============================  ===============================================
``/world/robot/<geometry>``     the robot's collision meshes (STL from the URDF,
                                static ``Asset3D``) with their world poses from
                                Pinocchio forward kinematics of the logged base
                                pose and joint angles (``Transform3D``), ~50 Hz
``/world/grf/<foot>``           logged ground-reaction force as an arrow at the
                                foot, ``1 / (m g)`` of body length per newton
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

from invopt.errors import InvoptError, UnknownNameError
from invopt.log import Log
from reports.data import ReportData, Trace

__all__ = [
    "ROBOT_URDFS",
    "RecordingError",
    "RecordingSummary",
    "recording_summary",
    "robot_urdf",
    "slug",
    "write_recording",
]

#: Robot name -> URDF path inside example-robot-data's ``robots`` folder.
ROBOT_URDFS = {
    "go2": "go2_description/urdf/go2.urdf",
    "go1": "go1_description/urdf/go1.urdf",
    "a1": "a1_description/urdf/a1.urdf",
}
TIMELINE = "time"
_FOOT_COLORS = np.array([[230, 57, 70], [69, 123, 157], [244, 162, 97], [42, 157, 143]])


class RecordingError(InvoptError, ValueError):
    """A recording cannot be written or read (names the cause and the fix)."""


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


def _robots_dir() -> Path:
    from importlib import metadata

    for f in metadata.files("example-robot-data") or ():
        if str(f).endswith("robots/go2_description/urdf/go2.urdf"):
            return Path(f.locate()).parents[2]
    raise RecordingError(
        "example-robot-data has no robots folder; reinstall it with `pip install "
        "example-robot-data`"
    )


def robot_urdf(robot: str) -> Path:
    """URDF of a known robot (see :data:`ROBOT_URDFS`) in example-robot-data."""
    if robot not in ROBOT_URDFS:
        raise UnknownNameError("robot (for the recording; pass urdf=PATH)", robot, ROBOT_URDFS)
    return _robots_dir() / ROBOT_URDFS[robot]


@dataclasses.dataclass(frozen=True)
class _Poses:
    names: list[str]
    meshes: list[Path]
    scales: list[np.ndarray]
    translations: np.ndarray  # (G, F, 3)
    quaternions: np.ndarray  # (G, F, 4), xyzw


def _link_poses(log: Log, rows: np.ndarray, urdf: Path) -> _Poses:
    """World poses of every collision geometry at ``rows`` of the log (Pinocchio FK).

    The configuration is ``q = (base_pos, base_quat as xyzw, joint angles)`` with
    a free-flyer root; each geometry's pose is ``oMg = oMi(parent) * iMg``.
    """
    import pinocchio as pin

    share = urdf.parents[4] if urdf.parents[2].name == "robots" else urdf.parent
    model, cmodel, _ = pin.buildModelsFromUrdf(
        str(urdf), package_dirs=[str(share)], root_joint=pin.JointModelFreeFlyer()
    )
    idx = []
    missing = []
    for name in log.meta.joint_names:
        if not model.existJointName(name):
            missing.append(name)
            continue
        idx.append(model.joints[model.getJointId(name)].idx_q)
    if missing:
        raise RecordingError(
            f"log joints {missing[:4]} are not joints of {urdf.name} (which has "
            f"{list(model.names)[2:6]}...); pass the robot's own URDF with urdf=PATH"
        )
    data, gdata = model.createData(), pin.GeometryData(cmodel)
    pos, quat, qj = log.field("base_pos"), log.field("base_quat"), log.field("q")
    geoms = list(cmodel.geometryObjects)
    trans = np.empty((len(geoms), len(rows), 3))
    quats = np.empty((len(geoms), len(rows), 4))
    q = pin.neutral(model)
    for k, r in enumerate(rows):
        q[:3] = pos[r]
        w, x, y, z = quat[r] / np.linalg.norm(quat[r])
        q[3:7] = (x, y, z, w)
        q[idx] = qj[r]
        pin.forwardKinematics(model, data, q)
        pin.updateGeometryPlacements(model, data, cmodel, gdata)
        for g, placement in enumerate(gdata.oMg):
            trans[g, k] = placement.translation
            quats[g, k] = pin.Quaternion(placement.rotation).coeffs()  # x, y, z, w
    return _Poses(
        names=[g.name for g in geoms],
        meshes=[Path(g.meshPath) for g in geoms],
        scales=[np.asarray(g.meshScale, dtype=float) for g in geoms],
        translations=trans,
        quaternions=quats,
    )


def _frame_rows(t: np.ndarray, hz: float) -> np.ndarray:
    """Log rows closest to a grid of rate ``hz`` (every row when the log is slower)."""
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    stride = max(1, round(1.0 / (hz * dt)))
    return np.arange(0, len(t), stride)


def _log_robot(rec: Any, log: Log, rows: np.ndarray, urdf: Path) -> None:
    import rerun as rr

    poses = _link_poses(log, rows, urdf)
    times = [rr.TimeColumn(TIMELINE, duration=log.t[rows])]
    for g, name in enumerate(poses.names):
        entity = f"/world/robot/{slug(name)}"
        rec.log(entity, rr.Asset3D(path=poses.meshes[g], albedo_factor=[0.75, 0.77, 0.8, 1.0]),
                static=True)
        scale = poses.scales[g]
        if not np.allclose(scale, 1.0):
            rec.log(entity, rr.Transform3D(scale=scale), static=True)
        rec.send_columns(entity, indexes=times, columns=rr.Transform3D.columns(
            translation=poses.translations[g], quaternion=poses.quaternions[g]))


def _log_contacts(rec: Any, log: Log, rows: np.ndarray) -> None:
    import rerun as rr

    feet = log.field("foot_pos")
    contact = log.field("contact")
    grf = log.field("grf")
    mass = log.meta.mass or 15.0
    scale = 0.3 / (mass * 9.81)  # m g  ->  0.3 m arrow
    times = [rr.TimeColumn(TIMELINE, duration=log.t[rows])]
    n = len(rows)
    for i, foot in enumerate(log.meta.feet):
        color = _FOOT_COLORS[i % len(_FOOT_COLORS)]
        rec.send_columns(
            f"/world/grf/{slug(foot)}", indexes=times,
            columns=rr.Arrows3D.columns(origins=feet[rows, i], vectors=grf[rows, i] * scale,
                                        colors=np.tile(color, (n, 1))).partition([1] * n))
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


def _log_traces(rec: Any, group: str, traces: Sequence[Trace]) -> list[str]:
    import rerun as rr

    colors = ([20, 20, 20], [209, 73, 91], [46, 139, 87], [237, 174, 73], [106, 76, 147])
    paths = []
    for trace, name in zip(traces, _unique_slugs([tr.name for tr in traces]), strict=True):
        base = f"/plots/{group}/{name}"
        times = [rr.TimeColumn(TIMELINE, duration=trace.t)]
        labels = [label for label, _ in trace.lines]
        for k, ((label, y), leaf) in enumerate(zip(trace.lines, _unique_slugs(labels),
                                                   strict=True)):
            entity = f"{base}/{leaf}"
            rec.log(entity, rr.SeriesLines(names=label, colors=colors[k % len(colors)]),
                    static=True)
            rec.send_columns(entity, indexes=times, columns=rr.Scalars.columns(scalars=y))
        paths.append(base)
    return paths


def _blueprint(data: ReportData, forces: list[str], tracking: list[str]) -> Any:
    import rerun.blueprint as rrb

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

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    RecordingError
        If ``hz`` is not positive, the log is empty, or its joints are not the URDF's.
    UnknownNameError
        If no URDF is given and the robot is not one of :data:`ROBOT_URDFS`.
    """
    from invopt.log import _atomic_write

    if not (isinstance(hz, int | float) and math.isfinite(hz) and hz > 0):
        raise RecordingError(f"hz: expected an animation rate > 0 Hz, found {hz!r}")
    if len(log) == 0:
        raise RecordingError("the log has no rows; record a run of at least one tick")
    urdf_path = Path(urdf) if urdf is not None else robot_urdf(log.meta.robot)
    if not urdf_path.is_file():
        raise RecordingError(f"URDF {urdf_path} does not exist; pass an existing file")
    rows = _frame_rows(log.t, hz)
    path = Path(path)

    def write(tmp: str) -> None:
        import rerun as rr

        rec = rr.RecordingStream(f"invopt_{slug(data.controller)}")
        forces_paths = [f"/plots/forces/{s}" for s in _unique_slugs([t.name for t in data.forces])]
        tracking_paths = [
            f"/plots/tracking/{s}" for s in _unique_slugs([t.name for t in data.tracking])
        ]
        rec.save(tmp, default_blueprint=_blueprint(data, forces_paths, tracking_paths))
        rec.log("/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        _log_robot(rec, log, rows, urdf_path)
        _log_contacts(rec, log, rows)
        _log_traces(rec, "forces", data.forces)
        _log_traces(rec, "tracking", data.tracking)
        text = "\n".join([data.title, f"controller: {data.controller}",
                          f"model: {data.model}; reward class: {data.reward_class}", "",
                          *data.verdict])
        rec.log("/report/verdict", rr.TextDocument(text, media_type=rr.MediaType.TEXT),
                static=True)
        rec.flush()
        rec.disconnect()

    _atomic_write(path, write)
    return path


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
    """

    entities: dict[str, int]
    static: frozenset[str]
    has_blueprint: bool
    application_id: str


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
    return RecordingSummary(
        entities={e: len(v) for e, v in times.items()},
        static=frozenset(static),
        has_blueprint=bool(reader.blueprints()),
        application_id=recordings[0].application_id,
    )
