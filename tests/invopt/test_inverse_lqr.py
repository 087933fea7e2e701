"""InverseLQR: recovery of known weights and tau, the gain-scaling trap, estimator API, errors."""

import numpy as np
import pinocchio as pin
import pytest

from invopt.errors import (
    ConfigError,
    InfeasibleFitError,
    NotFittedError,
    ShapeError,
    UnknownNameError,
)
from invopt.inverse import InverseLQR
from invopt.models import LinearModel, SRBModel
from invopt.stats import AffineStats
from invopt.streaming import stream
from invopt.testing.synthetic import closed_loop, go2_srb_log, joint_log, random_system


def _linear(s):
    n, m = s.B.shape
    return LinearModel(
        s.A, s.B, np.eye(n), tuple(f"x{i}" for i in range(n)), tuple(f"u{i}" for i in range(m))
    )


def aligned_error(w, w_true):
    """Relative l2 error after the best scale alignment c w ~ w_true."""
    w, w_true = np.asarray(w, float), np.asarray(w_true, float)
    c = (w @ w_true) / (w @ w)
    return float(np.linalg.norm(c * w - w_true) / np.linalg.norm(w_true))


def _fit_system(n, seed, noise=0.0, samples=10_000, tau="auto"):
    s = random_system(n, seed=seed)
    x, F, _ = closed_loop(s, samples, force_noise=noise, seed=seed + 100)
    est = InverseLQR(tau=tau).fit_stats(AffineStats.from_arrays(x, F), _linear(s))
    return s, est


@pytest.mark.parametrize("n", [4, 12, 24])
def test_noise_free_diagonal_recovery(n):
    s, est = _fit_system(n, seed=n)
    assert aligned_error(list(est.weights_.values()), s.weights) <= 1e-6
    assert est.tau_ == pytest.approx(0.5, rel=1e-6)
    assert est.r2_ == pytest.approx(1.0, abs=1e-9)
    assert est.explained_ and est.family_dimension_ == 1


def test_force_noise_small_case():
    errs5, errs20, taus = [], [], []
    for seed in range(3):
        s, est = _fit_system(8, seed, noise=0.05)
        errs5.append(aligned_error(list(est.weights_.values()), s.weights))
        taus.append(est.tau_)
        s, est = _fit_system(8, seed, noise=0.20)
        errs20.append(aligned_error(list(est.weights_.values()), s.weights))
    assert np.median(errs5) <= 0.02
    assert np.median(errs20) <= 0.05
    assert np.all(np.abs(np.array(taus) / 0.5 - 1) <= 0.1)


def test_gain_scaling_trap():
    s = random_system(8, seed=3)
    exact = InverseLQR(tau=0.5).fit_gain(s.K, s.A, s.B)
    assert exact.explained_ and exact.residual_ < 1e-8
    with pytest.raises(NotFittedError, match="without a log model"):
        exact.score(go2_srb_log(50)[0])
    doubled = InverseLQR(tau=0.5).fit_gain(2 * s.K, s.A, s.B)
    assert not doubled.explained_
    assert doubled.residual_ > 1e-3
    # 2K is exactly optimal for a full reward (H_X + K^T H_F K, H_F / 2)
    full = InverseLQR(tau=0.5, structure="full").fit_gain(2 * s.K, s.A, s.B)
    assert full.explained_ and full.residual_ < 1e-6


@pytest.mark.parametrize("gait", ["stand", "trot"])
def test_srb_recovery_from_a_log(gait):
    log, truth = go2_srb_log(5000, gait=gait, seed=5)
    est = InverseLQR(model="srb").fit(log)
    assert list(est.weights_) == list(truth["names"])
    assert aligned_error(list(est.weights_.values()), truth["weights"]) <= 1e-6
    assert est.tau_ == pytest.approx(0.5, rel=1e-5)
    assert est.r2_ > 1 - 1e-9
    assert est.score(log) == pytest.approx(est.r2_, abs=1e-9)


