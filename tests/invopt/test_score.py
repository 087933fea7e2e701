"""Scorecard and verdict (invopt.score) against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from invopt import score
from invopt.efficiency import efficiency_entry
from invopt.errors import ShapeError


def test_discounted_return_geometric_closed_form():
    # constant error and force: r constant, sum_i q^i r dt with q = exp(-dt / tau)
    N, dt, tau = 400, 0.002, 0.3
    t = np.arange(N) * dt
    e = np.tile([0.1, -0.2], (N, 1))
    F = np.tile([3.0], (N, 1))
    H_X, H_F = np.diag([2.0, 5.0]), np.array([[0.01]])
    r = -(2.0 * 0.01 + 5.0 * 0.04) - 0.01 * 9.0
    q = math.exp(-dt / tau)
    expected = r * dt * (1 - q**N) / (1 - q)
    assert score.discounted_return(t, e, F, H_X, H_F, tau) == pytest.approx(expected, rel=1e-12)
    # undiscounted: the mean reward
    assert score.discounted_return(t, e, F, H_X, H_F, None) == pytest.approx(r, rel=1e-12)


def test_discounted_return_shape_errors():
    t = np.arange(5.0)
    with pytest.raises(ShapeError, match="expected t"):
        score.discounted_return(t, np.zeros((4, 2)), np.zeros((5, 1)), np.eye(2), np.eye(1), 1.0)
    with pytest.raises(ShapeError, match="expected H_X"):
        score.discounted_return(t, np.zeros((5, 2)), np.zeros((5, 1)), np.eye(3), np.eye(1), 1.0)


def test_analytic_gap_scalar_closed_form():
    # xdot = F, reward -q x^2 - r F^2 undiscounted: P* = sqrt(q r), and a gain k has
    # P_k = (q + r k^2) / (2 k) (Lyapunov: -2 k P + q + r k^2 = 0)
    q, r = 4.0, 0.25
    A, B, H_X, H_F = np.zeros((1, 1)), np.ones((1, 1)), np.array([[q]]), np.array([[r]])
    k_opt = math.sqrt(q / r)
    at_opt = score.analytic_gap(A, B, H_X, H_F, np.array([[k_opt]]), None, np.eye(1))
    assert at_opt["stable"] and at_opt["gap"] == pytest.approx(0.0, abs=1e-10)
    k = 3 * k_opt
    g = score.analytic_gap(A, B, H_X, H_F, np.array([[k]]), None, np.array([[2.0]]))
    P_k, P_opt = (q + r * k * k) / (2 * k), math.sqrt(q * r)
    assert g["value_K"] == pytest.approx(2 * P_k)
    assert g["value_opt"] == pytest.approx(2 * P_opt)
    assert g["relative"] == pytest.approx((P_k - P_opt) / P_opt)


def test_analytic_gap_discounted_and_unstable():
    A, B, H_X, H_F = np.zeros((1, 1)), np.ones((1, 1)), np.eye(1), np.eye(1)
    # discounted: A_K = -k - 1/(2 tau); k = -0.1 with tau = 1 is still "stable" (-0.4 < 0)
    assert score.analytic_gap(A, B, H_X, H_F, np.array([[-0.1]]), 1.0, np.eye(1))["stable"]
    bad = score.analytic_gap(A, B, H_X, H_F, np.array([[-1.0]]), 1.0, np.eye(1))
    assert not bad["stable"] and math.isnan(bad["gap"])
    entries = score.optimality_entries(None, "not run", bad, "how")
    assert entries[0].value is None and entries[0].method == "not run"
    # a model that does not describe the closed loop measures nothing: not a fail
    assert entries[1].value is None and entries[1].passed is None
    assert entries[1].method.startswith("not measured: the gain regressed from the log does "
                                        "not stabilise")


def test_weight_rows_keep_the_fit_and_its_identified_flags():
    rows = score.weight_rows({"z": 2.0, "vx": 1.0, "fz": 0.5, "xy": -0.3},
                             {"z": (1.5, 2.5), "vx": (0.0, "inf"), "fz": (0.45, 0.55),
                              "xy": (-0.4, None)}, ("fz",))
    by = {r.term: r for r in rows}
    assert by["z"].identified and not by["vx"].identified
    assert by["vx"].high == math.inf and by["xy"].high == math.inf  # "inf" and null
    assert by["xy"].value == -0.3 and by["xy"].low == -0.4  # an off-diagonal entry
    assert by["fz"].group == "force" and by["z"].group == "state"
    flagged = score.weight_rows({"z": 2.0}, {"z": (1.9, 2.1)}, (), {"z": False})
    assert not flagged[0].identified  # the fit's own flag wins
    # the one definition: bounded and within a factor 1.5 of the estimate
    assert score.identified(1.0, 0.7, 1.4) and not score.identified(1.0, 0.6, 1.4)
    assert not score.identified(1.0, 0.7, math.inf) and not score.identified(0.0, 0.0, 0.0)


def test_verdict_names_leading_terms_ratios_and_ignored():
    rows = score.weight_rows(
        {"z": 50.0, "yaw": 10.0, "vx": 15.0, "roll": 1e-5, "wx": 20.0, "fx": 1.0},
        {"z": (45.0, 55.0), "yaw": (9.0, 11.0), "vx": (14.0, 16.0), "roll": (0.0, 1e-4),
         "wx": (0.0, 1e3), "fx": (0.9, 1.1)}, ("fx",))
    text = score.verdict(rows, "single rigid body", "diagonal", r2=0.93, force_share=0.02)
    joined = " ".join(text)
    assert "single rigid body" in text[0] and "'diagonal'" in text[0]
    assert text[1].startswith("regulates height and roll rate most")
    assert "forward velocity weight 0.3 of height's [0.28, 0.32]" in text[1]
    assert "yaw weight 0.2 of height's" in text[1]
    assert "force cost small: 2%" in joined
    assert "does not appear to care about roll" in joined
    assert "not identified by the data: roll rate [0, 20]" in joined
    assert "explains 93%" in joined
    low = score.verdict(rows, "single rigid body", "diagonal", r2=0.4)
    assert "only 40%" in low[-1]
    assert "failed fit" in score.verdict(rows, "joint space", "diagonal", float("nan"))[-1]
    loose = score.weight_rows({"z": 2.0, "vx": 1.0}, {"z": (0, 9.0), "vx": (0, 9.0)}, ())
    assert "regulates (tentatively: no state weight is identified) height and forward " \
        "velocity most" in score.verdict(loose, "single rigid body", "d", 0.9)[1]
    none = score.verdict(score.weight_rows({"z": 0.0}, {}, ()), "joint space", "d", 0.9)
    assert "nothing the controller regulates" in none[-1]


def test_entries_numbers_and_not_measured():
    ct = np.full(100, 1e-4)
    ct[-1] = 5e-3
    e = efficiency_entry(ct, 500.0)
    p99 = np.percentile(ct, 99)
    assert e.value == pytest.approx(p99 * 500.0, abs=1e-4) and e.passed is True
    assert "1.0% of ticks" in e.method and "wall time (this log has no thread CPU" in e.method
    assert efficiency_entry(None, 500.0).value is None
    nm = score.not_measured("stability", "no controller")
    assert nm.value is None and nm.method.startswith(score.NOT_MEASURED_LOG_ONLY)
    nan = score.simplicity_entry(float("nan"), [], False, 0)
    assert nan.value is None and "not measured" in nan.method and nan.passed is None
    s = score.stability_entry(0.75, 0.05, "velocity", "m/s", 4, "pushes")
    assert s.value == 0.75 and s.passed is False and "75% of 4" in s.method
    T = score.TerrainRow
    a = score.adaptability_entry({"flat": T(0.02, 1.0, True), "slope": T(0.03, 1.5, True,
                                                                        "crossed"),
                                  "stairs": T(0.3, 15.0, False, "not crossed", "", 1.6)},
                                 "velocity", "x")
    assert a.value == "fell on stairs" and a.unit == "" and a.passed is False
    assert "slope 0.03 m/s (x1.50 flat); stairs fell at 1.60 s" in a.method
    assert "error <= 0.15 m/s" in a.method
    opt = score.optimality_entries({"J_controller": -12.0, "J_optimal": -10.0}, "sim",
                                   {"stable": True, "relative": 0.1, "gap": 1.0,
                                    "value_opt": 10.0}, "lin")
    assert opt[0].value == pytest.approx(0.2) and opt[1].value == pytest.approx(0.1)
    assert score.horizon_entry(None, "x").value is None
    assert score.horizon_entry(0.25, "x").value == 0.25
    tiny = score.horizon_entry(1e-200, "x", dt=0.002)
    assert tiny.passed is False and "below the 2 ms control period" in tiny.method
    deg = score.optimality_entries({"J_controller": -1.0, "J_optimal": -1e-30}, "sim", None,
                                   "lin", tau=1e-200, dt=0.002)
    assert deg[0].value is None and "weigh the first tick only" in deg[0].method


def test_horizon_beyond_the_log_is_not_identified():
    from invopt.score import horizon_entry

    e = horizon_entry(1.4e11, "fitted", dt=0.002, span=10.0)
    assert e.value == 1.4e11 and e.method.startswith("not identified: tau exceeds the log's 10 s")
    assert horizon_entry(0.3, "fitted", dt=0.002, span=10.0).method.startswith("discount")


def test_adaptability_passes_only_on_terrains_crossed_within_the_bound():
    """A trial that never reached its feature is not measured (never a pass); a ratio to a
    tiny flat error does not fail a terrain whose absolute error is within the bound, and a
    small ratio does not pass one above it."""
    T = score.TerrainRow
    flat = T(0.001, 1.0, True)
    ok = score.adaptability_entry({"flat": flat, "slope": T(0.05, 50.0, True, "crossed")},
                                  "velocity", "h")
    assert ok.passed is True and ok.value == 0.05 and "slope 0.05 m/s (x50.00 flat)" in ok.method
    above = score.adaptability_entry({"flat": T(0.2, 1.0, True),
                                      "rough": T(0.21, 1.05, True, "crossed")}, "velocity", "h")
    assert above.passed is False and "above 0.15 m/s" in above.method
    assert above.value == 0.21 and above.unit == "m/s"
    idle = score.adaptability_entry(
        {"flat": flat, "stairs": T(0.001, 1.0, True, "not reached", "got to x = 0.02 m")},
        "velocity", "h")
    assert idle.passed is None and idle.value is None
    assert idle.method.startswith("not measured on stairs; ")
    assert "stairs not measured (got to x = 0.02 m)" in idle.method
    stuck = score.adaptability_entry(
        {"flat": flat, "stairs": T(0.1, 100.0, True, "not crossed", "stopped short")},
        "velocity", "h")
    assert stuck.passed is False and "stairs not crossed (stopped short)" in stuck.method
    assert stuck.value == "stairs not crossed"
    stand = score.adaptability_entry({"flat": T(0.001, 1.0, True),
                                      "stairs": T(0.007, 7.0, True, "stood on")}, "pose", "h")
    assert stand.passed is True and stand.unit == "m" and "mean height error" in stand.method
    assert score.adaptability_entry({"flat": flat}, "velocity", "h").passed is None


def _entries_of_every_kind() -> list:
    """Entries of every constructor in the cases that fail, are not measured or degenerate."""
    T = score.TerrainRow
    flat = T(0.001, 1.0, True)
    unstable = {"stable": False, "value_K": math.nan, "value_opt": 1.0, "gap": math.nan,
                "relative": math.nan}
    out = [score.adaptability_entry({"flat": flat, "stairs": T(0.1, 100.0, True,
                                                               "not crossed", "short")},
                                    "velocity", "h"),
           score.adaptability_entry({"flat": flat, "stairs": T(0.3, 9.0, False,
                                                               "not crossed", "", 1.2)},
                                    "velocity", "h"),
           score.adaptability_entry({"flat": flat, "stairs": T(0.0, 1.0, True, "not reached",
                                                               "far")}, "velocity", "h"),
           *score.optimality_entries(None, "not run", unstable, "how"),
           *score.optimality_entries({"J_controller": -1.0, "J_optimal": 0.0}, "s", None, "l"),
           score.simplicity_entry(float("nan"), [], False, 0),
           score.simplicity_entry(0.3, [], False, 0),
           score.horizon_entry(None, "x"), score.horizon_entry(1e-200, "x", dt=0.002),
           efficiency_entry(None, 500.0)]
    from controllers.experiments.scoring_report import _qgradient_entry

    for fell in (True, False):
        out.append(_qgradient_entry({"vel_err": 0.1, "vel_err_original": 0.0, "fell": fell,
                                     "fall": {"t": 1.0, "reason": "tilt"}, "duration": 2.0,
                                     "height_err": 0.01, "height_err_original": 0.01}))
    assert out[-2].value == "fell" and out[-2].passed is False
    return out


def test_not_measured_is_never_fail():
    """Issue 14: "optimality (linearised model) | not measured | fail" contradicts itself; an
    entry without a value has no pass/fail, one that fails says what failed."""
    for e in _entries_of_every_kind():
        assert e.value is not None or e.passed is None, e


def test_scorecard_text_is_plain_words():
    """The optimality sign is explained, simplicity says what a pass means when weights are
    not identified, and no Python repr reaches the text."""
    neg = score.optimality_entries({"J_controller": -216.0, "J_optimal": -216.3}, "sim",
                                   None, "lin")[0]
    assert neg.value == pytest.approx(-0.0014, abs=1e-4)
    assert "negative: the Q-gradient controller" in neg.method and "less of it" in neg.method
    pos = score.optimality_entries({"J_controller": -12.0, "J_optimal": -10.0}, "sim",
                                   None, "lin")[0]
    assert "positive: the Q-gradient controller earned more" in pos.method
    rows = score.weight_rows({"z": 2.0, "vx": 1.0, "fz": 1.0},
                             {"z": (1.9, 2.1), "vx": (0.0, "inf"), "fz": (0.0, "inf")}, ("fz",))
    s = score.simplicity_entry(0.99, rows, True, 0)
    assert s.passed is True
    assert s.method.startswith("a reward of this class explains the forces, but only 1 of 3 "
                               "weights are identified, so this says nothing about which")
    assert "identification is not part of the rule" in s.method
    bad = score.simplicity_entry(0.99, rows, False, 0)
    assert bad.passed is False and bad.method.startswith(
        "no reward of this class is shown to describe the forces (not explained on held-out "
        "data); 1 of 3 weights identified")
    full = score.weight_rows({"z": 2.0}, {"z": (1.9, 2.1)}, ())
    assert score.simplicity_entry(0.99, full, True, 0).method.startswith("all 1 weights")


def test_stability_text_states_the_noise_in_words_and_units():
    from controllers.experiments.evaluation import NOISE_UNIT, noise_text

    text = noise_text(NOISE_UNIT)
    assert "SensorNoise" not in text and "=" not in text
    assert text == ("standard deviations: base position 2 mm, base orientation 5 mrad, base "
                    "velocity 0.02 m/s, base angular velocity 0.02 rad/s, joint angles 1 mrad, "
                    "joint velocities 0.02 rad/s")


def test_weight_units():
    u = score.weight_unit
    assert [u("single rigid body", t) for t in ("z", "wx", "vx", "fz", "force", "yaw")] == [
        "1/m^2", "1/(rad/s)^2", "1/(m/s)^2", "1/N^2", "1/N^2", "1/rad^2"]
    assert u("single rigid body", "height") == "1/m^2"  # the verdict's words
    assert u("joint space", "q.FR_hip_joint") == "1/rad^2"
    assert u("joint space", "tau.FR_hip_joint") == "1/(N m)^2"
    assert u("linear system", "x") == "" and u("convex MPC", "mystery") == ""


def test_a_q_gradient_controller_that_fell_reads_fell_not_a_ratio():
    """Leg-utility's scorecard read "1638 x velocity error" for a Q-gradient controller that
    fell at 3 s (the original's error 0.1 mm/s at vx = 0): the fall is the headline, the
    errors stay in the text."""
    from controllers.experiments.scoring_report import _qgradient_entry

    qg = {"vel_err": 0.215, "vel_err_original": 1.31e-4, "fell": True,
          "fall": {"t": 3.04, "reason": "base tilt 1.002 rad above 1.0 rad"}, "duration": 10.0,
          "height_err": 0.008, "height_err_original": 0.004}
    e = _qgradient_entry(qg)
    assert (e.value, e.unit, e.passed) == ("fell", "", False)
    assert "fell at 3.04 s" in e.method and "0.215 m/s vs the original's 0.000131" in e.method
    kept = _qgradient_entry(dict(qg, fell=False, vel_err=1.5e-4))
    assert kept.value == pytest.approx(1.145, abs=1e-3) and kept.unit == "x velocity error"
    assert kept.passed is True
