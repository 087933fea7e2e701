"""Terrain specs and presets (the issue's numbers), seeded draws, stairs down, courses
(gaps, the random mix), placement across a step edge, and the spec's error paths."""

from __future__ import annotations

import itertools
import subprocess
import sys

import numpy as np
import pytest

from controllers.sim.terrain import make_terrain
from controllers.sim.terrain_spec import PRESETS, parse_terrain, terrain_names
from controllers.sim.terrain_text import describe
from invopt.errors import ConfigError, UnknownNameError


@pytest.mark.parametrize(("name", "rise"), [("stairs8", 0.08), ("stairs12", 0.12),
                                            ("stairs15", 0.15)])
def test_stair_presets_go_up_five_steps_over_a_landing_and_down(name, rise):
    t = parse_terrain(name)
    c = t.config
    assert (c.rise, c.run, c.steps, c.descend) == (rise, 0.30, 5, True)
    x0, land = c.start_x, c.start_x + 5 * 0.3 + c.landing
    # tread centres: up 1..5 rises, the landing at 5, then 4..1 down, then the floor
    up = [x0 + (i + 0.5) * 0.3 for i in range(5)]
    down = [land + (j + 0.5) * 0.3 for j in range(5)]
    np.testing.assert_allclose(t.height(np.array(up), 0.0), rise * np.arange(1, 6))
    np.testing.assert_allclose(t.height(np.array(down), 0.0), rise * np.array([4, 3, 2, 1, 0]))
    assert t.height(land - 0.5, 0.0) == pytest.approx(5 * rise)
    assert t.feature() == pytest.approx((x0, land + 4 * 0.3))
    assert describe(t).startswith(f"stairs, 5 steps of {100 * rise:g} cm x 30 cm up")


def test_other_presets_hold_the_issue_numbers():
    assert parse_terrain("slope20").config.angle_deg == 20.0
    assert parse_terrain("rough5").config.amplitude == 0.05
    gaps = parse_terrain("gaps10")
    c = gaps.config
    assert (c.gap, c.count) == (0.10, 4)
    period = c.gap + c.platform
    gap_mid = c.start_x + c.gap / 2 + period * np.arange(4)
    platform_mid = c.start_x + c.gap + c.platform / 2 + period * np.arange(3)
    np.testing.assert_array_equal(gaps.height(gap_mid, 0.0), 0.0)  # down to the floor
    np.testing.assert_array_equal(gaps.height(platform_mid, 0.0), c.depth)
    assert gaps.height(c.start_x - 1e-3, 0.0) == gaps.height(c.start_x + c.gap + 1e-3, 0.0)
    assert gaps.feature() == pytest.approx((0.5, 0.5 + 4 * 0.1 + 3 * 0.5))
    assert set(PRESETS) <= set(terrain_names())


def test_seeded_presets_move_the_feature_and_seed_the_random_terrains():
    starts = [parse_terrain("stairs12", seed=s).config.start_x for s in range(20)]
    assert len(set(starts)) == 20 and 0.5 <= min(starts) and max(starts) < 0.8
    assert parse_terrain("stairs12", seed=3).config == parse_terrain("stairs12", seed=3).config
    assert parse_terrain("stairs12").config.start_x == 0.5  # no seed: the preset as listed
    assert parse_terrain("stairs12:start_x=0.7", seed=3).config.start_x == 0.7  # given: kept
    assert parse_terrain("mix", seed=4).config.seed == 4
    assert parse_terrain("rough5", seed=4).config.seed == 4
    mixes = [parse_terrain("mix", seed=s) for s in range(8)]
    assert len({m.profile for m in mixes}) == 8
    for m in mixes:  # never below the floor, every piece contiguous
        assert min(min(p.z0, p.z1) for p in m.profile) >= 0.0
        assert all(abs(p.x1 - q.x0) < 1e-12 for p, q in itertools.pairwise(m.profile))


