"""Round trips: export a Log to each format with the real writers, import it, compare.

Oracle: the original log. float64 formats must agree bit-exactly where the
format stores the values unchanged (Parquet, Minari HDF5, ROS joint/pose/force
fields) and to 1e-12 where a conversion is applied (body-frame twist, degrees,
nanosecond stamps); float32 formats to 1e-4 relative.
"""

from __future__ import annotations

import numpy as np
import pytest

from invopt.importers import export_log, import_log
from invopt.importers.mapping import load_mapping

FIELDS = ("t", "base_pos", "base_quat", "base_lin_vel", "base_ang_vel", "q", "dq", "tau",
          "foot_pos", "contact", "grf")  # fmt: skip

CASES = {
    # name: (format, writer options, file name, uses ros mapping, exact, float32)
    "parquet": ("parquet", {}, "log.parquet", False, True, False),
    "csv": ("csv", {}, "log.csv", False, True, False),
    "mcap": ("rosbag", {"storage": "mcap"}, "bag_mcap", True, False, False),
    "sqlite3": ("rosbag", {"storage": "sqlite3"}, "bag_sqlite", True, False, False),
    "ros1": ("rosbag", {"storage": "ros1"}, "log.bag", True, False, False),
    "lcm": ("lcm", {}, "log.lcmlog", False, False, True),
    "minari": ("hdf5", {"layout": "minari"}, "log.h5", False, True, False),
    "d4rl": ("hdf5", {"layout": "d4rl"}, "log.hdf5", False, False, True),
    "isaaclab": ("hdf5", {"layout": "isaaclab"}, "isaac.hdf5", False, False, True),
}


def compare(original, back, exact: bool, float32: bool) -> None:
    assert back.meta.joint_names == original.meta.joint_names
    assert len(back) == len(original)
    for name in FIELDS:
        a, b = original.field(name), back.field(name)
        if name == "contact" or exact:
            np.testing.assert_array_equal(b, a, err_msg=name)
        elif float32 and name != "t":
            np.testing.assert_allclose(b, a, rtol=1e-4, atol=1e-6 * np.abs(a).max(), err_msg=name)
        else:
            np.testing.assert_allclose(b, a, rtol=0, atol=1e-12, err_msg=name)


@pytest.mark.parametrize("case", list(CASES))
def test_round_trip(case, trot, tmp_path, ros_mapping):
    fmt, options, name, ros, exact, float32 = CASES[case]
    path = export_log(trot, tmp_path / name, fmt, **options)
    back = import_log(path, mapping=ros_mapping if ros else None, robot="go2")
    assert back.meta.source_format == fmt
    assert back.meta.commands_grf
    compare(trot, back, exact, float32)


def test_round_trip_through_a_foreign_csv_mapping(trot, tmp_path, samples):
    """Degrees, x-y-z-w, body-frame velocities, ms and renamed joints invert exactly."""
    mapping = load_mapping(samples / "trot_csv.toml")
    path = export_log(trot, tmp_path / "foreign.csv", "csv", mapping=mapping)
    header = path.read_text().splitlines()[0].split(",")
    assert "FR_0_pos_deg" in header and "quat_w" in header and "q.FR_hip_joint" not in header
    back = import_log(path, mapping=samples / "trot_csv.toml")
    compare(trot, back, exact=False, float32=False)


def test_lowstate_round_trip_keeps_forces_as_measured_contact_force(trot, tmp_path, samples):
    path = export_log(trot, tmp_path / "low", "rosbag", low_state=True)
    back = import_log(path, mapping=samples / "trot_lowstate.toml", robot="go2")
    assert not back.meta.commands_grf
    np.testing.assert_array_equal(back.field("grf"), 0.0)
    fz = back.field("contact_force")[:, :, 2]
    np.testing.assert_allclose(fz, np.round(trot.field("grf")[:, :, 2]), atol=0)
    np.testing.assert_allclose(back.field("q"), trot.field("q"), rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(back.field("contact"), trot.field("contact"))


def test_fitted_weights_equal_the_direct_fit(trot, tmp_path, ros_mapping):
    """`invopt fit` on imported logs equals the direct fit (1e-6; float32 formats 1e-4)."""
    inverse = pytest.importorskip("invopt.inverse")
    if not hasattr(inverse, "InverseLQR"):
        pytest.skip("invopt.inverse.InverseLQR (issue: inverse engine) is not available yet")
    direct = inverse.InverseLQR().fit(trot).weights_
    for case, (fmt, options, name, ros, _, float32) in CASES.items():
        path = export_log(trot, tmp_path / name, fmt, **options)
        back = import_log(path, mapping=ros_mapping if ros else None, robot="go2")
        fitted = inverse.InverseLQR().fit(back).weights_
        np.testing.assert_allclose(fitted, direct, rtol=1e-4 if float32 else 1e-6, err_msg=case)


def test_linear_alignment_of_a_slower_topic(trot, tmp_path, ros_mapping):
    """Odometry at half rate, interpolated: linear data are reproduced exactly."""
    from invopt.importers.align import align

    t = trot.t
    slow = t[::2]
    pos = np.stack([1.0 + 2.0 * slow, -slow, 0.3 + 0 * slow], 1)
    out = align(t[: 2 * len(slow) - 1], slow, pos, "linear")
    np.testing.assert_allclose(out, np.stack([1 + 2 * t, -t, 0.3 + 0 * t], 1)[: len(out)],
                               atol=1e-14)  # fmt: skip