def test_joint_space_recovery_from_a_log():
    model = pin.buildSampleModelManipulator()
    log, truth = joint_log(model, 5000, q0=np.full(6, 0.3), seed=2)
    est = InverseLQR(model="joint", pin_model=model).fit(log)
    assert aligned_error(list(est.weights_.values()), truth["weights"]) <= 1e-6
    assert est.model_.name == "joint"


def test_estimator_api_refit_additivity_and_score():
    log_a, _ = go2_srb_log(3000, seed=6, force_noise=0.05)
    log_b, _ = go2_srb_log(3000, seed=7, force_noise=0.05)
    est = InverseLQR(tau=0.5)
    with pytest.raises(NotFittedError, match="not fitted yet"):
        est.score(log_a)
    once = InverseLQR(tau=0.5).fit(log_b)
    twice = est.fit(log_a).fit(log_b)
    assert twice.weights_ == once.weights_ and twice.tau_ == once.tau_
    # statistics of two halves add up to the statistics of the whole log
    srb = SRBModel.from_meta(log_b.meta)
    halves = stream(log_b.frame.iloc[:1500], srb) + stream(log_b.frame.iloc[1500:], srb)
    summed = InverseLQR(tau=0.5).fit_stats(halves, srb)
    for k, v in once.weights_.items():
        assert summed.weights_[k] == pytest.approx(v, rel=1e-6)
    # the fitted policy explains its own data better than shuffled forces
    shuffled = log_b.frame.copy()
    cols = [c for c in shuffled.columns if c.startswith("grf.")]
    shuffled[cols] = shuffled[cols].to_numpy()[np.random.default_rng(0).permutation(3000)]
    from invopt.log import Log

    assert once.score(log_b) > 0.9 > once.score(Log(shuffled, log_b.meta))


def test_errors():
    s = random_system(4, seed=1)
    with pytest.raises(ShapeError, match=r"expected \(2, 4\), found \(2, 3\) for K"):
        InverseLQR().fit_gain(s.K[:, :3], s.A, s.B)
    with pytest.raises(ShapeError, match=r"expected \(4, 2\), found \(3, 2\) for B"):
        InverseLQR().fit_gain(s.K, s.A, s.B[:3])
    with pytest.raises(UnknownNameError, match="unknown reward structure 'sparse'"):
        InverseLQR(structure="sparse").fit_gain(s.K, s.A, s.B)
    with pytest.raises(ConfigError, match="tau must be 'auto' or a positive number"):
        InverseLQR(tau=-2).fit_gain(s.K, s.A, s.B)
    with pytest.raises(ConfigError, match=r"tau_bounds must be \(low, high\) with 0 < low < high"):
        InverseLQR(tau_bounds=(2.0, 1.0)).fit_gain(s.K, s.A, s.B)
    with pytest.raises(ConfigError, match=r"identified_factor must exceed 1, found 0.5; e.g. 1.5"):
        InverseLQR(identified_factor=0.5).fit_gain(s.K, s.A, s.B)
    with pytest.raises(UnknownNameError, match="unknown model 'rigid'"):
        InverseLQR(model="rigid").fit(go2_srb_log(50)[0])
    with pytest.raises(ShapeError, match="needs pin_model"):
        InverseLQR(model="joint").fit(go2_srb_log(50)[0])
    x, F, _ = closed_loop(s, 500, seed=1)
    stats = AffineStats.from_arrays(x, F)
    with pytest.raises(ShapeError, match=r"expected statistics of \(n, m\) = \(4, 1\)"):
        InverseLQR().fit_stats(stats, _linear(random_system(4, m=1, seed=1)))
    x[:, 2] = 0.0
    with pytest.raises(InfeasibleFitError, match="does not excite the states x2"):
        InverseLQR().fit_stats(AffineStats.from_arrays(x, F), _linear(s))