def test_spec_keys_override_the_preset_and_parse_as_toml():
    t = parse_terrain("stairs:rise=0.1, steps=4, descend=true")
    assert (t.config.rise, t.config.steps, t.config.descend) == (0.1, 4, True)
    r = parse_terrain("rough:size=[3.0, 2.0], amplitude=0.04")
    assert r.config.size == (3.0, 2.0)
    assert parse_terrain("stairs12:landing=2.0").config.landing == 2.0


def test_a_stand_across_a_step_edge_is_placed_on_all_four_feet(go2):
    t = parse_terrain("stairs:start_x=0.0")
    state = t.place(go2, go2.standing_state())
    feet = go2.foot_positions(state)
    ground = t.height(feet[:, 0], feet[:, 1])
    assert sorted(ground.tolist()) == [0.0, 0.0, 0.08, 0.08]
    gap = feet[:, 2] - ground
    np.testing.assert_allclose(gap, go2.foot_radius, atol=2e-3)  # pitched, all four down
    assert t.stand_check(feet[:, :2]) is None
    level = parse_terrain("stairs")
    assert "one level" in level.stand_check(go2.foot_positions(go2.standing_state())[:, :2])


@pytest.mark.parametrize(("spec", "error", "match"), [
    ("stairs:rise=-0.1", ConfigError, r"terrain key 'rise': expected a positive finite number, "
                                      r"found -0.1"),
    ("stairs12:rise=-0.12", ConfigError, r"'rise': expected a positive"),
    ("lava", UnknownNameError, r"unknown terrain 'lava'; valid names: flat, .*stairs12"),
    ("stairs:rise", ConfigError, r"expected NAME:key=value, key=value"),
    ("stairs:height=0.1", ConfigError, r"unknown key\(s\) height; valid keys"),
    ("stairs:steps=2.5", ConfigError, r"'steps': expected an integer >= 1"),
    ("rough:size=3", ConfigError, r"terrain spec 'rough:size=3'"),
    ("gaps:gap=0", ConfigError, r"'gap': expected a positive"),
    ("mix:segments=0", ConfigError, r"'segments': expected an integer >= 1"),
    ("slope:top=-1", ConfigError, r"'top': expected a finite number >= 0"),
    ("", ConfigError, r"expected NAME or NAME:key=value"),
])
def test_bad_specs_raise_one_clear_error(spec, error, match):
    with pytest.raises(error, match=match):
        parse_terrain(spec)


@pytest.mark.parametrize(("spec", "match"), [
    ("stairs:rise=-0.1", "terrain key 'rise': expected a positive finite number"),
    ("volcano", "unknown terrain 'volcano'"),
])
def test_cli_refuses_a_bad_terrain_in_one_line_and_writes_nothing(tmp_path, spec, match):
    out = tmp_path / "log.parquet"
    proc = subprocess.run([sys.executable, "-m", "cli", "simulate", "--controller", "mpc",
                           "--terrain", spec, "--duration", "0.1", "--out", str(out)],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and match in lines[0] and not out.exists()


def test_simulate_takes_a_preset_drawn_from_its_seed(tmp_path):
    from controllers.experiments.scenario import simulate_command

    a = simulate_command("position", duration=0.05, terrain="stairs12", seed=1)
    b = simulate_command("position", duration=0.05, terrain="stairs12", seed=2)
    ta, tb = a.log.meta.extra["terrain"], b.log.meta.extra["terrain"]
    assert ta["name"] == "stairs" and ta["rise"] == 0.12 and ta["start_x"] != tb["start_x"]
    assert make_terrain("stairs", **{k: v for k, v in ta.items() if k != "name"}).config == \
        parse_terrain("stairs12", seed=1).config


def test_a_list_of_specs_keeps_each_specs_keys():
    from controllers.sim.terrain_spec import split_specs

    assert split_specs("flat,stairs:rise=0.1, steps=4,gaps10") == [
        "flat", "stairs:rise=0.1, steps=4", "gaps10"]
    assert split_specs("stairs12") == ["stairs12"]
