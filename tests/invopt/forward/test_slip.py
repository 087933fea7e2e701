"""SLIP apex map and value iteration: energy, a symmetric fixed point, two solvers, rollouts."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from invopt.errors import ConfigError, InfeasibleFitError, ShapeError, UnknownNameError
from invopt.forward.slip import SLIPParams, apex_map, apex_map_batch, fixed_point_angle
from invopt.forward.slip_vi import evaluate_policy, rollout, transition_table, value_iteration

P = SLIPParams()
E = P.energy(1.0, 5.0)  # apex 1 m at 5 m/s: 1784.8 J
TARGET = 1.0


@pytest.fixture(scope="module")
def solved():
    heights = np.linspace(0.9, 1.2, 21)
    alphas = np.radians(np.linspace(16.0, 32.0, 33))
    table = transition_table(heights, alphas, E)
    return value_iteration(table, TARGET, gamma=0.9, fall_cost=10.0, tol=1e-13)


@pytest.mark.parametrize("alpha_deg", [18.0, 23.0, 28.0])
@pytest.mark.parametrize("height", [0.97, 1.1])
def test_energy_is_conserved_across_the_return_map(alpha_deg, height):
    v = float(P.apex_speed(height, E))
    step = apex_map((height, v), np.radians(alpha_deg))
    assert not step.fell
    assert abs(P.energy(step.height, step.speed) - E) <= 1e-8 * E
    assert step.height != pytest.approx(height, abs=1e-4)  # a real change of height


def test_fixed_point_has_a_symmetric_stance():
    alpha = fixed_point_angle(TARGET, E, (np.radians(20.0), np.radians(26.0)))
    v = float(P.apex_speed(TARGET, E))
    step = apex_map((TARGET, v), alpha)
    assert abs(step.height - TARGET) <= 1e-10
    assert abs(step.speed - v) <= 1e-8
    # symmetric stance: lift-off angle = -touchdown angle
    assert abs(step.liftoff_angle + alpha) <= 1e-8
    # independent: the angle for which the leg is vertical exactly when vy = 0 (mid-stance)
    w2 = P.k / P.m

    def vy_at_vertical_leg(a):
        y_td = P.l0 * np.cos(a)
        s0 = [-P.l0 * np.sin(a), y_td, v, -np.sqrt(2 * P.g * (TARGET - y_td))]

        def rhs(t, s):
            r = np.hypot(s[0], s[1])
            return [s[2], s[3], w2 * (P.l0 / r - 1) * s[0], w2 * (P.l0 / r - 1) * s[1] - P.g]

        def vertical(t, s):
            return s[0]

        vertical.terminal = True
        sol = solve_ivp(rhs, (0, 1), s0, method="LSODA", rtol=1e-12, atol=1e-13,
                        events=vertical)
        return sol.y_events[0][0][3]

    alpha_mid = brentq(vy_at_vertical_leg, np.radians(20.0), np.radians(26.0), xtol=1e-14)
    assert abs(alpha_mid - alpha) <= 1e-7
    # humans run at about 68 deg from the horizontal: the fixed point is near that
    assert 60.0 < 90.0 - np.degrees(alpha) < 72.0


def test_batch_integrator_agrees_with_solve_ivp():
    heights = np.linspace(0.93, 1.15, 6)
    alphas = np.radians(np.linspace(15.0, 34.0, 7))
    a = transition_table(heights, alphas, E)
    b = transition_table(heights, alphas, E, method="solve_ivp")
    assert np.array_equal(a.fell, b.fell)
    assert a.fell.any() and not a.fell.all()
    assert np.nanmax(np.abs(a.next_height - b.next_height)) <= 1e-8
    assert np.isnan(apex_map_batch(0.9, 5.0, np.radians(10.0)))  # foot cannot be placed


def test_value_iteration_equals_policy_evaluation(solved):
    assert solved.n_iter > 10
    V_lin = evaluate_policy(solved)
    assert np.abs(V_lin - solved.value).max() <= 1e-8
    # any other policy is no better (optimality against the linear-solve evaluation)
    rng = np.random.default_rng(0)
    for _ in range(5):
        other = rng.integers(0, len(solved.table.alphas), len(solved.table.heights))
        assert np.all(evaluate_policy(solved, other) >= solved.value - 1e-10)


def test_greedy_policy_drives_the_apex_to_the_target(solved):
    for y0 in (0.92, 0.97, 1.08, 1.18):
        ys = rollout(solved, y0, hops=6)
        assert len(ys) == 7  # no fall
        assert np.abs(ys[3:] - TARGET).max() <= 0.01
    # the fixed angle that holds 1 m does not bring 1.18 m back within 6 hops
    alpha = fixed_point_angle(TARGET, E, (np.radians(20.0), np.radians(26.0)))
    y = 1.18
    for _ in range(6):
        step = apex_map((y, float(P.apex_speed(y, E))), alpha)
        if step.fell:
            break
        y = step.height
    assert step.fell or abs(y - TARGET) > 0.01


def test_falls_are_flagged_with_their_cause():
    step = apex_map((0.9, 5.0), np.radians(10.0))  # l0 cos(10 deg) = 0.985 m > 0.9 m
    assert step.fell and "cannot be placed" in step.reason and np.isnan(step.height)
    assert "falls backward" in apex_map((1.0, 0.5), np.radians(40.0)).reason
    assert "touched the ground" in apex_map((2.0, 1.0), np.radians(20.0),
                                            SLIPParams(k=1000.0)).reason
    assert "no flight phase" in apex_map((1.0, 5.0), np.radians(14.0)).reason
    assert "no lift-off" in apex_map((1.0, 5.0), np.radians(23.0), SLIPParams(t_max=0.01)).reason


def test_configuration_errors(solved):
    with pytest.raises(ConfigError, match="positive finite k"):
        SLIPParams(k=-1.0)
    with pytest.raises(ConfigError, match=r"touchdown angle in \(0, pi/2\)"):
        apex_map((1.0, 5.0), 68.0)
    with pytest.raises(ConfigError, match="positive apex height and forward speed"):
        apex_map((1.0, -5.0), 0.4)
    with pytest.raises(ConfigError, match=r"angles in \(0, pi/2\) rad"):
        transition_table(np.array([0.9, 1.0]), np.array([20.0, 25.0]), E)
    with pytest.raises(ConfigError, match="too low for apex height"):
        P.apex_speed(3.0, E)
    with pytest.raises(ConfigError, match=r"gamma in \(0, 1\)"):
        value_iteration(solved.table, TARGET, gamma=1.0)
    with pytest.raises(ConfigError, match="positive fall cost"):
        value_iteration(solved.table, TARGET, fall_cost=0.0)


def test_solver_and_shape_errors(solved):
    with pytest.raises(ConfigError, match="max_iter >= 1 and tol > 0"):
        value_iteration(solved.table, TARGET, max_iter=0)
    with pytest.raises(InfeasibleFitError, match="did not converge in 5 sweeps"):
        value_iteration(solved.table, TARGET, max_iter=5)
    with pytest.raises(InfeasibleFitError, match="no fixed point bracketed"):
        fixed_point_angle(TARGET, E, (np.radians(25.0), np.radians(30.0)))
    with pytest.raises(ShapeError, match="for heights"):
        transition_table(np.array([1.0, 0.9]), np.radians([20.0, 25.0]), E)
    with pytest.raises(UnknownNameError, match="valid names: batch, solve_ivp"):
        transition_table(np.array([0.9, 1.0]), np.radians([20.0, 25.0]), E, method="rk")
    with pytest.raises(ShapeError, match=r"expected \(21,\), found \(3,\) for policy"):
        evaluate_policy(solved, np.zeros(3))
