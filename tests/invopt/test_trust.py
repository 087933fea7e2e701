"""What "identified" and "explained" may claim: the reproducers of the trust issue.

Oracles: closed-form and CARE gains of known rewards, Kalman's return-difference
theorem, python-control's lqr, and the truth of simulated logs.
"""

import math

import numpy as np
import pytest
from scipy.signal import place_poles

from invopt.inverse import InverseLQR
from invopt.lqr import care
from invopt.models import LinearModel
from invopt.testing.synthetic import closed_loop, random_system

DOUBLE_A = np.array([[0.0, 1.0], [0.0, 0.0]])
DOUBLE_B = np.array([[0.0], [1.0]])


def _linear(A, B):
    n, m = B.shape
    return LinearModel(A, B, np.eye(n), tuple(f"x{i}" for i in range(n)),
                       tuple(f"u{i}" for i in range(m)))


def test_double_integrator_tau_is_not_identified_and_the_intervals_hold_the_truth():
    _, K = care(DOUBLE_A, DOUBLE_B, np.eye(2), np.eye(1), 1.0)
    est = InverseLQR().fit_gain(K, DOUBLE_A, DOUBLE_B)
    assert est.tau_identified_ is False
    lo, hi = est.tau_interval_
    assert lo <= 1.0 <= hi and hi > 10 * lo  # a curve of exact solutions over tau
    for term in ("x0", "x1"):
        a, b = est.intervals_[term]
        assert a <= 1.0 <= b, (term, a, b)
        assert not est.identified_[term]
    assert est.explained_
    assert est.certificate_["optimal_for_some_reward"]
    assert est.family_dimension_ == 2  # the scale and the discount


def test_lightly_damped_pole_placement_is_not_explained_and_says_why():
    K = place_poles(DOUBLE_A, DOUBLE_B, [-0.05 + 2j, -0.05 - 2j]).gain_matrix
    est = InverseLQR(structure="full").fit_gain(K, DOUBLE_A, DOUBLE_B)
    assert est.explained_ is False
    assert "return difference" in est.verdict_
    cert = est.certificate_
    assert cert["undiscounted_min"] < 1.0  # Kalman: no Q >= 0 undiscounted
    # LQ-optimal only for a reward that barely looks ahead (the bound of the search)
    assert cert["tau_max_optimal"] is not None and cert["tau_max_optimal"] < 0.2
    assert np.linalg.eigvalsh(est.H_X_).min() >= -1e-9  # the reward class is kept
    assert np.linalg.eigvalsh(est.H_F_).min() > 0


def test_kalman_certificate_agrees_with_python_control_lqr():
    import control

    s = random_system(4, 1, tau=0.5, seed=7)
    K, _, _ = control.lqr(s.A, s.B, s.H_X, s.H_F)
    est = InverseLQR(tau=math.inf).fit_gain(np.asarray(K), s.A, s.B)
    assert est.certificate_["optimal_for_some_reward"]
    assert est.explained_


def test_exact_undiscounted_gain_with_tau_auto_gives_exact_weights_and_tau_inf():
    s = random_system(6, 2, tau=0.5, seed=3)
    _, K = care(s.A, s.B, s.H_X, s.H_F, None)
    est = InverseLQR().fit_gain(K, s.A, s.B)
    truth = s.weights / s.weights[6:].mean()
    w = np.array(list(est.weights_.values()))
    assert np.abs(w / truth - 1).max() <= 1e-9
    assert math.isinf(est.tau_interval_[1])
    assert est.explained_


def test_a_gain_rounded_to_four_figures_is_explained_and_its_weights_right():
    s = random_system(6, 2, tau=0.5, seed=5)
    K = np.array([[float(f"{v:.4g}") for v in row] for row in s.K])
    est = InverseLQR(tau=0.5).fit_gain(K, s.A, s.B)
    truth = s.weights / s.weights[6:].mean()
    w = np.array(list(est.weights_.values()))
    assert est.explained_, est.verdict_
    assert np.abs(w / truth - 1).max() <= 5e-3
    for term, t in zip(est.weights_, truth, strict=True):
        a, b = est.intervals_[term]
        assert a <= t * (1 + 1e-9) and t * (1 - 1e-9) <= b


