"""Terrains: geometry in the compiled model, ground height against MuJoCo's ray cast,
resting bodies (friction on a slope, spheres, the standing robot), seeds, errors."""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from controllers.base import JointCommand
from controllers.experiments.registry import make_controller
from controllers.sim import SimConfig, Simulator
from controllers.sim.terrain import (
    NOSLIP_ITERATIONS,
    TERRAINS,
    Flat,
    Rough,
    RoughConfig,
    Slope,
    SlopeConfig,
    StairsConfig,
    make_terrain,
    terrain_from_config,
)
from invopt.errors import ConfigError, UnknownNameError

G = 9.81


def world(terrain, mu=0.9, body=None):
    """A world of a floor (named like the robot world's), ``terrain`` and an optional body."""
    ms = mujoco.MjSpec()
    ms.option.timestep = 0.001
    ms.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    ms.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05],
                          friction=[mu, 0.005, 0.0001], condim=3, contype=1, conaffinity=2)
    terrain(ms)
    if body is not None:
        body(ms, mu)
    model = ms.compile()
    return model, mujoco.MjData(model)


def ray_height(model, data, x, y, top=3.0):
    """Ground height from a downward ray (MuJoCo's own geometry)."""
    geomid = np.zeros(1, np.int32)
    return top - mujoco.mj_ray(model, data, np.array([x, y, top]), np.array([0.0, 0, -1]),
                               None, 1, -1, geomid)


@pytest.mark.parametrize(("name", "params"), [
    ("flat", {}), ("slope", {}), ("stairs", {}), ("rough", {"amplitude": 0.03, "seed": 3}),
    ("slope", {"angle_deg": 20.0, "start_x": 0.5, "length": 2.0, "top": 1.5}),
    ("stairs", {"rise": 0.15, "steps": 5, "landing": 1.0, "descend": True}),
    ("gaps", {}), ("mix", {"seed": 1}), ("mix", {"seed": 2, "segments": 8})])
def test_height_is_the_surface_mujoco_collides_with(name, params):
    terrain = make_terrain(name, **params)
    model, data = world(terrain)
    mujoco.mj_forward(model, data)
    pts = np.random.default_rng(0).uniform([-1.6, -1.7], [9.0, 1.7], (600, 2))
    expected = np.array([ray_height(model, data, x, y) for x, y in pts])
    np.testing.assert_allclose(terrain.height(pts[:, 0], pts[:, 1]), expected, atol=1e-8)
    assert model.opt.noslip_iterations == NOSLIP_ITERATIONS


def test_compiled_geometry_matches_the_configs():
    c = SlopeConfig(angle_deg=12.0)
    model, _ = world(make_terrain("slope", angle_deg=12.0))
    g = model.geom("terrain_slope")
    a = math.radians(12.0)
    np.testing.assert_allclose(g.quat, [math.cos(a / 2), 0, -math.sin(a / 2), 0], atol=1e-12)
    np.testing.assert_allclose(g.size[:2], [c.length / 2 / math.cos(a), c.width / 2])
    s = StairsConfig(steps=4)
    model, _ = world(make_terrain("stairs", steps=4))
    tops = [model.geom(f"terrain_step{i}").pos[2] + model.geom(f"terrain_step{i}").size[2]
            for i in range(1, 5)]
    np.testing.assert_allclose(tops, s.rise * np.arange(1, 5))
    rough = make_terrain("rough", amplitude=0.02)
    model, _ = world(rough)
    nrow, ncol = rough.grid.shape
    assert (model.hfield_nrow[0], model.hfield_ncol[0]) == (nrow, ncol) == (76, 151)
    np.testing.assert_allclose(model.hfield_size[0], [3.0, 1.5, 0.02, Rough.BASE_DEPTH])
    np.testing.assert_allclose(model.hfield_data, rough.grid.ravel(), atol=1e-7)
    model, _ = world(Flat())
    assert model.ngeom == 1  # the floor only


def test_rough_terrain_is_seeded_bounded_and_tapered():
    a, b, c = (make_terrain("rough", seed=s, amplitude=0.03).grid for s in (7, 7, 8))
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 0.2
    assert a.min() == 0.0 and a.max() == 1.0  # heights span [0, amplitude]
    edges = np.concatenate([a[0], a[-1], a[:, 0], a[:, -1]])
    np.testing.assert_array_equal(edges, 0.0)  # continuous with the floor
    x = np.linspace(-1.4, 4.4, 400)
    h = make_terrain("rough", seed=7, amplitude=0.03).height(x, 0.3 * np.ones_like(x))
    assert 0.0 <= h.min() and h.max() <= 0.03 and np.ptp(h) > 0.01


def _box(ms, mu):
    b = ms.worldbody.add_body(name="box", pos=[0, 0, 0])
    b.add_freejoint()
    b.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.1, 0.1, 0.05], mass=2.0, contype=2,
               conaffinity=0, condim=3, friction=[mu, 0.005, 0.0001])


