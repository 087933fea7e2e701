"""Round trips: export a Log to each format with the real writers, import it, compare.

Oracle: the original log. float64 formats must agree bit-exactly where the
format stores the values unchanged (Parquet, Minari HDF5, ROS joint/pose/force
fields) and to 1e-12 where a conversion is applied (body-frame twist, degrees,
nanosecond stamps); float32 formats to 1e-4 relative.
"""

from __future__ import annotations

import numpy as np
import pytest

from invopt.errors import ImportFormatError
from invopt.importers import export_log, import_log
from invopt.importers.mapping import load_mapping
from invopt.log import Log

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


@pytest.fixture(scope="module")
def mpc_trot_full():
    """A simulated 2 s MPC trot with every column it logs."""
    from controllers.experiments import scenario
    return scenario.simulate_command(controller="mpc", duration=2.0, seed=0).log


def _schema_part(log: Log, keep=()) -> Log:
    """``log`` restricted to the schema columns every format carries, plus ``keep``
    (column names or prefixes)."""
    keep = tuple(keep)
    cols = [c for c in log.frame.columns
            if not c.startswith(("ctrl.", "sim.", "com_")) or c.startswith(keep)]  # fmt: skip
    return Log(log.frame[cols], log.meta)


def _rounded_to_float32(log: Log) -> Log:
    """``log`` with every float column except ``t`` rounded to float32 (and back)."""
    frame = log.frame.copy()
    for col in frame.columns:
        if col != "t" and frame[col].dtype.kind == "f":
            frame[col] = frame[col].astype(np.float32).astype(np.float64)
    return Log(frame, log.meta)


def _physical_mapping(meta, path):
    """A mapping file stating the physical metadata (CSV carries none); returns ``path``."""
    path.write_text(f"mass = {meta.mass!r}\ninertia_body = {list(meta.inertia_body)!r}\n"
                    f"com_offset_body = {list(meta.com_offset_body)!r}\n")  # fmt: skip
    return path


@pytest.fixture(scope="module")
def mpc_trot(mpc_trot_full):
    """The MPC trot restricted to the schema columns every format carries."""
    return _schema_part(mpc_trot_full)


@pytest.fixture(scope="module")
def known_reward(tmp_path_factory):
    """An SRB log whose forces are the Q-gradient policy of known weights (log-uniform
    over three decades, tau 0.5 s), with joint angles by inverse kinematics so that the
    formats that keep only joints (ROS) reproduce its feet; its direct `invopt fit`, and
    the direct fit of the same log with every float column rounded to float32."""
    import json

    import cli
    from invopt.testing.trot import kinematic_srb_log

    log, truth = kinematic_srb_log(1500, seed=3, noise_scale=0.2)
    d = tmp_path_factory.mktemp("known_reward")
    fits = {}
    for key, lg in (("direct", log), ("float32", _rounded_to_float32(log))):
        assert cli.main(["fit", str(lg.write(d / f"{key}.parquet")), "--out",
                         str(d / f"{key}.json")]) == 0  # fmt: skip
        content = json.loads((d / f"{key}.json").read_text())
        fits[key] = content["weights"]
        fits[f"{key}_intervals"] = content["intervals"]
    return log, truth, fits


def _rel(a: dict, b: dict) -> float:
    """Largest relative difference of two weight dicts (same terms)."""
    assert list(a) == list(b)
    return max(abs(a[t] - b[t]) / abs(b[t]) for t in b)


def test_direct_fit_of_the_known_reward_recovers_it(known_reward):
    _, truth, fits = known_reward
    w = np.array(list(fits["direct"].values()))
    assert list(fits["direct"]) == list(truth["names"])
    # 7e-7 to 1.6e-6 on the smallest weights (0.06, three decades below the largest),
    # depending on the BLAS kernels and threads of the machine: the fit's last digits
    assert np.max(np.abs(w * truth["weights"].sum() / w.sum() - truth["weights"])
                  / truth["weights"]) <= 5e-6  # fmt: skip
    # float32 storage of the data is a loss of information, not of the importers: rounding
    # the log alone moves the weights far beyond 1e-4 (the forces' rounding, ~4e-6 N on
    # 70 N, dominates), so float32 formats are compared with the rounded log's fit; the
    # exact weights stay inside the rounded fit's own 95 % intervals
    assert 1e-4 < _rel(fits["float32"], fits["direct"])
    from invopt.io import number

    iv = fits["float32_intervals"]
    assert all(number(iv[t][0]) <= fits["direct"][t] <= number(iv[t][1]) for t in iv)


