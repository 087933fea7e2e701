"""Gait table and fixed-clock scheduler against hand-computed schedules."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.gait import GAITS, N_SEGMENTS, Gait, GaitConfig, make_gait
from invopt.errors import ConfigError, UnknownNameError


def test_table_is_mits():
    assert GAITS["trot"] == ((0, 5, 5, 0), 5)
    assert GAITS["gallop"] == ((0, 2, 7, 9), 4)
    assert GAITS["walk"] == ((0, 3, 5, 8), 5)
    assert GAITS["stand"] == ((0, 0, 0, 0), 10)
    assert set(GAITS) == {"trot", "trot_running", "bound", "pronk", "pace", "gallop", "walk",
                          "stand"}


def test_trot_phase_by_hand():
    gait = make_gait(GaitConfig("trot", 0.26))
    ph = gait.phase(0.01)
    # FR, HL: offset 0, phase 0.01 / 0.26 of the cycle, stance for the first half.
    np.testing.assert_array_equal(ph.contact, [True, False, False, True])
    np.testing.assert_allclose(ph.stance_phase[[0, 3]], 0.01 / 0.13)
    # FL, HR: offset 5 segments = half a cycle; swing started at t = 0 (phase 0.5).
    np.testing.assert_allclose(ph.swing_phase[[1, 2]], 0.01 / 0.13)
    np.testing.assert_allclose(ph.swing_remaining[[1, 2]], 0.12)
    assert ph.stance_time == pytest.approx(0.13) and ph.swing_time == pytest.approx(0.13)


def test_horizon_matches_segments():
    gait = make_gait(GaitConfig("gallop", 0.26))
    table = gait.horizon(0.0, 0.026, N_SEGMENTS)
    expected = np.zeros((10, 4), bool)
    for leg, start in enumerate((0, 2, 7, 9)):
        for k in range(4):
            expected[(start + k) % 10, leg] = True
    np.testing.assert_array_equal(table, expected)
    # Fixed clock: a horizon starting 3 segments later is the same table rolled by 3.
    np.testing.assert_array_equal(gait.horizon(3 * 0.026, 0.026, 10), np.roll(expected, -3, 0))


def test_stand_and_pronk():
    stand = make_gait(GaitConfig("stand"))
    assert stand.contact(np.linspace(0, 1, 17)).all()
    assert stand.swing_time == 0.0
    pronk = make_gait(GaitConfig("pronk", 0.3))
    c = pronk.contact(np.array([0.01, 0.2]))
    np.testing.assert_array_equal(c, [[True] * 4, [False] * 4])


def test_dash_names_and_period():
    gait = make_gait(GaitConfig("trot-running", 0.5))
    assert gait.name == "trot_running" and gait.stance_time == pytest.approx(0.2)


def test_errors():
    with pytest.raises(UnknownNameError, match="unknown gait 'hop'; valid names: trot"):
        make_gait(GaitConfig("hop"))
    with pytest.raises(ConfigError, match=r"4 offsets in \[0, 10\), found \(0, 10, 5, 0\)"):
        Gait((0, 10, 5, 0), 5, 0.26)
    with pytest.raises(ConfigError, match="expected a stance of 1..10 segments, found 0"):
        Gait((0, 5, 5, 0), 0, 0.26)
    with pytest.raises(ConfigError, match="expected a positive period in s, found -1"):
        Gait((0, 5, 5, 0), 5, -1)
