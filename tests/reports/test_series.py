"""Report time series built from a log: force pairs and heading-frame tracking."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import FEET, make_trot_log

from invopt.log import Log
from invopt.rotations import yaw_of
from reports.data import ReportDataError
from reports.series import (
    command_of,
    force_traces,
    gait_window,
    heading_velocity,
    tracking_traces,
)


def test_yaw_of_recovers_the_angle_of_a_rotation_about_z():
    psi = np.array([-3.0, -1.0, 0.0, 0.5, 3.0])
    quat = np.stack([np.cos(psi / 2), 0 * psi, 0 * psi, np.sin(psi / 2)], axis=1)
    np.testing.assert_allclose(yaw_of(quat), psi, atol=1e-12)


def test_heading_velocity_is_the_world_velocity_rotated_by_minus_yaw():
    log = make_trot_log(duration=0.2, hz=100.0)
    n = len(log)
    frame = log.frame.copy()
    # facing +y (yaw 90 deg) and moving along world +y at 0.7 m/s: forward 0.7, lateral 0
    frame["base_quat.w"], frame["base_quat.z"] = np.sqrt(0.5), np.sqrt(0.5)
    frame["base_quat.x"] = frame["base_quat.y"] = 0.0
    frame["base_lin_vel.x"], frame["base_lin_vel.y"] = 0.0, 0.7
    vh = heading_velocity(Log(frame, log.meta))
    np.testing.assert_allclose(vh, np.tile([0.7, 0.0], (n, 1)), atol=1e-12)


def test_tracking_traces_pair_command_and_measurement():
    log = make_trot_log(duration=0.5, hz=100.0)
    traces = tracking_traces(log, height=0.3)
    assert [tr.name for tr in traces] == ["forward velocity", "lateral velocity", "yaw rate",
                                          "height"]
    fwd = traces[0]
    assert [label for label, _ in fwd.lines] == ["commanded", "measured"]
    np.testing.assert_allclose(fwd.lines[0][1], 0.5)
    np.testing.assert_allclose(fwd.lines[1][1], heading_velocity(log)[:, 0])
    np.testing.assert_allclose(traces[3].lines[0][1], 0.3)
    bare = Log(log.frame.drop(columns=[c for c in log.frame if c.startswith("cmd_vel")]),
               log.meta)
    assert all(len(tr.lines) == 1 for tr in tracking_traces(bare))


def test_tracking_traces_take_the_tracked_command_or_the_one_given():
    """Issue 14: a command line on every tracking panel. The controller's tracked command
    (ctrl.cmd, after its rate limiter) wins over the raw cmd_vel, the per-tick height
    reference over the constant one; a log without either takes the command given."""
    log = make_trot_log(duration=0.5, hz=100.0)
    frame = log.frame.copy()
    n = len(frame)
    frame["ctrl.cmd.vx"] = np.linspace(0.0, 0.5, n)
    frame["ctrl.cmd.vy"], frame["ctrl.cmd.yaw_rate"] = 0.1, -0.2
    frame["ctrl.ref.base_z"] = np.linspace(0.31, 0.32, n)
    tracked = Log(frame, log.meta)
    cmd, where = command_of(tracked)
    assert where == "the controller's tracked command"
    np.testing.assert_allclose(cmd[:, 1:], np.tile([0.1, -0.2], (n, 1)))
    traces = tracking_traces(tracked, height=0.3)
    assert all(tr.lines[0][0] == "commanded" for tr in traces)
    np.testing.assert_allclose(traces[0].lines[0][1], np.linspace(0.0, 0.5, n))
    np.testing.assert_allclose(traces[2].lines[0][1], -0.2)
    np.testing.assert_allclose(traces[3].lines[0][1], np.linspace(0.31, 0.32, n))
    bare = Log(log.frame.drop(columns=[c for c in log.frame if c.startswith("cmd_vel")]),
               log.meta)
    assert command_of(bare) is None
    given = tracking_traces(bare, 0.3, command=np.zeros((n, 3)))
    assert all([lb for lb, _ in tr.lines] == ["commanded", "measured"] for tr in given)


def test_gait_window_spans_two_cycles_after_the_start():
    t = np.arange(0, 4, 0.002)
    contact = np.stack([(t % 0.5) < 0.25] * 4, axis=1)  # a 0.5 s cycle
    t0, t1 = gait_window(t, contact)
    assert t0 >= 1.0 and t1 - t0 == pytest.approx(1.0, abs=0.003)
    assert not contact[np.searchsorted(t, t0) - 1, 0] and contact[np.searchsorted(t, t0), 0]
    assert gait_window(t, np.ones((t.size, 4), bool)) is None  # a stand: no cycle
    # too few cycles after 1 s: from the first touchdown
    assert gait_window(t[:800], contact[:800]) == pytest.approx((0.5, 1.5))


def test_force_traces_per_foot_and_axis_and_per_joint():
    log = make_trot_log(duration=0.2, hz=100.0)
    grf = log.field("grf")
    traces = force_traces(log.t, grf, 2 * grf, FEET, axes=("x", "z"))
    assert [tr.name for tr in traces][:3] == ["FR f_x", "FR f_z", "FL f_x"]
    by_axis = force_traces(log.t, grf, grf, FEET, axes=("x", "y", "z"), by="axis")
    assert [tr.name for tr in by_axis][3:5] == ["HL f_x", "FR f_y"] and len(by_axis) == 12
    np.testing.assert_array_equal(traces[1].lines[1][1], 2 * grf[:, 0, 2])
    tau = np.arange(len(log) * 2.0).reshape(-1, 2)
    joints = force_traces(log.t, tau, tau, ("a", "b"))
    assert [tr.name for tr in joints] == ["a tau", "b tau"] and joints[0].unit == "N m"


@pytest.mark.parametrize(
    ("logged", "reproduced", "names", "axes", "match"),
    [
        (np.zeros((20, 4, 3)), np.zeros((20, 4, 2)), FEET, ("z",), "equal shape"),
        (np.zeros((20, 4, 3)), np.zeros((20, 4, 3)), FEET[:3], ("z",), "for 3 names"),
        (np.zeros((20, 4, 3)), np.zeros((20, 4, 3)), FEET, ("w",), r"unknown axes \['w'\]"),
    ],
)
def test_force_traces_reject_bad_input(logged, reproduced, names, axes, match):
    with pytest.raises(ReportDataError, match=match):
        force_traces(np.arange(20.0), logged, reproduced, names, axes=axes)


def test_series_feed_the_tracking_section_of_a_report(example_report_data):
    from reports.html import render_html

    log = make_trot_log(duration=0.5, hz=100.0)
    data = dataclasses.replace(example_report_data, tracking=tracking_traces(log, 0.3))
    text = render_html(data)
    tracking = text[text.index('<section id="tracking">') : text.index('<section id="scorecard">')]
    for title in ("forward velocity [m/s]", "lateral velocity [m/s]", "yaw rate [rad/s]",
                  "height [m]"):
        assert title in tracking


def test_force_zoom_of_a_trot_and_of_a_stand():
    from controllers.experiments.scoring_report import force_zoom

    trot = make_trot_log(duration=4.0, hz=100.0)
    window, label = force_zoom(trot)
    assert label == "two gait cycles" and window[1] - window[0] == pytest.approx(1.0, abs=0.02)
    frame = trot.frame.copy()
    for foot in FEET:
        frame[f"contact.{foot}"] = True
    window, label = force_zoom(Log(frame, trot.meta))
    assert window == (0.0, 1.0) and label.startswith("the first second")
    assert force_zoom(Log(frame.iloc[:150], trot.meta)) == (None, "")  # 1.5 s: no zoom