@pytest.mark.parametrize("case", list(CASES))
def test_fit_after_import_equals_the_direct_fit(case, known_reward, tmp_path, ros_mapping,
                                               capsys):  # fmt: skip
    """`invopt import` then `invopt fit` equals `invopt fit` of the original log within
    1e-6 relative on every weight; for float32 formats, of the original rounded to
    float32 (see the test above for why not the unrounded one), within 1e-5: the
    imported samples agree with the rounded ones to the float32 rounding, and the
    weights of this nearly noise-free log move up to ~10x more."""
    import json

    import cli

    log, _, fits = known_reward
    fmt, options, name, ros, _, float32 = CASES[case]
    path = export_log(log, tmp_path / name, fmt, **options)
    args = ["import", str(path), "--format", fmt, "--robot", "go2",
            "--out", str(tmp_path / "imported.parquet")]  # fmt: skip
    if ros:
        args += ["--mapping", str(ros_mapping)]
    elif fmt == "csv":  # CSV carries no metadata: the mapping states it
        args += ["--mapping", str(_physical_mapping(log.meta, tmp_path / "physical.toml"))]
    assert cli.main(args) == 0, capsys.readouterr().err
    assert cli.main(["fit", str(tmp_path / "imported.parquet"), "--out",
                     str(tmp_path / "fit.json")]) == 0  # fmt: skip
    weights = json.loads((tmp_path / "fit.json").read_text())["weights"]
    # float32 formats: see the docstring; ROS bags carry joint angles only, so the feet
    # come back through the robot's kinematics (~1e-12 m), which this nearly noise-free
    # log's weakest weights amplify to ~1e-6
    assert _rel(weights, fits["float32" if float32 else "direct"]) <= (
        1e-5 if float32 or ros else 1e-6)


def test_mpc_trot_statistics_survive_import(mpc_trot, tmp_path, ros_mapping):
    """On the simulated MPC trot (schema columns only) the InverseLQR weights are not
    identified (r2 ~0.02 without the MPC's reference), so the round trip is checked on
    what every fit of it sees: the streamed SRB statistics, 1e-9 relative for float64
    formats, and for float32 formats against the statistics of the log rounded to float32."""
    from invopt.models import SRBModel
    from invopt.streaming import stream

    model = SRBModel.from_meta(mpc_trot.meta)
    oracle = {False: stream(mpc_trot.frame, model),
              True: stream(_rounded_to_float32(mpc_trot).frame, model)}  # fmt: skip
    physical = _physical_mapping(mpc_trot.meta, tmp_path / "physical.toml")
    for case, (fmt, options, name, ros, _, float32) in CASES.items():
        path = export_log(mpc_trot, tmp_path / name, fmt, **options)
        back = import_log(path, mapping=ros_mapping if ros else physical if fmt == "csv"
                          else None, robot="go2")  # fmt: skip
        got, want = stream(back.frame, model), oracle[float32]
        for key in ("core", "W", "zz", "FF", "SF", "n_stance", "r_sum"):
            a, b = getattr(got, key), getattr(want, key)
            scale = np.abs(b).max()
            assert np.abs(a - b).max() <= (1e-6 if float32 else 1e-9) * scale, (case, key)


@pytest.mark.parametrize("storage", ["mcap", "ros1"])
def test_ros_reference_topic_carries_the_mpc_reference(storage, mpc_trot_full, tmp_path,
                                                       ros_mapping):  # fmt: skip
    """With the MPC's reference written as an Odometry topic and mapped back, the imported
    ROS bag gives the SRB fit the same statistics as the log with its reference."""
    from invopt.models import MPC_STATE_NAMES, REF_PREFIX, SRBModel
    from invopt.streaming import stream

    ref_cols = [REF_PREFIX + n for n in MPC_STATE_NAMES]
    direct = _schema_part(mpc_trot_full, keep=[REF_PREFIX])
    mapping = tmp_path / "ref.toml"
    mapping.write_text(ros_mapping.read_text() + 'reference = "/reference"\n')
    path = export_log(direct, tmp_path / ("bag" if storage == "mcap" else "log.bag"),
                      "rosbag", storage=storage)  # fmt: skip
    back = import_log(path, mapping=mapping, robot="go2")
    a, b = back.frame[ref_cols].to_numpy(), direct.frame[ref_cols].to_numpy()
    a[:, 2] += 2 * np.pi * np.round((b[:, 2] - a[:, 2]) / (2 * np.pi))  # yaw modulo 2 pi
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    model = SRBModel.from_meta(direct.meta)
    got, want = stream(back.frame, model), stream(direct.frame, model)
    for key in ("core", "W", "zz", "FF"):
        diff = np.abs(getattr(got, key) - getattr(want, key)).max()
        assert diff <= 1e-9 * np.abs(getattr(want, key)).max(), key
    # the same bag without the reference mapped: the topic is ignored
    plain = import_log(path, mapping=ros_mapping, robot="go2")
    assert not any(c in plain.frame.columns for c in ref_cols)


