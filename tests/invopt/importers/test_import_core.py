"""Unit tests with closed-form or independent oracles: LCM hashing, alignment,
detection, the mapping file, the joint table and foot kinematics."""

from __future__ import annotations

import numpy as np
import pytest

from invopt.errors import ImportFormatError
from invopt.importers.align import align, common_span
from invopt.importers.detect import detect_format
from invopt.importers.lcm import fingerprint, load_type, parse_lcm
from invopt.importers.mapping import load_mapping
from invopt.importers.robots import ROBOT_JOINTS, canonical_joints, foot_positions, match_joints
from invopt.robot_data import urdf_path


def test_lcm_fingerprint_matches_lcmgen_outputs():
    # Base hashes printed by lcm-gen in generated code found in public repositories:
    # struct { double timeStamp; int32_t data_size; double data[data_size]; } -> 0x91bb7785ac915e68
    # struct { string data; } -> 0x90df9b84cdceaf0a
    members = [("timeStamp", "double", ()), ("data_size", "int32_t", ()),
               ("data", "double", ("data_size",))]  # fmt: skip
    assert fingerprint(members, nested=True) == 0x91BB7785AC915E68
    assert fingerprint([("data", "string", ())], nested=True) == 0x90DF9B84CDCEAF0A
    base = 0x91BB7785AC915E68
    assert fingerprint(members) == ((base << 1) & (2**64 - 1)) + (base >> 63)


def test_shipped_lcm_types_have_the_cheetah_layouts():
    leg = load_type("leg_control_data_lcmt")
    assert [m[0] for m in leg.members] == ["q", "qd", "p", "v", "tau_est"]
    assert leg.dtype.itemsize == 8 + 5 * 12 * 4
    assert load_type("state_estimator_lcmt").dtype.itemsize == 8 + 22 * 4
    wbc = load_type("wbc_test_data_t")
    assert wbc.members[0] == ("contact_est", "int32_t", (4,))
    assert wbc.dtype.itemsize == 8 + 4 * 4 + (12 * 15 + 4 * 2 + 3 * 7) * 4
    fingerprints = {leg.fingerprint, wbc.fingerprint, load_type("state_estimator_lcmt").fingerprint}
    assert len(fingerprints) == 3


def test_lcm_parser_rejects_unsupported_members():
    with pytest.raises(ImportFormatError, match="unsupported member"):
        parse_lcm("struct a { other_t x; }")
    with pytest.raises(ImportFormatError, match="no 'struct NAME"):
        parse_lcm("nothing here")


def test_align_previous_is_a_zero_order_hold():
    src_t = np.array([0.0, 1.0, 2.0])
    vals = np.array([[10.0], [20.0], [30.0]])
    out = align(np.array([0.0, 0.5, 1.0, 1.99, 2.5]), src_t, vals, "previous")
    np.testing.assert_array_equal(out[:, 0], [10, 10, 20, 20, 30])


def test_align_linear_quaternions_are_renormalised_and_sign_fixed():
    q0 = np.array([1.0, 0.0, 0.0, 0.0])
    q1 = -np.array([np.cos(0.5), np.sin(0.5), 0.0, 0.0])  # same rotation as +q1
    out = align(np.array([0.5]), np.array([0.0, 1.0]), np.stack([q0, q1]), "linear", True)
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), 1.0, atol=1e-15)
    expected = np.array([np.cos(0.25), np.sin(0.25), 0, 0])  # nlerp midpoint = slerp midpoint
    np.testing.assert_allclose(out[0], expected, atol=1e-12)


def test_align_errors():
    with pytest.raises(ImportFormatError, match="unknown alignment method"):
        align(np.zeros(1), np.zeros(1), np.zeros((1, 1)), "cubic")
    with pytest.raises(ImportFormatError, match="do not overlap"):
        common_span(np.array([0.0, 1.0]), [np.array([5.0, 6.0])], "linear", "f.bag")


