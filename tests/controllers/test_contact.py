"""Contact detection: the ground-force estimate against MuJoCo's contact sensors on a trot,
the early and late touchdowns and the stumble reflex against hand-made foot dynamics, and
the config's checks."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from controllers.contact import EARLY, SCHEDULED, SEARCH, ContactDetectionConfig, ContactDetector
from controllers.experiments.registry import default_config, get_entry, make_controller
from controllers.sim import SimConfig, Simulator
from invopt.errors import ConfigError

LAMBDA = np.tile(np.eye(3), (4, 1, 1))  # 1 kg per axis: a = f + f_g
DT = 0.002


def _detector(**changes):
    return ContactDetector(ContactDetectionConfig(enabled=True, **changes), DT, LAMBDA)


def _tick(det, scheduled, phase, vel, force, feet=None, p0=None, pf=None, h=None,
          lifts=None):
    feet = np.zeros((4, 3)) if feet is None else feet
    return det.update(scheduled, phase, feet, vel, np.zeros((4, 3)) if p0 is None else p0,
                      np.zeros((4, 3)) if pf is None else pf,
                      np.full(4, 0.08) if h is None else h,
                      np.zeros(4) if lifts is None else lifts, np.eye(3), force)


def test_the_force_estimate_is_the_foot_dynamics_residual():
    """Lambda = I: f_g = a - f exactly (a from the velocity change over one tick)."""
    det = _detector()
    v0 = np.zeros((4, 3))
    det.estimate(np.eye(3), v0, np.zeros((4, 3)))
    v1 = np.array([[0, 0, -0.1], [0, 0, 0.0], [0, 0, 0.02], [0.1, 0, -0.05]])
    f = np.array([[0, 0, -50.0], [0, 0, -50.0], [0, 0, 0.0], [0, 0, 10.0]])
    est = det.estimate(np.eye(3), v1, f)
    np.testing.assert_allclose(est, v1[:, 2] / DT - f[:, 2])
    # leg 0 accelerates as pushed (-50 m/s^2 under -50 N): no ground; leg 1 pushes and
    # does not move: 50 N of ground


def _stance_push(det, n, v, moving=True):
    """``n`` ticks of the stance legs pushing down with 50 N from foot velocities ``v``
    (updated in place); ``moving``: the feet fall freely (a = f), else they stop."""
    out = None
    for _ in range(n):
        f = np.tile([0.0, 0.0, -50.0], (4, 1))
        v[:] = v + DT * f if moving else 0.0  # a = f / Lambda
        out = _tick(det, [True] * 4, [0.0] * 4, v.copy(), f)
    return out


def test_a_stance_foot_pushing_into_the_air_searches_down_and_lands():
    det = _detector(late_grace=8)
    _tick(det, [True] * 4, [0.0] * 4, np.zeros((4, 3)), np.zeros((4, 3)))
    det.landed = [False] * 4  # a new stance that has not touched down
    v = np.zeros((4, 3))
    contacts, _ = _stance_push(det, 7, v)
    assert det.mode == [SCHEDULED] * 4 and contacts == [True] * 4  # within the grace
    contacts, event = _stance_push(det, 1, v)
    assert event and det.mode == [SEARCH] * 4 and contacts == [False] * 4
    z0 = det.search_z[0]
    _stance_push(det, 5, v)
    assert det.search_z[0] == pytest.approx(z0 - 5 * 1.5 * DT)  # search_speed 1.5 m/s
    v[:] = 0.0
    _stance_push(det, 1, v, moving=False)  # the foot meets the ground: it stops (a jump)
    contacts, event = _stance_push(det, 1, v, moving=False)  # then stands, pushing: a touch
    assert event and det.mode == [SCHEDULED] * 4 and contacts == [True] * 4


def test_a_swing_foot_stopped_late_in_its_swing_is_an_early_touchdown():
    det = _detector()
    f = np.tile([0.0, 0.0, -40.0], (4, 1))
    still = np.zeros((4, 3))
    _tick(det, [False] * 4, [0.3] * 4, still, f)  # one tick of touch: not yet (debounce)
    assert det.mode == [SCHEDULED] * 4
    contacts, event = _tick(det, [False] * 4, [0.3, 0.3, 0.7, 0.7], still, f)
    assert event and det.mode == [SCHEDULED, SCHEDULED, EARLY, EARLY]
    assert contacts == [False, False, True, True]
    contacts, _ = _tick(det, [False, False, True, True], [0.4, 0.4, 0.0, 0.0], still, f)
    assert det.mode[2:] == [SCHEDULED, SCHEDULED] and contacts[2:] == [True, True]


def test_a_touch_on_a_moving_swing_foot_is_not_a_touchdown():
    """The estimate reads a touch (40 N) but the foot still moves at 0.5 m/s (> stop_speed
    0.15): the air, not the ground; once it stops, the same touch is a touchdown."""
    det = _detector()
    f = np.tile([0.0, 0.0, -40.0], (4, 1))
    moving = np.tile([0.3, 0.0, -0.4], (4, 1))
    for _ in range(4):
        det._v_prev = moving.copy()  # keep the estimate's acceleration at 0: a = 0, f_g = 40 N
        contacts, event = _tick(det, [False] * 4, [0.7] * 4, moving, f)
    assert det.touch == [True] * 4 and not event and det.mode == [SCHEDULED] * 4
    assert contacts == [False] * 4
    still = np.tile([0.05, 0.0, -0.1], (4, 1))  # 0.11 m/s
    det._v_prev = still.copy()
    contacts, event = _tick(det, [False] * 4, [0.75] * 4, still, f)
    assert event and det.mode == [EARLY] * 4 and contacts == [True] * 4


def test_a_stumble_backs_off_rises_and_waits():
    det = _detector()
    p0 = np.zeros((4, 3))
    pf = np.tile([0.2, 0.0, 0.0], (4, 1))
    feet = np.tile([0.01, 0.0, 0.05], (4, 1))  # stuck 1 cm along a 20 cm swing
    h, lifts = np.full(4, 0.08), np.zeros(4)
    _tick(det, [False] * 4, [0.4] * 4, np.zeros((4, 3)), np.zeros((4, 3)), feet, p0, pf, h,
          lifts)  # s(0.4) * 0.2 = 0.070 m expected: a lag of 6 cm
    np.testing.assert_allclose(p0[:, 0], 0.01 - 0.02)
    np.testing.assert_allclose(h, 0.05 + 0.06)
    np.testing.assert_allclose(lifts, 0.4 + 0.25)
    f = np.tile([0.0, 0.0, -40.0], (4, 1))  # held up against the riser: no early touchdown
    for _ in range(4):
        contacts, _ = _tick(det, [False] * 4, [0.7] * 4, np.zeros((4, 3)), f, feet, p0, pf,
                            h, lifts)
    assert det.mode == [SCHEDULED] * 4 and contacts == [False] * 4
    feet[:, 0] = 0.03  # past where it hit: now a touch is a touchdown
    contacts, _ = _tick(det, [False] * 4, [0.75] * 4, np.zeros((4, 3)), f, feet, p0, pf, h,
                        lifts)
    assert det.mode == [EARLY] * 4 and contacts == [True] * 4


@pytest.mark.parametrize(("changes", "match"), [
    ({"touch_force": 0.0}, r"contact_detection.touch_force: expected a positive number"),
    ({"early_phase": 1.5}, r"contact_detection.early_phase: expected a swing phase"),
    ({"debounce": 0}, r"contact_detection.debounce: expected an integer >= 1"),
    ({"late_grace": -1}, r"contact_detection.late_grace: expected an integer >= 0"),
    ({"stop_speed": -0.1}, r"contact_detection.stop_speed: expected a positive number"),
])
def test_bad_settings_name_the_key(changes, match):
    with pytest.raises(ConfigError, match=match):
        ContactDetectionConfig(enabled=True, **changes).check()


def _detecting_trot(go2):
    """The MPC trot at 0.5 m/s with contact detection on (0.4 s gait, stiffer swing with
    feed-forward, MPC every 20 ticks without a solve-time fallback)."""
    cfg = get_entry("mpc").apply_command(default_config("mpc", go2), vx=0.5)
    cfg = dataclasses.replace(
        cfg.with_mpc(max_solve_time=10.0, iterations_between_mpc=20),
        gait=dataclasses.replace(cfg.gait, period=0.4),
        swing=dataclasses.replace(cfg.swing, feedforward=True, kp=(1200.0, 1200.0, 1500.0)),
        contact_detection=ContactDetectionConfig(enabled=True))
    return make_controller("mpc", go2, cfg)


@pytest.mark.slow
def test_touches_follow_mujocos_contacts_on_a_trot(go2):
    """The estimate (Lambda at the nominal stance, the base's acceleration ignored) against
    MuJoCo's contact sensors: the touch flag agrees with "the ground pushes the foot with
    more than touch_force" (the sensors' force) on >= 97 % of ticks, touchdowns are seen
    within 3 ticks (6 ms, median) of that load's onset, and the flat trot has no early or late
    touchdown.
    (MuJoCo also reports grazing contacts of a few newtons as the foot peels off or arrives,
    which the estimate does not count as touches.)"""
    controller = _detecting_trot(go2)
    touches, modes = [], []
    update = controller.contacts.update

    def record(*args):
        out = update(*args)
        touches.append(list(controller.contacts.touch))
        modes.append(list(controller.contacts.mode))
        return out

    controller.contacts.update = record
    result = Simulator(go2, SimConfig(duration=3.0, initial="stand")).run(controller)
    assert not result.fell
    loaded = result.log.field("contact_force")[250:, :, 2] > 20.0
    touch = np.array(touches)[250:]
    assert (touch == loaded).mean() >= 0.97
    lags = []
    for leg in range(4):
        onsets = np.flatnonzero(loaded[1:, leg] & ~loaded[:-1, leg]) + 1
        td_true = [k for k in onsets if k >= 20 and not loaded[k - 20:k, leg].any()]  # swings
        td_seen = np.flatnonzero(touch[1:, leg] & ~touch[:-1, leg]) + 1
        assert len(td_true) >= 5
        lags += [min(abs(td_seen - k)) for k in td_true]
    assert np.median(lags) <= 3  # debounce (2) + the one-tick estimate
    assert controller.contacts.events == 0 and set(np.ravel(modes)) == {SCHEDULED}


@pytest.mark.slow
def test_a_blind_step_down_is_found_by_the_touchdown_search(go2):
    """Blind (the ground estimate at the upper level) off an 8 cm step: each foot's swing
    ends in the air, and instead of standing there the leg searches down, its target
    falling at search_speed every tick (Cheetah 3's late touchdown), until MuJoCo's contact
    sensor says the foot is on the lower floor; the trot walks on. (Measured: 2.5 s, about
    2 s of wall time.)"""
    from controllers.sim.terrain_spec import parse_terrain

    terrain = parse_terrain("stairs:rise=0.08, steps=1, run=0.3, landing=0.65, start_x=-0.6")
    controller = _detecting_trot(go2)
    speed = controller.contacts.config.search_speed
    modes, targets = [], []
    update = controller.contacts.update

    def record(*args):
        out = update(*args)
        modes.append(list(controller.contacts.mode))
        targets.append(list(controller.contacts.search_z))
        return out

    controller.contacts.update = record
    result = Simulator(go2, SimConfig(duration=2.5, initial="stand"), terrain).run(controller)
    assert not result.fell
    feet, contact = result.log.field("foot_pos"), result.log.field("contact")
    assert (feet[-1, :, 0] > 0.35 + 0.1).all()  # every foot off the step (its edge at 0.35 m)
    modes, targets = np.array(modes), np.array(targets)
    stepped_down = set()
    for leg in range(4):
        on = np.flatnonzero(modes[:, leg] == SEARCH)
        for run in np.split(on, np.flatnonzero(np.diff(on) > 1) + 1) if on.size else []:
            steps = np.diff(targets[run, leg])  # the target falls by search_speed * dt a tick
            np.testing.assert_allclose(steps, -speed * DT, atol=1e-12)
            end = run[-1] + 1
            assert contact[end - 1 : end + 2, leg].any()  # ended on the ground, not the depth
            if feet[run[0], leg, 2] - feet[end, leg, 2] > 0.05:  # found the lower floor
                stepped_down.add(leg)
                assert feet[end, leg, 2] < go2.foot_radius + 0.02
    # the front feet searched the whole step down (the hind feet less: by then the ground
    # estimate has the front feet's lower level)
    assert {0, 1} <= stepped_down