def test_a_non_optimal_gain_with_full_structure_returns_a_verdict():
    s = random_system(4, 2, tau=0.5, seed=2)
    K = -s.K  # destabilising even discounted: no reward of the class gives it
    assert np.linalg.eigvals(s.A - s.B @ K - np.eye(4)).real.max() > 0
    est = InverseLQR(structure="full", tau=0.5).fit_gain(K, s.A, s.B)
    assert not est.explained_
    assert "outside" in est.verdict_
    assert np.linalg.eigvalsh(est.H_X_).min() >= -1e-9


def test_full_structure_exact_gain_keeps_the_true_tau_in_its_set():
    """Full structure, 6 states, 2 inputs: 24 weights for 12 gain entries, an exact family
    at every discount the cone allows. The local continuation used to stall on the cone's
    boundary and report tau in [0.459, 0.465] s, "identified", for a true 0.5 s; the
    weight SDP, convex at each discount, now finds the rest of the set."""
    s = random_system(6, 2, tau=0.5, seed=3)
    est = InverseLQR(structure="full").fit_gain(s.K, s.A, s.B)
    lo, hi = est.tau_interval_
    assert est.explained_
    assert lo <= 0.5 <= hi
    assert not est.tau_identified_


def test_tau_is_never_reported_outside_its_bounds():
    s = random_system(4, 2, tau=0.2, seed=1)
    x, F, _ = closed_loop(s, 4000, force_noise=0.05, seed=1)
    est = InverseLQR(tau_bounds=(0.5, 5.0)).fit_arrays(x, F, _linear(s.A, s.B))
    assert 0.5 <= est.tau_ <= 5.0
    lo, hi = est.tau_interval_
    assert 0.5 - 1e-12 <= lo <= hi <= 5.0 + 1e-12


@pytest.mark.parametrize(("n", "m"), [(4, 1), (6, 2)])
def test_every_estimate_lies_in_its_interval_and_the_truth_mostly_does(n, m):
    inside = total = 0
    for seed in range(3):
        s = random_system(n, m, tau=0.5, seed=seed)
        x, F, _ = closed_loop(s, 6000, force_noise=0.05, seed=seed)
        est = InverseLQR().fit_arrays(x, F, _linear(s.A, s.B))
        truth = s.weights / s.weights[s.A.shape[0]:].mean()
        for (term, v), t in zip(est.weights_.items(), truth, strict=True):
            lo, hi = est.intervals_[term]
            assert lo <= v <= hi
            inside += lo <= t <= hi
            total += 1
        assert est.tau_interval_[0] <= est.tau_ <= est.tau_interval_[1]
    assert inside / total >= 0.8


def test_a_saturated_policy_is_detected_and_the_rest_fitted():
    s = random_system(4, 2, tau=0.5, seed=4)
    x, F, _ = closed_loop(s, 6000, force_noise=0.0, seed=4)
    limit = np.quantile(np.abs(F), 0.9, axis=0)
    Fc = np.clip(F, -limit, limit)
    est = InverseLQR(tau=0.5).fit_arrays(x, Fc, _linear(s.A, s.B))
    assert 0.05 < est.saturation_ < 0.5
    assert "saturated part" in est.verdict_
    truth = s.weights / s.weights[4:].mean()
    w = np.array(list(est.weights_.values()))
    assert np.abs(w / truth - 1).max() <= 1e-4


def test_noisy_logged_states_switch_to_instrumental_variables():
    s = random_system(4, 2, tau=0.5, seed=6)
    rng = np.random.default_rng(0)
    x, F, _ = closed_loop(s, 20000, force_noise=0.02, seed=6, offset=False)
    x_meas = x + 0.2 * x.std(0) * rng.standard_normal(x.shape)  # the log only
    est = InverseLQR(tau=0.5).fit_arrays(x_meas, F, _linear(s.A, s.B))
    assert est.state_noise_test_["iv"]
    truth = s.weights / s.weights[4:].mean()
    covered = [est.intervals_[t][0] <= v <= est.intervals_[t][1]
               for t, v in zip(est.weights_, truth, strict=True)]
    assert np.mean(covered) >= 0.75
    plain = InverseLQR(tau=0.5).fit_arrays(x, F, _linear(s.A, s.B))  # noise-free states
    assert not plain.state_noise_test_["iv"]