@pytest.mark.parametrize(
    ("content", "fmt"),
    [(b"PAR1xxxx", "parquet"), (b"\xed\xa1\xda\x01rest", "lcm"), (b"#ROSBAG V2.0\n", "rosbag"),
     (b"\x89MCAP0\r\nxx", "rosbag"), (b"SQLite format 3\x00", "rosbag"),
     (b"\x89HDF\r\n\x1a\n", "hdf5"), (b"t,q.a\n0,1\n", "csv"),
     (b"\0" * 512 + b"\x89HDF\r\n\x1a\n", "hdf5")],
)  # fmt: skip
def test_detect_from_content_not_extension(tmp_path, content, fmt):
    path = tmp_path / "data.txt"
    path.write_bytes(content)
    assert detect_format(path) == fmt


def test_detect_errors(tmp_path):
    (tmp_path / "empty").write_bytes(b"")
    with pytest.raises(ImportFormatError, match="empty"):
        detect_format(tmp_path / "empty")
    (tmp_path / "junk").write_bytes(b"\x00\x01\x02garbage")
    with pytest.raises(ImportFormatError, match="cannot tell the format.*--format"):
        detect_format(tmp_path / "junk")
    (tmp_path / "folder").mkdir()
    with pytest.raises(ImportFormatError, match="without metadata.yaml"):
        detect_format(tmp_path / "folder")


def test_mapping_errors_name_the_file_and_key(tmp_path):
    bad = tmp_path / "m.toml"
    bad.write_text("[fields.q]\nunit = 'furlong'\n")
    with pytest.raises(ImportFormatError, match=r"m.toml.*fields.q.unit 'furlong'"):
        load_mapping(bad)
    bad.write_text("[ros]\ntopic = 1\n")
    with pytest.raises(ImportFormatError, match=r"m.toml.*unknown config key 'ros.topic'"):
        load_mapping(bad)
    bad.write_text("not = [toml")
    with pytest.raises(ImportFormatError, match="not valid TOML"):
        load_mapping(bad)
    with pytest.raises(ImportFormatError, match="cannot read mapping file"):
        load_mapping(tmp_path / "missing.toml")


def test_mapping_reads_renames_and_units(tmp_path):
    path = tmp_path / "m.toml"
    path.write_text('[joints.rename]\nFR_0 = "FR_hip_joint"\n[fields.q]\nunit = "deg"\n')
    mapping = load_mapping(path)
    assert mapping.rename == {"FR_0": "FR_hip_joint"}
    assert mapping.fields.q.factor == pytest.approx(np.pi / 180)


def test_joint_table_agrees_with_the_urdfs():
    import pinocchio as pin

    for robot, names in ROBOT_JOINTS.items():
        model = pin.buildModelFromUrdf(str(urdf_path(robot)))
        assert set(names) == set(model.names[1:]), robot
        assert names[:3] == ("FR_hip_joint", "FR_thigh_joint", "FR_calf_joint")


def test_match_joints_lists_unmatched_names():
    names = canonical_joints("go2")
    idx = match_joints(names[::-1], names, "f.csv")
    assert [names[::-1][i] for i in idx] == list(names)
    with pytest.raises(ImportFormatError, match=r"f.csv.*missing \['FR_hip_joint'\].*'FR_0'"):
        match_joints(("FR_0", *names[1:]), names, "f.csv")
    with pytest.raises(ImportFormatError, match="unknown robot 'spot'"):
        canonical_joints("spot")


@pytest.mark.parametrize("robot", ["go2", "go1", "a1"])
def test_foot_positions_agree_with_a_free_flyer_model(robot):
    """Independent path: Pinocchio free-flyer FK with the base pose in the configuration."""
    import pinocchio as pin

    rng = np.random.default_rng(0)
    n = 5
    base = rng.normal(size=(n, 3))
    quat = rng.normal(size=(n, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    q = rng.uniform(-1, 1, size=(n, 12))
    ours = foot_positions(robot, base, quat, q)
    model = pin.buildModelFromUrdf(str(urdf_path(robot)), pin.JointModelFreeFlyer())
    data = model.createData()
    for k in range(n):
        config = np.zeros(model.nq)
        config[:3], config[3:7] = base[k], quat[k, [1, 2, 3, 0]]
        for j, name in enumerate(canonical_joints(robot)):
            config[model.joints[model.getJointId(name)].idx_q] = q[k, j]
        pin.framesForwardKinematics(model, data, config)
        for f, leg in enumerate(("FR", "FL", "RR", "RL")):
            ref = data.oMf[model.getFrameId(f"{leg}_foot")].translation
            np.testing.assert_allclose(ours[k, f], ref, atol=1e-12)
