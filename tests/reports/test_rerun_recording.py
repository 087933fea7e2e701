"""The Rerun recording: read back, entity paths, time points, and link poses vs an oracle."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from conftest import FEET, make_trot_log
from scipy.spatial.transform import Rotation

from invopt.log import Log
from reports.rerun import (
    PoseError,
    RecordingError,
    recording_summary,
    robot_urdf,
    slug,
    write_recording,
)

GEOMETRIES = ("base_0", "FR_thigh_0", "FR_calf_0", "FR_calf_1", "FR_foot_0", "RL_hip_0")


@pytest.fixture(scope="module")
def recording(tmp_path_factory, trot_log, example_report_data) -> Path:
    path = tmp_path_factory.mktemp("rrd") / "recording.rrd"
    return write_recording(path, example_report_data, trot_log)


def test_recording_reads_back_with_entities_time_points_and_blueprint(recording, trot_log):
    summary = recording_summary(recording)
    assert summary.has_blueprint and summary.application_id == "invopt_mpc"
    n = len(trot_log)  # 1000 ticks at 500 Hz -> 100 frames at 50 Hz
    frames = 100
    for g in GEOMETRIES:
        entity = f"/world/robot/{g}"
        assert summary.entities[entity] == frames and entity in summary.static  # mesh static
    for foot in FEET:
        assert summary.entities[f"/world/grf/{foot}"] == frames
        assert f"/world/footholds/{foot}" in summary.static
    assert summary.entities["/world/feet"] == frames
    for foot in FEET:
        for label in ("logged", "reproduced"):
            assert summary.entities[f"/plots/forces/{foot}_f_z/{label}"] == n
    for name in ("forward_velocity", "height"):
        for label in ("commanded", "measured"):
            assert summary.entities[f"/plots/tracking/{name}/{label}"] == n
    assert {"/report/verdict", "/world/base_path"} <= summary.static
    # the blueprint: a 3D view of /world, the verdict, one time-series view per trace
    assert ("3D", "/world") in summary.views
    assert ("TextDocument", "/report/verdict") in summary.views
    series = {origin for kind, origin in summary.views if kind == "TimeSeries"}
    assert series == {f"/plots/forces/{f}_f_z" for f in FEET} | {
        "/plots/tracking/forward_velocity", "/plots/tracking/height"}
    assert sorted(p.name for p in recording.parent.iterdir()) == ["recording.rrd"]


def _chunks(path: Path, entity: str):
    from rerun.chunk import RrdReader

    return [c.to_record_batch() for c in RrdReader(path).stream() if c.entity_path == entity]


def _column(batches, name: str) -> np.ndarray:
    rows = []
    for b in batches:
        if name in b.schema.names:
            rows.extend(b.column(b.schema.names.index(name)).to_pylist())
    return np.array([r[0] for r in rows], dtype=float)


def test_meshes_are_the_urdf_collision_stl_files(recording):
    urdf = robot_urdf("go2")
    stl = urdf.parents[1] / "collisions" / "foot_convex.stl"
    batches = _chunks(recording, "/world/robot/FR_foot_0")
    blob = next(b for b in batches if "Asset3D:blob" in b.schema.names)
    data = blob.column(blob.schema.names.index("Asset3D:blob")).to_pylist()[0][0]
    assert bytes(data) == stl.read_bytes()


def _chain(tree, joints, q):
    """World-from-link transform by composing rerun's own URDF joint transforms."""
    R, p = np.eye(3), np.zeros(3)
    for name, value in zip(joints, q, strict=True):
        tf = tree.get_joint_by_name(name).compute_transform(value)
        t = np.asarray(tf.translation.as_arrow_array().to_pylist()[0])
        xyzw = np.asarray(tf.quaternion.as_arrow_array().to_pylist()[0])
        r = Rotation.from_quat(xyzw).as_matrix()
        p, R = p + R @ t, R @ r
    return R, p


def test_link_poses_agree_with_rerun_urdf_kinematics(recording, trot_log):
    """Oracle: rerun's Rust URDF parser composed by hand vs Pinocchio's forward kinematics."""
    import rerun as rr

    tree = rr.urdf.UrdfTree.from_file_path(robot_urdf("go2"))
    joints = ("FR_hip_joint", "FR_thigh_joint", "FR_calf_joint", "FR_foot_joint")
    batches = _chunks(recording, "/world/robot/FR_foot_0")
    trans = np.array([r for b in batches if "Transform3D:translation" in b.schema.names
                      for r in b.column(b.schema.names.index("Transform3D:translation"))
                      .to_pylist()]).reshape(-1, 3)
    quats = np.array([r for b in batches if "Transform3D:quaternion" in b.schema.names
                      for r in b.column(b.schema.names.index("Transform3D:quaternion"))
                      .to_pylist()]).reshape(-1, 4)
    assert trans.shape == (100, 3)
    q = trot_log.field("q")
    col = [trot_log.meta.joint_names.index(j) for j in joints[:3]]
    base_p, base_q = trot_log.field("base_pos"), trot_log.field("base_quat")
    for k in (0, 37, 99):
        row = 10 * k
        R_b = Rotation.from_quat(base_q[row], scalar_first=True).as_matrix()
        R_l, p_l = _chain(tree, joints, [*q[row, col], 0.0])
        np.testing.assert_allclose(trans[k], base_p[row] + R_b @ p_l, atol=1e-5)
        R_rec = Rotation.from_quat(quats[k]).as_matrix()
        np.testing.assert_allclose(R_rec, R_b @ R_l, atol=1e-5)