def _box_on_slope(mu, angle_deg, seconds=1.0):
    terrain = make_terrain("slope", angle_deg=angle_deg)
    model, data = world(terrain, mu=mu, body=_box)
    a = math.radians(angle_deg)
    n = np.array([-math.sin(a), 0.0, math.cos(a)])
    data.qpos[:3] = np.array([0.0, 0.0, terrain.height(0.0, 0.0)]) + 0.05 * n
    data.qpos[3:7] = [math.cos(a / 2), 0, -math.sin(a / 2), 0]
    mujoco.mj_forward(model, data)
    mujoco.mj_step(model, data, 200)  # let the contact settle
    p0, v0 = data.qpos[:3].copy(), data.qvel[:3].copy()
    mujoco.mj_step(model, data, round(seconds * 1000) - 200)
    return model, data, n, p0, v0


def test_box_sticks_on_a_slope_when_friction_exceeds_its_tangent():
    """mu = 0.9 > tan 10 deg: no slide; the contact normal is (-sin a, 0, cos a)."""
    _model, data, n, p0, _ = _box_on_slope(0.9, 10.0)
    assert np.linalg.norm(data.qpos[:3] - p0) < 2e-4  # m over 0.8 s
    assert np.linalg.norm(data.qvel[:3]) < 1e-3
    assert data.ncon >= 1
    for k in range(data.ncon):
        normal = data.contact.frame[k][:3]
        np.testing.assert_allclose(np.sign(normal @ n) * normal, n, atol=1e-9)


def test_box_slides_with_the_coulomb_acceleration_when_friction_is_low():
    """mu = 0.1 < tan 10 deg: acceleration down the slope g (sin a - mu cos a)."""
    mu, a = 0.1, math.radians(10.0)
    _model, data, _n, _p0, v0 = _box_on_slope(mu, 10.0, seconds=0.6)
    downhill = np.array([-math.cos(a), 0.0, -math.sin(a)])
    accel = (data.qvel[:3] - v0) @ downhill / 0.4
    assert accel == pytest.approx(G * (math.sin(a) - mu * math.cos(a)), rel=0.02)


def _ball(ms, mu, x=0.0, y=0.0, r=0.01):
    """A ball that can only move vertically (a slide joint), above (x, y)."""
    b = ms.worldbody.add_body(name="ball", pos=[x, y, 0.0])
    b.add_joint(type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, 1], name="z")
    b.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[r, 0, 0], mass=0.2, contype=2,
               conaffinity=0, condim=3, friction=[mu, 0.005, 0.0001])


@pytest.mark.parametrize(("name", "x", "y"), [("stairs", 0.75, 0.2), ("stairs", 1.4, -0.5),
                                              ("rough", 1.3, 0.4), ("slope", 0.0, 0.0)])
def test_dropped_ball_rests_on_the_ground_height(name, x, y):
    terrain = make_terrain(name)
    r = 0.01
    model, data = world(terrain, body=lambda ms, mu: _ball(ms, mu, x, y, r))
    normal_z = terrain.normal(x, y)[2]
    data.qpos[0] = terrain.height(x, y) + r / normal_z + 0.05
    mujoco.mj_step(model, data, 1500)
    assert abs(data.qvel[0]) < 1e-3
    # contact on a plane of normal n: the centre is r / n_z above h(x, y) (rough: local plane)
    assert data.qpos[0] == pytest.approx(terrain.height(x, y) + r / normal_z, abs=5e-4)


@pytest.mark.parametrize("name", ["slope", "stairs", "rough"])
def test_standing_robot_rests_on_each_terrain(go2, name):
    """Position stand placed on the terrain: all feet down, height above ground as on flat
    (slope: the stance is perpendicular to it, so the vertical height is h_nom / cos a)."""
    terrain = make_terrain(name)
    sim = Simulator(go2, SimConfig(duration=1.5, initial="stand"), terrain)
    result = sim.run(make_controller("position", go2))
    assert not result.fell
    log = result.log
    assert log.field("contact")[-100:].all()
    p = log.field("base_pos")[-1]
    above = p[2] - float(terrain.height(p[0], p[1]))
    _w, qx, qy, _ = log.field("base_quat")[-1]
    tilt = math.acos(1 - 2 * (qx * qx + qy * qy))
    if name == "slope":
        a = math.radians(terrain.config.angle_deg)
        assert tilt == pytest.approx(a, abs=0.01)
        assert above * math.cos(a) == pytest.approx(go2.nominal_height, abs=4e-3)
        feet = log.field("foot_pos")
        assert np.abs(feet[-1] - feet[-250]).max() < 5e-4  # m in 0.5 s: the feet do not creep
    else:
        assert tilt < 0.03
        assert above == pytest.approx(go2.nominal_height, abs=4e-3 + 0.5 * 0.025)


def test_placement_puts_every_foot_on_a_slope(go2):
    terrain = make_terrain("slope", angle_deg=15.0)
    state = terrain.place(go2, go2.standing_state())
    feet = go2.foot_positions(state)
    a = math.radians(15.0)
    gap = (feet[:, 2] - terrain.height(feet[:, 0], feet[:, 1])) * math.cos(a)
    np.testing.assert_allclose(gap, go2.foot_radius, atol=1e-9)


