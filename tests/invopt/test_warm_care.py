"""The evaluation shortcuts of the inverse LQR against independent oracles: the
chord-Newton CARE against the Schur method, the diagonal structure's nonnegative least
squares against the conic weight SDP, lazy derivatives against eager ones."""

from __future__ import annotations

import numpy as np
import pytest

from invopt.inverse import sdp as _sdp
from invopt.inverse.objective import GainFamily
from invopt.inverse.warm_care import chord_newton
from invopt.lqr import care, shifted
from invopt.models import LinearModel
from invopt.rewards import make_structure
from invopt.testing.synthetic import random_system


def _model(s, n, m):
    return LinearModel(s.A, s.B, np.eye(n), tuple(f"x{i}" for i in range(n)),
                       tuple(f"u{i}" for i in range(m)))


@pytest.mark.parametrize(("n", "m", "tau"), [(6, 2, 0.5), (12, 4, None), (24, 8, 2.0)])
def test_chord_newton_agrees_with_the_schur_method(n, m, tau):
    s = random_system(n, m, tau=0.5, seed=n)
    P, K = care(s.A, s.B, s.H_X, s.H_F, tau)
    rng = np.random.default_rng(0)
    for rel in (1e-6, 1e-2, 0.3):  # near, far (refactorised), a rough start
        K0 = K * (1.0 + rel * rng.standard_normal(K.shape))
        out = chord_newton(shifted(s.A, tau), s.B, s.H_X, s.H_F, K0)
        if out.P is None:  # a rough start may not stabilise; the caller then uses Schur
            assert rel == 0.3
            continue
        assert out.started
        assert np.abs(out.K - K).max() <= 1e-9 * np.abs(K).max()
        assert np.abs(out.P - P).max() <= 1e-9 * np.abs(P).max()


def test_chord_newton_refuses_a_start_that_does_not_stabilise():
    s = random_system(6, 2, tau=0.5, seed=3)
    K0 = np.zeros((2, 6))
    A = s.A + (1.0 - np.linalg.eigvals(s.A).real.max()) * np.eye(6)  # an unstable mode
    out = chord_newton(A, s.B, s.H_X, s.H_F, K0)
    assert out.P is None and not out.started


@pytest.mark.parametrize(("n", "m"), [(12, 4), (48, 16)])
def test_nonnegative_least_squares_is_the_weight_sdp_of_a_diagonal_structure(n, m):
    s = random_system(n, m, tau=0.5, seed=1)
    model = _model(s, n, m)
    st = make_structure("diagonal", model.state_names, model.force_names)
    rng = np.random.default_rng(1)
    K = s.K + 0.05 * np.abs(s.K).mean() * rng.standard_normal(s.K.shape)  # a noisy gain
    norm = np.ones(m)
    conic, nnls = _sdp.WeightSDP(st, m * n, norm), _sdp.NonnegativeWeights(st, m * n, norm)
    for tau in (None, 0.1, 0.5, 2.0):
        L = _sdp.stationarity_matrix(model, st, K, tau)
        ta, va = conic.solve(L)
        tb, vb = nnls.solve(L)
        assert abs(va - vb) <= 1e-6 * va
        assert np.abs(ta - tb).max() <= 1e-4 * np.abs(ta).max()
        assert tb.min() >= 0.0
    assert nnls.status_counts == {"optimal": 4}
    assert nnls._sdp is None  # full column rank: no conic solve


def test_nonnegative_weights_fall_back_to_the_sdp_when_rank_deficient():
    s = random_system(4, 1, tau=0.5, seed=0)  # 4 equations, 5 weights
    model = _model(s, 4, 1)
    st = make_structure("diagonal", model.state_names, model.force_names)
    L = _sdp.stationarity_matrix(model, st, s.K, 0.5)
    nnls = _sdp.NonnegativeWeights(st, 4, np.ones(1))
    theta, value = nnls.solve(L)
    ref, ref_value = _sdp.WeightSDP(st, 4, np.ones(1)).solve(L)
    assert nnls._sdp is not None
    assert np.allclose(theta, ref) and value == pytest.approx(ref_value, abs=1e-12)
    assert sum(nnls.status_counts.values()) == 1


@pytest.mark.parametrize("kind", ["diagonal", "full"])
def test_lazy_derivatives_equal_eager_ones(kind):
    n, m = 8, 3
    s = random_system(n, m, tau=0.5, seed=2)
    model = _model(s, n, m)
    st = make_structure(kind, model.state_names, model.force_names)
    theta = st.theta_from(s.H_X, s.H_F) * 1.3
    eager = GainFamily(model, st)(theta, 2.0)
    lazy = GainFamily(model, st)(theta, 2.0, lazy=True)
    assert lazy._d is None  # nothing differentiated yet
    np.testing.assert_allclose(lazy.K, eager.K, rtol=1e-10, atol=1e-12)
    for name in ("dK", "dK_kappa", "dP", "dP_kappa"):
        a, b = getattr(lazy, name), getattr(eager, name)
        np.testing.assert_allclose(a, b, rtol=1e-8, atol=1e-10 * np.abs(b).max())
