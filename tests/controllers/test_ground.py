"""Ground-plane estimate: exact fit, filter, slope clip, attitude along the normal, and
the closed loop on a slope and on rough ground (against the floor-only stack)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from controllers.experiments.registry import default_config, get_entry, make_controller
from controllers.ground import GroundConfig, GroundPlane
from controllers.sim import SimConfig, Simulator
from controllers.sim.terrain import make_terrain
from invopt.errors import ConfigError
from invopt.rotations import quat_from_rpy, quat_to_rot

R_FOOT = 0.02
FEET_XY = np.array([[0.2, -0.14], [0.2, 0.14], [-0.2, -0.14], [-0.2, 0.14]])


def _feet_on(a: float, b: float, c: float, xy=FEET_XY) -> np.ndarray:
    return np.column_stack([xy, a + b * xy[:, 0] + c * xy[:, 1] + R_FOOT])


def test_the_fit_is_exact_on_a_plane_and_the_filter_moves_halfway():
    g = GroundPlane(GroundConfig(filter=0.5), R_FOOT)
    g.reset(_feet_on(0.1, 0.2, -0.05, FEET_XY + np.array([3.0, 1.0])))
    assert g.coef == pytest.approx((0.1, 0.2, -0.05), abs=1e-14)
    assert g.height(3.5, 0.5) == pytest.approx(0.1 + 0.2 * 3.5 - 0.05 * 0.5, abs=1e-14)
    g.update(_feet_on(0.3, 0.0, 0.05))
    assert g.coef == pytest.approx((0.2, 0.1, 0.0), abs=1e-14)


def test_the_fit_equals_numpy_least_squares_on_noisy_feet():
    rng = np.random.default_rng(5)
    g = GroundPlane(GroundConfig(filter=1.0), R_FOOT)
    for _ in range(20):
        pts = np.column_stack([rng.uniform(-1, 1, (4, 2)), rng.normal(0.1, 0.05, 4)])
        g.update(pts)
        M = np.column_stack([np.ones(4), pts[:, :2]])
        expected = np.linalg.lstsq(M, pts[:, 2] - R_FOOT, rcond=None)[0]
        np.testing.assert_allclose(g.coef, expected, rtol=1e-9, atol=1e-12)


def test_collinear_feet_keep_the_estimate():
    g = GroundPlane(GroundConfig(filter=1.0), R_FOOT)
    g.reset(_feet_on(0.1, 0.2, 0.0))
    line = np.column_stack([np.linspace(0, 1, 4), np.linspace(0, 1, 4), np.full(4, 0.5)])
    g.update(line)  # a line of feet fixes no plane
    assert g.coef == pytest.approx((0.1, 0.2, 0.0), abs=1e-14)


def test_the_slope_is_clipped_through_the_feet_centroid():
    g = GroundPlane(GroundConfig(max_slope_deg=10.0), R_FOOT)
    g.reset(_feet_on(0.05, math.tan(math.radians(30.0)), 0.0))
    _, b, c = g.coef
    assert math.degrees(math.atan(math.hypot(b, c))) == pytest.approx(10.0)
    assert g.height(0.0, 0.0) == pytest.approx(0.05)  # the centroid keeps its height


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.5])
def test_the_attitude_reference_puts_the_body_z_axis_on_the_normal(yaw):
    g = GroundPlane(GroundConfig(), R_FOOT)
    g.reset(_feet_on(0.0, 0.15, -0.25))
    roll, pitch = g.roll_pitch(yaw)
    quat = quat_from_rpy(np.array([[roll, pitch, yaw]]))[0]  # ZYX angles -> (w, x, y, z)
    normal = np.array([-0.15, 0.25, 1.0]) / np.linalg.norm([-0.15, 0.25, 1.0])
    np.testing.assert_allclose(quat_to_rot(quat)[:, 2], normal, atol=1e-14)
    assert GroundPlane(GroundConfig(align_body=False), R_FOOT).roll_pitch(yaw) == (0.0, 0.0)


def test_without_estimation_the_ground_is_the_floor():
    g = GroundPlane(GroundConfig(estimate=False), R_FOOT)
    g.reset(_feet_on(0.1, 0.2, 0.0))
    g.update(_feet_on(0.1, 0.2, 0.0))
    assert g.coef == (0.0, 0.0, 0.0)


@pytest.mark.parametrize(("config", "match"), [
    (GroundConfig(filter=0.0), r"ground.filter: expected a fraction in \(0, 1\], found 0.0"),
    (GroundConfig(max_slope_deg=75.0), r"ground.max_slope_deg: expected degrees in \(0, 60\)"),
])
def test_bad_ground_configs_are_refused(config, match):
    with pytest.raises(ConfigError, match=match):
        GroundPlane(config, R_FOOT)


def _trot(go2, terrain, estimate: bool, duration: float = 5.0):
    cfg = get_entry("mpc").apply_command(default_config("mpc", go2), gait="trot", vx=0.5)
    cfg = dataclasses.replace(cfg.with_mpc(max_solve_time=10.0),
                              ground=dataclasses.replace(cfg.ground, estimate=estimate))
    controller = make_controller("mpc", go2, cfg)
    result = Simulator(go2, SimConfig(duration=duration, initial="stand"), terrain).run(
        controller)
    vx = result.log.field("base_lin_vel")[result.log.t >= 2.0, 0]
    return result, controller, float(vx.mean())


def test_the_trot_climbs_a_10_degree_slope_with_the_estimate(go2):
    slope = make_terrain("slope")
    result, controller, vx = _trot(go2, slope, estimate=True)
    assert not result.fell and abs(vx / math.cos(math.radians(10.0)) - 0.5) < 0.05
    _, b, c = controller.ground.coef
    assert math.degrees(math.atan(b)) == pytest.approx(10.0, abs=1.0) and abs(c) < 0.02
    _, _, vx_floor = _trot(go2, slope, estimate=False)
    assert vx_floor < 0.25  # the floor-only stack crawls (about 0.05 m/s)


def test_the_trot_crosses_rough_ground(go2):
    result, _, vx = _trot(go2, make_terrain("rough"), estimate=True)
    assert not result.fell and abs(vx - 0.5) < 0.05


def test_rough_contact_time_constant_must_be_positive():
    with pytest.raises(ConfigError, match="'contact_timeconst': expected a positive finite"):
        make_terrain("rough", contact_timeconst=0.0)