@dataclasses.dataclass(frozen=True)
class LimpConfig:
    pass


class Limp:
    """Zero torque: the robot collapses."""

    name, control_hz, config = "limp", 500.0, LimpConfig()

    def reset(self, state):
        pass

    def step(self, state):
        return JointCommand.torque(np.zeros(12))


def test_fall_is_judged_by_height_above_the_local_ground(go2):
    """On the slope the ground under the base is 0.18 m high: a collapse to about 0.1 m
    above it is a fall with a 0.2 m limit, although the absolute height stays above it."""
    terrain = make_terrain("slope")
    cfg = SimConfig(duration=2.0, initial="stand", fall_height_min=0.2)
    result = Simulator(go2, cfg, terrain).run(Limp())
    assert result.fell and "base height" in result.log.meta.fall["reason"]
    p = result.log.field("base_pos")[-1]
    assert p[2] > 0.2 > p[2] - terrain.height(p[0], p[1])


def test_registry_names_and_configs_round_trip():
    assert set(TERRAINS) == {"flat", "slope", "stairs", "rough", "gaps", "mix"}
    for name, cls in TERRAINS.items():
        t = make_terrain(name)
        assert isinstance(t, cls) and t.name == name
        assert type(terrain_from_config(t.config)) is cls
    assert terrain_from_config(RoughConfig(seed=4)).config.seed == 4


@pytest.mark.parametrize(("call", "error", "match"), [
    (lambda: make_terrain("lava"), UnknownNameError, r"unknown terrain 'lava'; valid names: flat"),
    (lambda: make_terrain("slope", angle=3), ConfigError, r"unknown key\(s\) angle; valid keys"),
    (lambda: make_terrain("slope", angle_deg=60), ConfigError, r"angle in \(0, 45\) degrees"),
    (lambda: make_terrain("slope", length=-1.0), ConfigError, r"'length': expected a positive"),
    (lambda: make_terrain("stairs", steps=0), ConfigError, r"'steps': expected an integer >= 1"),
    (lambda: make_terrain("stairs", rise=0.0), ConfigError, r"'rise': expected a positive"),
    (lambda: make_terrain("rough", amplitude=0.0), ConfigError, r"'amplitude': expected a pos"),
    (lambda: make_terrain("rough", size=(0.5, 3.0)), ConfigError, r"'size': expected \(x, y\)"),
    (lambda: make_terrain("rough", margin=-0.1), ConfigError, r"'margin': expected >= 0 m"),
    (lambda: Slope(StairsConfig()), ConfigError, r"expected a SlopeConfig, found StairsConfig"),
    (lambda: terrain_from_config(3), ConfigError, r"expected one of FlatConfig.*found int"),
])
def test_bad_terrains_raise_typed_errors(call, error, match):
    with pytest.raises(error, match=match):
        call()


def test_terrain_needs_the_robot_worlds_floor():
    ms = mujoco.MjSpec()
    with pytest.raises(ConfigError, match=r"no geom named 'floor'"):
        make_terrain("stairs")(ms)


def test_terrains_pickle_with_their_config():
    import pickle

    t = make_terrain("rough", seed=5)
    u = pickle.loads(pickle.dumps(t))
    assert dataclasses.asdict(u.config) == dataclasses.asdict(t.config)
    np.testing.assert_array_equal(u.grid, t.grid)


def test_simulate_command_and_cli_take_a_terrain(tmp_path, capsys):
    from cli import main
    from controllers.experiments.scenario import simulate_command

    result = simulate_command("position", duration=0.1, terrain="slope")
    _, qx, qy, _ = result.log.field("base_quat")[0]
    assert math.acos(1 - 2 * (qx * qx + qy * qy)) == pytest.approx(math.radians(10.0), abs=1e-6)
    with pytest.raises(UnknownNameError, match=r"unknown terrain 'lava'"):
        simulate_command("position", duration=0.1, terrain="lava")
    out = tmp_path / "log.parquet"
    assert main(["simulate", "--controller", "position", "--terrain", "lava",
                 "--out", str(out)]) == 2
    assert "unknown terrain 'lava'" in capsys.readouterr().err and not out.exists()


def test_log_metadata_names_the_terrain(go2, tmp_path):
    from invopt.log import Log

    terrain = make_terrain("rough", seed=9, amplitude=0.02)
    log = Simulator(go2, SimConfig(duration=0.05, initial="stand"), terrain).run(
        make_controller("position", go2)).log
    back = Log.read(log.write(tmp_path / "rough.parquet"))
    assert back.meta.extra["terrain"]["name"] == "rough"
    assert back.meta.extra["terrain"]["seed"] == 9
    assert back.meta.extra["terrain"]["amplitude"] == 0.02
    flat_log = Simulator(go2, SimConfig(duration=0.05, initial="stand")).run(
        make_controller("position", go2)).log
    assert "terrain" not in flat_log.meta.extra
