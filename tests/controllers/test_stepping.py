"""Terrain-aware stepping on hand-made elevation maps: footholds away from an edge, the apex
that clears a step on the real swing trajectory, the least-squares ground plane, and a
perception walk over the 12 cm stairs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.perception.elevation import ElevationMap
from controllers.perception.stepping import (
    SpreadCache,
    apex_heights,
    ground_plane,
    select_foothold,
    select_foothold_cached,
)
from controllers.swing import swing_trajectory

RES, RADIUS = 0.02, 0.022


def _map(height, x=(-1.0, 1.5), y=(-0.6, 0.6)):
    """An elevation map with every cell of the box set to ``height(x, y)`` (cell centres)."""
    m = ElevationMap(RES, 3.2, noise=0.001, drift=0.0)
    xs = (np.arange(round(x[0] / RES), round(x[1] / RES)) + 0.5) * RES
    ys = (np.arange(round(y[0] / RES), round(y[1] / RES)) + 0.5) * RES
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    pts = np.stack([X.ravel(), Y.ravel(), height(X.ravel(), Y.ravel())], axis=1)
    m.fuse(pts, np.eye(3), np.zeros(3))
    return m


def _step(edge=0.5, rise=0.12):
    return lambda x, y: np.where(x > edge, rise, 0.0)


def test_a_foothold_at_an_edge_moves_to_level_ground_beyond_the_margin():
    m = _map(_step())
    args = (m.h, m.ki, m.kj, m.res)
    for raibert in (0.49, 0.51, 0.53):  # on, just before and just past the edge
        x, y, z, safe = select_foothold(*args, raibert, 0.1, np.nan, np.nan, 0.10, 0.06,
                                        0.02, 1.0, 4.0, RADIUS)
        assert safe and abs(x - 0.5) >= 0.06 - 1e-9 and abs(x - raibert) <= 0.10 + 1e-9
        assert z == (0.12 if x > 0.5 else 0.0)
    x, y, _, safe = select_foothold(*args, 0.3, 0.1, np.nan, np.nan, 0.10, 0.06, 0.02, 1.0,
                                    4.0, RADIUS)
    assert safe and abs(x - 0.3) < RES and abs(y - 0.1) < RES  # level: the nearest cell
    empty = ElevationMap(RES, 3.2, 0.001, 0.0)
    x, y, z, safe = select_foothold(empty.h, empty.ki, empty.kj, RES, 0.3, 0.1, np.nan, np.nan,
                                    0.10, 0.06, 0.02, 1.0, 4.0, RADIUS)
    assert (x, y, safe) == (0.3, 0.1, False) and math.isnan(z)


def test_the_previous_foothold_wins_a_near_tie():
    m = _map(lambda x, y: np.zeros_like(x))
    args = (m.h, m.ki, m.kj, m.res, 0.30, 0.0)
    free = select_foothold(*args, np.nan, np.nan, 0.10, 0.04, 0.02, 1.0, 4.0, RADIUS)
    held = select_foothold(*args, 0.35, 0.0, 0.10, 0.04, 0.02, 1.0, 4.0, RADIUS)
    assert abs(free[0] - 0.30) < RES and 0.30 < held[0] < 0.35


def test_cached_footholds_equal_the_uncached_ones_across_map_updates():
    """The spread cache is exact: the same choice as the reference kernel for every query,
    on rough ground with an edge, after the map is re-fused (its version changes) and after
    a reset, with the queries walking as a Raibert point does between two scans."""
    rng = np.random.default_rng(4)
    bumps = rng.normal(0.0, 0.003, 4096)

    def rough(x, y, shift=0.0):
        return np.where(x > 0.45, 0.12, 0.0) + bumps[(np.floor(x / RES) * 31 + np.floor(
            y / RES) * 7).astype(int) % 4096] + shift

    m = _map(rough)
    cache = SpreadCache(m.N)
    seen = 0
    for update in range(3):
        if update == 1:  # fused again with other heights: the cached spreads are stale
            pts = np.stack([rng.uniform(-0.2, 1.0, 3000), rng.uniform(-0.3, 0.3, 3000),
                            np.zeros(3000)], axis=1)
            pts[:, 2] = rough(pts[:, 0], pts[:, 1], 0.05)
            m.fuse(pts, np.eye(3), np.zeros(3))
        if update == 2:
            m.reset()
            m.fuse(np.array([[0.3, 0.0, 0.1]]), np.eye(3), np.zeros(3))
        prev = (np.nan, np.nan)
        for x in np.linspace(0.25, 0.65, 60):  # a walking Raibert point, 7 mm a step
            y = 0.05 * math.sin(7.0 * x)
            args = (m.h, m.ki, m.kj, m.res, x, y, *prev, 0.10, 0.06, 0.02, 1.0, 4.0, RADIUS)
            ref = select_foothold(*args)
            got = select_foothold_cached(*args, cache.spread, cache.i, cache.j,
                                         cache.version, m.version)
            assert got[:2] == ref[:2] and got[3] == ref[3]
            assert got[2] == ref[2] or (math.isnan(got[2]) and math.isnan(ref[2]))
            seen += ref[3]
            prev = ref[:2] if ref[3] else prev
    assert seen > 20  # safe footholds were found (the comparison is not all misses)


@pytest.mark.parametrize(("x0", "lift"), [(0.40, 0.0), (0.42, 0.2), (0.30, 0.0)])
def test_the_apex_clears_the_step_on_the_swing_trajectory(x0, lift):
    """The desired foot path with the computed apex stays clearance above the step edge
    (sampled finely, except where the clearance tapers at the touchdown)."""
    rise, clearance, taper = 0.12, 0.04, 0.06
    m = _map(_step(0.5, rise))
    p0 = np.tile([x0, 0.0, RADIUS], (4, 1))
    pf = np.tile([0.65, 0.0, rise + RADIUS], (4, 1))
    out = np.empty(4)
    apex_heights(m.h, m.ki, m.kj, m.res, p0, pf, np.ones(4, bool), 0.08, lift, RADIUS,
                 clearance, taper, 0.5, 64, out)
    assert (out > 0.08).all()
    phase = np.linspace(0.0, 1.0, 2001)
    p, _ = swing_trajectory(p0[0], pf[0], phase, 0.2, out[0], lift)
    over = (p[:, 0] > 0.5 - RADIUS) & (p[:, 0] < pf[0, 0] - taper)  # over the step, off taper
    assert over.any()
    # the foot sphere clears the edge by the clearance less 1.5 cm: the map's 2 cm cells
    # count when their centres lie under the foot, so the riser's cell is seen only from
    # half a cell inside the sphere's rim (measured 1.2 cm), and the path is sampled
    assert (p[over, 2] - RADIUS >= rise + clearance - 0.015).all()
    assert (p[over, 2] - RADIUS > rise).all()  # never into the step
    flat = _map(lambda x, y: np.zeros_like(x))
    apex_heights(flat.h, flat.ki, flat.kj, flat.res, p0, np.tile([0.6, 0.0, RADIUS], (4, 1)),
                 np.ones(4, bool), 0.08, lift, RADIUS, clearance, taper, 0.5, 64, out)
    np.testing.assert_allclose(out, 0.08)  # nothing to clear: the nominal apex


@pytest.mark.parametrize("lift", [0.0, 0.2])
def test_a_touchdown_target_below_the_ground_does_not_raise_the_apex_on_flat_ground(lift):
    """The stack aims a touchdown ``touchdown_depth`` (2 cm) below the surface and lifts off
    a foot pressed a few mm in: the clearance tapers to those offsets at the ends, so a flat
    swing keeps the nominal apex (the clearance tapered to 0 gave the 0.5 m cap here, and
    every swing of the perception trot on a flat tread the hip's reach, about 0.2 m)."""
    flat = _map(lambda x, y: np.zeros_like(x))
    p0 = np.tile([0.2, 0.0, RADIUS - 0.003], (4, 1))
    pf = np.tile([0.4, 0.0, RADIUS - 0.02], (4, 1))
    out = np.empty(4)
    apex_heights(flat.h, flat.ki, flat.kj, flat.res, p0, pf, np.ones(4, bool), 0.08, lift,
                 RADIUS, 0.04, 0.06, 0.5, 64, out)
    np.testing.assert_allclose(out, 0.08)
    step = _map(_step(0.5, 0.12))  # a step on the way still raises it, as deep a touchdown
    pf[:, 0], pf[:, 2] = 0.65, 0.12 + RADIUS - 0.02
    p0[:, 0] = 0.42
    apex_heights(step.h, step.ki, step.kj, step.res, p0, pf, np.ones(4, bool), 0.08, lift,
                 RADIUS, 0.04, 0.06, 0.5, 64, out)
    assert (out > 0.12).all()


def test_the_ground_plane_of_a_planar_map_is_that_plane():
    m = _map(lambda x, y: 0.1 + 0.2 * x - 0.1 * y)
    a, b, c, n = ground_plane(m.h, m.ki, m.kj, m.res, 0.2, 0.05, 0.3, -0.35, 0.45, -0.15, 0.15)
    assert n > 100
    np.testing.assert_allclose([a, b, c], [0.1, 0.2, -0.1], atol=1e-9)
    empty = ElevationMap(RES, 3.2, 0.001, 0.0)
    assert math.isnan(ground_plane(empty.h, empty.ki, empty.kj, RES, 0, 0, 0, -0.3, 0.3, -0.1,
                                   0.1)[0])


@pytest.mark.parametrize("yaw", [0.0, 0.3, 1.2, math.pi / 2, 2.5, -2.0])
def test_the_ground_plane_uses_exactly_the_known_cells_in_its_rectangle(yaw):
    """Against NumPy's least squares over the cells whose centres lie in the heading-frame
    rectangle (an independent selection of the cells): the kernel's scan of the
    rectangle's bounding box neither misses nor adds one, at any heading."""
    rng = np.random.default_rng(7)
    m = _map(lambda x, y: 0.05 * x - 0.02 * y + rng.normal(0.0, 0.01, x.shape))
    m.ki[::5, ::3] = -(10**6)  # holes: cells the map has not seen
    bx, by = 0.21, -0.07
    got = ground_plane(m.h, m.ki, m.kj, m.res, bx, by, yaw, -0.35, 0.45, -0.15, 0.15)
    N = m.N
    i, j = np.meshgrid(np.arange(-80, 80), np.arange(-80, 80), indexing="ij")
    x, y = (i + 0.5) * RES, (j + 0.5) * RES
    u = math.cos(yaw) * (x - bx) + math.sin(yaw) * (y - by)
    v = -math.sin(yaw) * (x - bx) + math.cos(yaw) * (y - by)
    a, b = i % N, j % N
    known = (m.ki[a, b] == i) & (m.kj[a, b] == j)
    sel = known & (u >= -0.35) & (u <= 0.45) & (v >= -0.15) & (v <= 0.15)
    coef, *_ = np.linalg.lstsq(np.column_stack([np.ones(sel.sum()), x[sel], y[sel]]),
                               m.h[a, b][sel], rcond=None)
    assert got[3] == sel.sum() > 100
    np.testing.assert_allclose(got[:3], coef, rtol=1e-9, atol=1e-12)


@pytest.mark.slow
def test_perception_walks_up_and_down_the_8_cm_stairs(go2):
    """Blind, the trot falls on the first steps (bench/terrain.py: 0 of 10 seeds); with
    perception it crosses (10 of 10 there, and on the 12 and 15 cm stairs)."""
    from controllers.experiments.registry import get_entry, make_controller
    from controllers.sim import SimConfig, Simulator
    from controllers.sim.terrain_spec import parse_terrain
    from invopt.config import load_toml

    entry = get_entry("mpc")
    cfg = load_toml("bench/configs/perception.toml", entry.config_class,
                    base=entry.default_config(go2))
    cfg = entry.apply_command(cfg, vx=0.5).with_mpc(max_solve_time=1e3)
    terrain = parse_terrain("stairs8", seed=0)
    result = Simulator(go2, SimConfig(duration=12.0, initial="stand"), terrain).run(
        make_controller("mpc", go2, cfg))
    assert not result.fell
    assert result.log.field("foot_pos")[-1, :, 0].min() > terrain.feature()[1]
