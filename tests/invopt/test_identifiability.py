"""Identifiability: family dimension of each structure and the weight intervals."""

import numpy as np
import pytest

from invopt.inverse import InverseLQR
from invopt.inverse.sdp import family_dimension, stationarity_matrix
from invopt.models import LinearModel
from invopt.rewards import make_structure
from invopt.stats import AffineStats
from invopt.testing.synthetic import closed_loop, random_system


@pytest.mark.parametrize("n", [4, 8])
def test_full_structure_family_dimension_and_intervals_contain_truth(n):
    s = random_system(n, seed=3)
    m = n // 2
    est = InverseLQR(structure="full", tau=0.5).fit_gain(s.K, s.A, s.B)
    assert est.family_dimension_ == n * (n + 1) // 2 + m * (m + 1) // 2 - n * m
    st = est.structure_
    true = st.normalise(st.theta_from(s.H_X, s.H_F))
    for t, v in zip(st.terms, true, strict=True):
        lo, hi = est.intervals_[t]
        assert lo - 1e-6 <= v <= hi + 1e-6, t
    # a family of exact solutions: some interval is wide
    widths = [hi - lo for lo, hi in est.intervals_.values()]
    assert max(widths) > 1e-2


def test_family_dimension_counts_the_exact_solutions():
    s = random_system(6, seed=4)
    model = LinearModel(s.A, s.B, np.eye(6), tuple("abcdef"), ("u", "v", "w"))
    for kind, expected in (("diagonal", 1), ("full", 21 + 6 - 18)):
        st = make_structure(kind, model.state_names, model.force_names)
        assert family_dimension(stationarity_matrix(model, st, s.K, 0.5)) == expected
    # at a gain no diagonal reward explains there is no exact diagonal solution
    st = make_structure("diagonal", model.state_names, model.force_names)
    assert family_dimension(stationarity_matrix(model, st, 2 * s.K, 0.5)) == 0


def test_noise_free_diagonal_intervals_are_narrow_and_contain_truth():
    s = random_system(16, seed=5)
    x, F, _ = closed_loop(s, 10_000, seed=6)
    model = LinearModel(
        s.A, s.B, np.eye(16), tuple(f"x{i}" for i in range(16)), tuple(f"u{i}" for i in range(8))
    )
    est = InverseLQR(tau="auto").fit_stats(AffineStats.from_arrays(x, F), model)
    true = est.structure_.normalise(s.weights)
    assert len(est.intervals_) == 24
    for (t, (lo, hi)), v in zip(est.intervals_.items(), true, strict=True):
        assert (hi - lo) / v < 1e-3, t
        assert lo - 1e-9 * v <= v <= hi + 1e-9 * v, t


def test_noisy_intervals_widen_with_noise():
    s = random_system(8, seed=7)
    model = LinearModel(
        s.A, s.B, np.eye(8), tuple(f"x{i}" for i in range(8)), tuple(f"u{i}" for i in range(4))
    )
    widths = []
    for noise in (0.0, 0.2):
        x, F, _ = closed_loop(s, 10_000, seed=8, force_noise=noise)
        est = InverseLQR(tau=0.5).fit_stats(AffineStats.from_arrays(x, F), model)
        w = np.array(list(est.weights_.values()))
        widths.append(np.median([(hi - lo) for lo, hi in est.intervals_.values()] / w))
    assert widths[1] > 100 * widths[0]