@pytest.mark.parametrize("tau", [0.2, 0.5])
def test_reward_fit_of_base_state_samples_is_not_worse_than_no_feedback(tau, mpc_trot_full):
    """The MPC trot with its reference and contact plan but without the MPC's own state
    columns (an imported log): no reward explains it well (the MPC's force follows the
    state at its last solve, every 13 ticks, not the tick's state), but the fitted reward's
    policy must not be worse than its affine term alone (the weight SDP's seed drifted to a
    near-singular H_F here and ended at r2 = -38419 for tau = 0.2 before the regression
    seed was added)."""
    from invopt.inverse import InverseLQR
    from invopt.models import CONTACT_PLAN_PREFIX, REF_PREFIX

    fit = InverseLQR(tau=tau).fit(_schema_part(mpc_trot_full, [REF_PREFIX, CONTACT_PLAN_PREFIX]))
    assert 0.3 < fit.r2_ < 0.9 and not fit.explained_


def test_missing_reference_topic_is_named(trot, tmp_path, ros_mapping):
    mapping = tmp_path / "ref.toml"
    mapping.write_text(ros_mapping.read_text() + 'reference = "/desired_state"\n')
    path = export_log(trot, tmp_path / "bag", "rosbag", storage="mcap")
    with pytest.raises(ImportFormatError,
                       match=r"no topic '/desired_state' \(nav_msgs/msg/Odometry\)"):
        import_log(path, mapping=mapping, robot="go2")


def test_linear_alignment_of_a_slower_topic(trot, tmp_path, ros_mapping):
    """Odometry at half rate, interpolated: linear data are reproduced exactly."""
    from invopt.importers.align import align

    t = trot.t
    slow = t[::2]
    pos = np.stack([1.0 + 2.0 * slow, -slow, 0.3 + 0 * slow], 1)
    out = align(t[: 2 * len(slow) - 1], slow, pos, "linear")
    np.testing.assert_allclose(out, np.stack([1 + 2 * t, -t, 0.3 + 0 * t], 1)[: len(out)],
                               atol=1e-14)  # fmt: skip


@pytest.mark.parametrize("case", [c for c in CASES if c != "csv"])
def test_writers_embed_the_physical_metadata(case, trot, tmp_path, ros_mapping):
    fmt, options, name, ros, _, _ = CASES[case]
    path = export_log(trot, tmp_path / name, fmt, **options)
    back = import_log(path, mapping=ros_mapping if ros else None, robot="go2")
    for key in ("mass", "inertia_body", "com_offset_body", "controller", "control_hz"):
        assert getattr(back.meta, key) == getattr(trot.meta, key), key


def test_mapping_states_the_physical_metadata(trot, tmp_path):
    path = export_log(trot, tmp_path / "log.csv", "csv")
    mapping = tmp_path / "m.toml"
    mapping.write_text("mass = 12.5\ninertia_body = [1, 0, 0, 0, 2, 0, 0, 0, 3]\n"
                       'com_offset_body = [0.01, 0, 0]\ncontroller = "theirs"\n')  # fmt: skip
    back = import_log(path, mapping=mapping)
    assert back.meta.mass == 12.5 and back.meta.inertia_body[4] == 2.0
    assert back.meta.com_offset_body == (0.01, 0.0, 0.0) and back.meta.controller == "theirs"
    mapping.write_text("inertia_body = [1, 2]\n")
    with pytest.raises(ImportFormatError, match="inertia_body needs 9 numbers, found 2"):
        import_log(path, mapping=mapping)


def test_imu_topic_overrides_the_odometry_orientation(trot, tmp_path):
    path = export_log(trot, tmp_path / "bag", "rosbag", imu=True)
    mapping = tmp_path / "m.toml"
    mapping.write_text('[ros]\nimu = "/imu"\n')
    back = import_log(path, mapping=mapping, robot="go2")
    np.testing.assert_array_equal(back.field("base_quat"), trot.field("base_quat"))
    np.testing.assert_allclose(back.field("base_ang_vel"), trot.field("base_ang_vel"), atol=1e-12)
    assert not back.meta.commands_grf  # no wrench topics mapped: zero grf
    np.testing.assert_array_equal(back.field("grf"), 0.0)