def test_grf_arrows_start_at_the_feet_and_scale_with_the_force(recording, trot_log):
    batches = _chunks(recording, "/world/grf/FR")
    vectors = np.array([r[0] for b in batches for r in
                        b.column(b.schema.names.index("Arrows3D:vectors")).to_pylist()])
    origins = np.array([r[0] for b in batches for r in
                        b.column(b.schema.names.index("Arrows3D:origins")).to_pylist()])
    rows = np.arange(0, len(trot_log), 10)
    grf, feet = trot_log.field("grf")[rows, 0], trot_log.field("foot_pos")[rows, 0]
    np.testing.assert_allclose(origins, feet, atol=1e-6)
    np.testing.assert_allclose(vectors, grf * 0.3 / (15.0 * 9.81), atol=1e-6)


def test_animation_rate_follows_hz(tmp_path: Path, example_report_data):
    log = make_trot_log(duration=1.0, hz=500.0)
    data = dataclasses.replace(example_report_data, forces=(), tracking=())
    summary = recording_summary(write_recording(tmp_path / "r.rrd", data, log, hz=25.0))
    assert summary.entities["/world/robot/base_0"] == 25  # every 20th of 500 ticks
    assert not any(e.startswith("/plots") for e in summary.entities)


def test_slug_makes_names_path_safe():
    assert slug("FR f_z") == "FR_f_z" and slug("<script>") == "script" and slug("//") == "unnamed"


@pytest.mark.parametrize("hz", [0.0, -5.0, float("nan")])
def test_bad_rate_is_refused(tmp_path, trot_log, example_report_data, hz):
    with pytest.raises(RecordingError, match="expected an animation rate > 0 Hz"):
        write_recording(tmp_path / "r.rrd", example_report_data, trot_log, hz=hz)


def test_unknown_robot_is_recorded_without_its_body(tmp_path, trot_log, example_report_data):
    """A robot without a known URDF (an imported log of another robot) still gets its
    recording (feet, forces, plots), with a note; a URDF given that does not exist is
    refused."""
    log = Log(trot_log.frame, dataclasses.replace(trot_log.meta, robot="spot"))
    summary = recording_summary(write_recording(tmp_path / "r.rrd", example_report_data, log))
    assert not [e for e in summary.entities if e.startswith("/world/robot")]
    assert "/world/grf/FR" in summary.entities and "/world/feet" in summary.entities
    with pytest.raises(RecordingError, match="does not exist"):
        write_recording(tmp_path / "r.rrd", example_report_data, log, urdf=tmp_path / "x.urdf")


def test_joints_not_in_the_urdf_are_named(tmp_path, trot_log, example_report_data):
    names = tuple(j.replace("_joint", "") for j in trot_log.meta.joint_names)
    frame = trot_log.frame.rename(columns=lambda c: c.replace("_joint", ""))
    log = Log(frame, dataclasses.replace(trot_log.meta, joint_names=names))
    with pytest.raises(PoseError, match=r"log joints \['FR_hip', .* pass the robot's own"):
        write_recording(tmp_path / "r.rrd", example_report_data, log)
    assert not list(tmp_path.iterdir())  # nothing half-written


def test_empty_log_is_refused(tmp_path, trot_log, example_report_data):
    log = Log(trot_log.frame.iloc[:0], trot_log.meta)
    with pytest.raises(RecordingError, match="no rows"):
        write_recording(tmp_path / "r.rrd", example_report_data, log)


def test_reading_a_missing_or_foreign_file_fails_clearly(tmp_path):
    with pytest.raises(RecordingError, match="does not exist"):
        recording_summary(tmp_path / "none.rrd")
    bad = tmp_path / "bad.rrd"
    bad.write_bytes(b"not a recording")
    with pytest.raises(RecordingError, match="cannot read .* as a Rerun recording"):
        recording_summary(bad)


def test_reproduced_forces_are_drawn_next_to_the_logged_ones(tmp_path, example_report_data):
    log = make_trot_log(duration=0.4, hz=500.0)
    reproduced = 0.5 * log.field("grf")
    data = dataclasses.replace(example_report_data, forces=(), tracking=())
    path = write_recording(tmp_path / "r.rrd", data, log, reproduced_grf=reproduced)
    assert recording_summary(path).entities["/world/grf_reproduced/HL"] == 20
    batches = _chunks(path, "/world/grf_reproduced/HL")
    vectors = np.array([r[0] for b in batches for r in
                        b.column(b.schema.names.index("Arrows3D:vectors")).to_pylist()])
    np.testing.assert_allclose(vectors, reproduced[::10, 3] * 0.3 / (15.0 * 9.81), atol=1e-6)
    with pytest.raises(RecordingError, match=r"expected shape \(200, 4, 3\) like the log's grf"):
        write_recording(tmp_path / "s.rrd", data, log, reproduced_grf=reproduced[:, :2])


def test_rerun_own_verifier_accepts_the_recording(recording, tmp_path):
    """Independent check: ``rerun rrd verify`` loads and interprets every chunk."""
    import os
    import subprocess
    import sys

    cli = Path(sys.executable).with_name("rerun")
    # a private home with analytics off: the CLI must not phone home from a test
    env = {**os.environ, "HOME": str(tmp_path), "XDG_CONFIG_HOME": str(tmp_path / "config"),
           "XDG_DATA_HOME": str(tmp_path / "data")}
    subprocess.run([cli, "analytics", "disable"], env=env, capture_output=True, check=True,
                   timeout=60)
    out = subprocess.run([cli, "rrd", "verify", recording], env=env, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "1 file verified without error" in out.stdout + out.stderr
    bad = tmp_path / "bad.rrd"
    bad.write_bytes(b"\x00" * 64)
    out = subprocess.run([cli, "rrd", "verify", bad], env=env, capture_output=True, text=True,
                         timeout=120)
    assert "1 file verified without error" not in out.stdout + out.stderr