def test_fits_that_never_converge_identify_nothing(monkeypatch):
    """Every fit stopped at its evaluation budget (no minimum found anywhere): the intervals
    are the class's, not the estimate's zero width, the discount spans its bounds, and
    nothing reads identified (before: zero-width intervals, all 'identified')."""
    import dataclasses

    import invopt.inverse.profile as prof

    fit = prof.fit_point

    def unconverged(*args, **kwargs):
        return dataclasses.replace(fit(*args, **kwargs), converged=False)

    s = random_system(4, 2, tau=0.5, seed=3)
    x, F, _ = closed_loop(s, 4000, force_noise=0.05, seed=1)
    model = LinearModel(s.A, s.B, np.eye(4), tuple(f"x{i}" for i in range(4)),
                        ("u0", "u1"))
    ref = InverseLQR().fit_arrays(x, F, model)
    assert any(ref.identified_.values())  # the same data, with converging fits
    monkeypatch.setattr(prof, "fit_point", unconverged)
    est = InverseLQR().fit_arrays(x, F, model)
    assert not any(est.identified_.values()) and not est.tau_identified_
    state = [t for t in est.weights_ if t in est.structure_.state_terms]
    assert state and all(est.intervals_[t] == (0.0, math.inf) for t in state)
    lo, hi = est.tau_interval_
    assert lo <= est.tau_ <= hi and math.isinf(hi)


def test_a_weight_fit_ending_where_the_gain_family_is_undefined_ends_at_a_valid_point():
    """A fit whose end point lies on the class's edge (its gain leaves a marginal mode: an
    unweighted integrator at tau = inf, where the derivatives do not exist) used to raise
    from its last evaluation and end the whole fit (leg-utility's scorecard: "the fit
    failed"). It now ends at the last point it differentiated, marked not converged; and
    where every point past the start is undefined, at the start."""
    from invopt.errors import InfeasibleFitError
    from invopt.inverse.objective import GainFamily, GainObjective
    from invopt.inverse.solve import fit_point
    from invopt.rewards import make_structure

    model = _linear(DOUBLE_A, DOUBLE_B)
    s = make_structure("diagonal", model.state_names, model.force_names)
    _, K = care(DOUBLE_A, DOUBLE_B, np.diag([1.0, 2.0]), np.eye(1), 1.0)
    start = np.array([0.3, 3.0, 1.0])

    class EdgeFamily(GainFamily):
        """Undefined (as at a marginal mode) everywhere but at ``allowed`` for full
        evaluations; the fit's own (lazy) evaluations are defined."""

        def __call__(self, theta, kappa, lazy=False):
            if not lazy and not np.allclose(theta, self.allowed, rtol=1e-12, atol=0):
                raise InfeasibleFitError("the Lyapunov equation is singular")
            return super().__call__(theta, kappa, lazy)

    fam = EdgeFamily(model, s)
    fam.allowed = start / start[2]  # the start on the normalisation (trace H_F = m = 1)
    fp = fit_point(GainObjective(K), fam, start, 1.0, np.zeros(0))
    assert not fp.converged
    np.testing.assert_allclose(fp.theta, start / start[2], rtol=1e-12)
    np.testing.assert_allclose(fp.ev.K, GainFamily(model, s)(fp.theta, 1.0).K, rtol=1e-12)
    fam.allowed = np.full(3, np.nan)  # nowhere defined: a clear error, not a traceback
    with pytest.raises(InfeasibleFitError, match="ended where the gain family is undefined"):
        fit_point(GainObjective(K), fam, start, 1.0, np.zeros(0))
