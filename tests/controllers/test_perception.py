"""Perception: the ray-cast scanner against the terrains' heights, its noise and what it
does not see (the robot), the elevation map's Kalman fusion and rolling window against
closed forms, the map of a walk against the true stairs, the logged height map, errors."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from controllers.experiments.registry import default_config, get_entry, make_controller
from controllers.perception.config import PerceptionConfig
from controllers.perception.elevation import ElevationMap
from controllers.perception.scanner import HeightScanner
from controllers.perception.terrain_map import TerrainMap, log_grid
from controllers.sim import SimConfig, Simulator
from controllers.sim.terrain_spec import parse_terrain
from invopt.config import from_dict
from invopt.errors import ConfigError


def _world(go2, spec, state=None):
    terrain = parse_terrain(spec)
    model = go2.mj_model(terrain, False)
    data = mujoco.MjData(model)
    state = terrain.place(go2, go2.standing_state()) if state is None else state
    data.qpos[:], data.qvel[:] = go2.mujoco_qpos_qvel(state)
    mujoco.mj_forward(model, data)
    return terrain, model, data, model.body(go2.spec.base_link).id


def _to_world(data, base, points_b):
    R = data.xmat[base].reshape(3, 3)
    return data.xpos[base] + points_b @ R.T


@pytest.mark.parametrize("spec", ["flat", "slope20", "stairs12", "rough5", "gaps10"])
def test_noise_free_scan_lies_on_the_terrain(go2, spec):
    """Every hit, placed in the world by the true pose, is on the terrain's surface: at its
    height, or on a vertical face (a riser, a gap's wall) where the height jumps."""
    terrain, model, data, base = _world(go2, spec)
    cfg = PerceptionConfig(enabled=True, noise=0.0)
    scanner = HeightScanner(model, data, base, cfg, go2.nominal_height)
    w = _to_world(data, base, scanner.scan())
    hit = ~np.isnan(w[:, 0])
    assert hit.mean() > 0.95
    x, y, z = w[hit].T
    on_top = np.abs(z - terrain.height(x, y)) < 1e-6
    d = 1e-4  # a wall: the surface passes z between the heights just before and after x
    lo = np.minimum(terrain.height(x - d, y), terrain.height(x + d, y))
    hi = np.maximum(terrain.height(x - d, y), terrain.height(x + d, y))
    on_wall = (z >= lo - 1e-6) & (z <= hi + 1e-6) & (hi - lo > 0.01)
    assert (on_top | on_wall).all()
    if spec in ("flat", "slope20"):
        assert on_top.all()


def test_range_noise_has_its_standard_deviation_and_range_cuts(go2):
    _, model, data, base = _world(go2, "flat")
    clean = HeightScanner(model, data, base, PerceptionConfig(noise=0.0), go2.nominal_height)
    noisy = HeightScanner(model, data, base, PerceptionConfig(noise=0.01), go2.nominal_height,
                          seed=5)
    ref = clean.scan().copy()
    err = np.concatenate([np.linalg.norm(noisy.scan() - ref, axis=1) *
                          np.sign(np.einsum("ij,ij->i", noisy.points - ref, clean.directions))
                          for _ in range(20)])
    assert err.std() == pytest.approx(0.01, rel=0.1) and abs(err.mean()) < 1e-3
    short = HeightScanner(model, data, base, PerceptionConfig(range=0.45, noise=0.0),
                          go2.nominal_height)
    pts = short.scan()
    dist = np.linalg.norm(pts - np.asarray(short.config.sensor_pos), axis=1)
    assert np.isnan(pts[:, 0]).any() and (dist[~np.isnan(dist)] <= 0.45).all()


def test_the_scanner_does_not_see_the_robot(go2):
    """A ray aimed through the front-right foot meets the floor under it."""
    _, model, data, base = _world(go2, "flat")
    foot = data.site_xpos[model.site("foot_FR").id]
    cfg = PerceptionConfig(noise=0.0)
    scanner = HeightScanner(model, data, base, cfg, go2.nominal_height)
    R = data.xmat[base].reshape(3, 3)
    origin = data.xpos[base] + R @ np.asarray(cfg.sensor_pos)
    aim = (foot - origin) / np.linalg.norm(foot - origin)
    scanner.directions = np.tile(aim @ R, (scanner.n, 1))  # body-frame directions
    w = _to_world(data, base, scanner.scan())
    np.testing.assert_allclose(w[:, 2], 0.0, atol=1e-9)  # the floor, past the foot sphere


def test_kalman_fusion_of_one_cell_is_the_running_mean():
    """Equal measurement variances: the height is the mean and the variance sigma^2 / n
    (no drift); a measurement beyond 3 standard deviations replaces the cell."""
    m = ElevationMap(0.02, 1.0, noise=0.01, drift=0.0)
    R, p = np.eye(3), np.zeros(3)
    z = np.array([0.10, 0.11, 0.095, 0.105, 0.1])
    for value in z:
        m.fuse(np.array([[0.031, 0.051, value]]), R, p)
    i, j = 1 % m.N, 2 % m.N
    assert m.h[i, j] == pytest.approx(z.mean(), abs=1e-12)
    assert m.var[i, j] == pytest.approx(1e-4 / z.size, rel=1e-12)
    m.fuse(np.array([[0.031, 0.051, 0.3]]), R, p)  # 0.2 m off: a new surface
    assert m.h[i, j] == 0.3 and m.var[i, j] == pytest.approx(1e-4)
    np.testing.assert_allclose(m.heights(np.array([0.035, 0.5]), np.array([0.05, 0.5])),
                               [0.3, np.nan])


def test_drift_lets_new_measurements_take_over():
    """With drift q per scan the prior variance, 10 scans after the last update (9 idle
    scans and this one), is var + 10 q."""
    m = ElevationMap(0.05, 1.0, noise=0.01, drift=1e-4)
    R, p = np.eye(3), np.zeros(3)
    pt = np.array([[0.01, 0.01, 0.0]])
    m.fuse(pt, R, p)
    for _ in range(9):  # idle scans
        m.fuse(np.array([[np.nan, np.nan, np.nan]]), R, p)
    m.fuse(pt + np.array([0.0, 0.0, 0.02]), R, p)
    prior, var_m = 1e-4 + 10 * 1e-4, 1e-4
    assert m.h[0, 0] == pytest.approx(0.02 * prior / (prior + var_m), abs=1e-12)


def test_the_map_rolls_and_places_points_with_the_pose():
    m = ElevationMap(0.1, 1.0, noise=0.001, drift=0.0)
    yaw = np.pi / 2
    R = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    m.fuse(np.array([[0.25, 0.0, -0.3]]), R, np.array([5.0, 2.0, 0.4]))  # -> (5, 2.25, 0.1)
    assert m.heights(np.array([5.05]), np.array([2.25]))[0] == pytest.approx(0.1)
    # 1 m (N cells) further along x: the same storage slot, another cell: unknown
    assert np.isnan(m.heights(np.array([6.05]), np.array([2.25]))[0])
    m.fuse(np.array([[0.25, -1.0, -0.35]]), R, np.array([5.0, 2.0, 0.4]))  # -> (6, 2.25)
    assert m.heights(np.array([6.05]), np.array([2.25]))[0] == pytest.approx(0.05)
    assert np.isnan(m.heights(np.array([5.05]), np.array([2.25]))[0])  # left behind


@pytest.fixture(scope="module")
def stairs_walk(go2):
    cfg = get_entry("mpc").apply_command(default_config("mpc", go2), gait="trot", vx=0.5)
    cfg = dataclasses.replace(cfg, perception=PerceptionConfig(enabled=True))
    terrain = parse_terrain("stairs8")
    controller = make_controller("mpc", go2, cfg)
    result = Simulator(go2, SimConfig(duration=1.6, initial="stand"), terrain).run(controller)
    return terrain, controller, result


def test_the_map_of_a_walk_matches_the_stairs(stairs_walk):
    terrain, controller, _ = stairs_walk
    m = controller.terrain_map.map
    known = m.ki > -(2**62)
    x, y = (m.ki[known] + 0.5) * m.res, (m.kj[known] + 0.5) * m.res
    err = np.abs(m.h[known] - terrain.height(x, y))
    assert known.sum() > 500 and x.max() > terrain.config.start_x + 0.3
    assert np.median(err) < 0.003
    # cells away from the risers (more than a cell from an edge) are within 1.5 cm
    edges = terrain.config.start_x + terrain.config.run * np.arange(terrain.config.steps)
    away = np.min(np.abs(x[:, None] - edges[None, :]), axis=1) > 1.5 * m.res
    assert np.percentile(err[away], 99) < 0.015


def test_the_logged_height_map_is_the_map_under_the_log_grid(stairs_walk, go2):
    terrain, controller, result = stairs_walk
    f = result.log.frame
    c = controller.config.perception
    gx, gy = log_grid(c)
    cols = [f"ctrl.hmap.{k}" for k in range(gx.size)]
    assert set(cols) <= set(f.columns) and "ctrl.hmap.t" in f.columns
    assert np.isfinite(f[cols].to_numpy()).all()  # logs hold no NaN: unseen cells filled
    stamps = np.unique(f["ctrl.hmap.t"].to_numpy())
    np.testing.assert_allclose(np.diff(stamps), 1 / c.log_hz)  # decimated to log_hz
    row = f.iloc[-1]
    z = row[cols].to_numpy(float)
    assert row["ctrl.hmap.unseen"] < 0.5 * len(cols)
    seen = np.ones(len(cols), bool)  # the filled cells hold the ground plane: close too
    p = result.log.field("base_pos")[f.index[f["ctrl.hmap.t"] == row["ctrl.hmap.t"]][0]]
    quat = result.log.field("base_quat")[f.index[f["ctrl.hmap.t"] == row["ctrl.hmap.t"]][0]]
    w, qx, qy, qz = quat
    yaw = np.arctan2(2 * (w * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
    X = p[0] + np.cos(yaw) * gx - np.sin(yaw) * gy
    Y = p[1] + np.sin(yaw) * gx + np.cos(yaw) * gy
    truth = terrain.height(X, Y) - p[2]
    assert np.median(np.abs(z[seen] - truth[seen])) < 0.01


def test_a_perception_log_reads_back(stairs_walk, tmp_path):
    from invopt.log import Log

    _, _, result = stairs_walk
    back = Log.read(result.log.write(tmp_path / "seen.parquet"))
    assert "ctrl.hmap.unseen" in back.frame.columns


def test_perception_needs_a_world_and_valid_settings(go2):
    cfg = dataclasses.replace(default_config("mpc", go2),
                              perception=PerceptionConfig(enabled=True))
    controller = make_controller("mpc", go2, cfg)
    controller.reset(go2.standing_state())
    with pytest.raises(ConfigError, match=r"has no world to scan; run the controller in "
                                          r"controllers.sim.Simulator"):
        controller.step(go2.standing_state())
    for changes, match in (({"resolution": 0.0}, r"perception.resolution: expected a posit"),
                           ({"noise": -1.0}, r"perception.noise: expected a number >= 0"),
                           ({"scan_x": (1.0, 0.5)}, r"perception.scan_x: expected \(low, hi"),
                           ({"map_size": 1.0}, r"perception.map_size: expected more than")):
        with pytest.raises(ConfigError, match=match):
            TerrainMap(PerceptionConfig(enabled=True, **changes), 500.0, go2.nominal_height)
    # the rates against the control rate: the containing config's check, run by from_dict
    # and by the controller
    fast = dataclasses.replace(cfg, perception=PerceptionConfig(enabled=True, update_hz=1000.0))
    with pytest.raises(ConfigError, match=r"perception.update_hz / log_hz: expected at most "
                                          r"the control rate 500 Hz, found 1000 / 10 Hz"):
        fast.check()
    with pytest.raises(ConfigError, match=r"at most the control rate 500 Hz"):
        make_controller("mpc", go2, fast)
    with pytest.raises(ConfigError, match=r"at most the control rate 200 Hz"):
        from_dict({"control_hz": 200.0, "perception": {"enabled": True, "update_hz": 250.0}},
                  type(cfg), base=cfg)
    dataclasses.replace(fast, perception=dataclasses.replace(fast.perception,
                                                             enabled=False)).check()  # off


def test_blind_runs_log_no_height_map(go2):
    cfg = get_entry("mpc").apply_command(default_config("mpc", go2), vx=0.3)
    log = Simulator(go2, SimConfig(duration=0.1, initial="stand")).run(
        make_controller("mpc", go2, cfg)).log
    assert not any(c.startswith("ctrl.hmap") for c in log.frame.columns)