def _thin_channel(path, channel: str, keep_every: int) -> None:
    """Rewrite an LCM log keeping every ``keep_every``-th event of ``channel``."""
    from invopt.importers.lcm import _HEADER

    data, out, pos, seen = path.read_bytes(), [], 0, 0
    while pos < len(data):
        _, _, _, nchan, ndata = _HEADER.unpack_from(data, pos)
        end = pos + _HEADER.size + nchan + ndata
        chan = data[pos + _HEADER.size : pos + _HEADER.size + nchan].decode()
        if chan != channel or seen % keep_every == 0:
            out.append(data[pos:end])
        seen += chan == channel
        pos = end
    path.write_bytes(b"".join(out))


@pytest.mark.parametrize("method", ["previous", "linear"])
def test_lcm_state_estimate_at_half_rate_is_aligned(trot, tmp_path, method):
    path = export_log(trot, tmp_path / "run.lcmlog", "lcm")
    _thin_channel(path, "state_estimator", 2)
    mapping = tmp_path / "m.toml"
    mapping.write_text(f'align = "{method}"\n')
    back = import_log(path, mapping=mapping, robot="go2")
    pos, ref = back.field("base_pos"), trot.field("base_pos")[: len(back)].astype(np.float32)
    np.testing.assert_allclose(pos[::2], ref[::2], rtol=1e-6)  # the kept samples
    before, after = ref[0:-2:2], ref[2::2]  # kept neighbours of each dropped odd tick
    expected = before if method == "previous" else 0.5 * (before + after)
    np.testing.assert_allclose(pos[1::2][: len(expected)], expected, rtol=1e-6, atol=1e-7)
    assert back.meta.extra["import"]["align"] == method


def test_foreign_d4rl_layout_through_a_mapping(trot, tmp_path):
    """A D4RL file laid out by someone else: x-y-z-w quaternion, body-frame velocity,
    degrees, joint names from the mapping, no time dataset (dt)."""
    import h5py

    from invopt.rotations import quat_to_rot

    n = len(trot)
    rot = quat_to_rot(trot.field("base_quat"))
    v_body = np.einsum("nji,nj->ni", rot, trot.field("base_lin_vel"))
    obs = np.hstack([np.degrees(trot.field("q")), trot.field("dq"), trot.field("base_pos"),
                     trot.field("base_quat")[:, [1, 2, 3, 0]], v_body,
                     trot.field("base_ang_vel")])  # fmt: skip
    path = tmp_path / "theirs.hdf5"
    with h5py.File(path, "w") as h5:
        h5["observations"], h5["actions"] = obs, trot.field("tau")
        h5["terminals"], h5["timeouts"] = np.zeros(n, bool), np.zeros(n, bool)
    names = ", ".join(f'"{j}"' for j in trot.meta.joint_names)
    mapping = tmp_path / "m.toml"
    mapping.write_text(f"""robot = "go2"
[joints]
names = [{names}]
[hdf5]
layout = "d4rl"
dt = 0.002
[fields.q]
dataset = "observations"
unit = "deg"
[fields.dq]
dataset = "observations"
start = 12
[fields.base_pos]
dataset = "observations"
start = 24
[fields.base_quat]
dataset = "observations"
start = 27
order = "xyzw"
[fields.base_lin_vel]
dataset = "observations"
start = 31
frame = "body"
[fields.base_ang_vel]
dataset = "observations"
start = 34
[fields.tau]
dataset = "actions"
[fields.foot_pos]
dataset = ""
[fields.contact]
dataset = ""
[fields.grf]
dataset = ""
""")
    back = import_log(path, mapping=mapping)
    np.testing.assert_allclose(back.t, np.arange(n) * 0.002, atol=1e-15)
    for field in ("q", "dq", "base_pos", "base_quat", "base_lin_vel", "tau", "foot_pos"):
        np.testing.assert_allclose(back.field(field), trot.field(field), atol=1e-12, err_msg=field)
    assert not back.meta.commands_grf


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_tabular_keeps_numeric_controller_columns(trot, tmp_path, fmt):
    extra = np.linspace(0.0, 1.0, len(trot))
    log = Log(trot.frame.assign(**{"ctrl.mpc.ref.0.z": extra, "sim.status": "ok"}), trot.meta)
    back = import_log(export_log(log, tmp_path / f"log.{fmt}", fmt), robot="go2")
    np.testing.assert_array_equal(back.frame["ctrl.mpc.ref.0.z"].to_numpy(), extra)
    assert "sim.status" not in back.frame.columns  # text columns are not exported
