"""Joint-space fits of logs that do not excite every state: the excited subspace, its
regression, the subspace fit's recovery of the excited weights and its open intervals."""

import numpy as np
import pinocchio as pin
import pytest

from invopt.errors import ConfigError, InfeasibleFitError, UnknownNameError
from invopt.excitation import excited_subspace
from invopt.inverse import InverseLQR
from invopt.inverse.sdp import stationarity_matrix
from invopt.log import Log
from invopt.models import LinearModel
from invopt.rewards import make_structure
from invopt.stats import AffineStats
from invopt.testing.synthetic import closed_loop, joint_log, random_system

LOCKED = "extra_joint"


def aligned_error(w, w_true):
    """Relative l2 error after the best scale alignment c w ~ w_true."""
    w, w_true = np.asarray(w, float), np.asarray(w_true, float)
    c = (w @ w_true) / (w @ w)
    return float(np.linalg.norm(c * w - w_true) / np.linalg.norm(w_true))


def _arm_with_a_locked_joint():
    """The sample manipulator plus a pendulum joint on its own branch (decoupled inertia
    and gravity), so its weights act on its own block of the gain only."""
    model = pin.buildSampleModelManipulator()
    jid = model.addJoint(0, pin.JointModelRY(), pin.SE3(np.eye(3), np.array([0.0, 1.0, 0.0])),
                         LOCKED)
    inertia = pin.Inertia(2.0, np.array([0.0, 0.0, -0.2]), np.diag([0.02, 0.03, 0.01]))
    model.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
    return model


@pytest.fixture(scope="module")
def locked():
    """A 7-joint LQR log whose last joint is held still (constant angle and torque): the
    other joints' torques are unchanged (the gain is block diagonal)."""
    model = _arm_with_a_locked_joint()
    log, truth = joint_log(model, 5000, q0=np.full(7, 0.3), seed=2)
    frame = log.frame.copy()
    frame[f"q.{LOCKED}"] = 0.3
    frame[f"dq.{LOCKED}"] = 0.0
    frame[f"tau.{LOCKED}"] = float(frame[f"tau.{LOCKED}"].mean())
    est = InverseLQR(model="joint", pin_model=model, tau=0.5).fit(Log(frame, log.meta))
    return model, Log(frame, log.meta), truth, est


def test_locked_joint_is_reported_unexcited_with_open_intervals(locked):
    est = locked[3]
    assert est.unexcited_ == [f"q.{LOCKED}", f"dq.{LOCKED}"]
    assert est.subspace_.rank == 12 and est.subspace_.constant == tuple(est.unexcited_)
    assert "constant over the whole log" in est.subspace_.describe()
    for term in (f"q.{LOCKED}", f"dq.{LOCKED}", f"tau.{LOCKED}"):
        assert est.intervals_[term] == (0.0, np.inf), term
    assert f"tau.{LOCKED} left out" in est.normalisation_
    # three free weights plus the scale (the discount is fixed here)
    assert est.family_dimension_ == 4


def test_locked_joint_fit_recovers_the_other_weights(locked):
    _, _, truth, est = locked
    names = list(est.weights_)
    assert names == list(truth["names"])
    keep = np.array([LOCKED not in t for t in names])
    w = np.array(list(est.weights_.values()))
    w_true = np.asarray(truth["weights"])
    assert aligned_error(w[keep], w_true[keep]) <= 1e-6
    assert est.tau_ == pytest.approx(0.5, rel=1e-6)
    assert est.r2_ == pytest.approx(1.0, abs=1e-9)
    assert est.r2_excited_ == pytest.approx(1.0, abs=1e-9)
    assert est.explained_
    # normalised over the six identified torque weights: narrow intervals around the truth
    forces = np.array([t.startswith("tau.") for t in names]) & keep
    true = w_true * (forces.sum() / w_true[forces].sum())
    for t, v, k in zip(names, true, keep, strict=True):
        if not k:
            continue
        lo, hi = est.intervals_[t]
        assert (hi - lo) / v < 1e-3, t
        assert lo - 1e-6 * v <= v <= hi + 1e-6 * v, t


def test_locked_joint_is_refused_in_strict_mode(locked):
    model, log, _, _ = locked
    with pytest.raises(InfeasibleFitError, match=f"does not excite the states q.{LOCKED}"):
        InverseLQR(model="joint", pin_model=model, excitation="strict").fit(log)


def test_excited_subspace_of_a_combination_and_its_regression():
    rng = np.random.default_rng(4)
    x = rng.standard_normal((600, 4))
    x[:, 3] = 2.0 * x[:, 1] - x[:, 0]  # moves only together with x0 and x1
    F = x @ rng.standard_normal((4, 2)) + 0.01 * rng.standard_normal((600, 2))
    stats = AffineStats.from_arrays(x, F)
    sub = excited_subspace(stats.zz, stats.count, ("a", "b", "c", "d"))
    assert sub.rank == 3 and sub.constant == ()
    assert sub.combinations == (("a", "b", "d"),)
    np.testing.assert_allclose(sub.V.T @ sub.W, np.eye(3), atol=1e-12)
    Pi = sub.W @ sub.V.T
    np.testing.assert_allclose(x @ Pi.T, x, atol=1e-9)  # the data lie in the subspace
    # oracle: least squares on the reduced coordinates z = V^T x
    K, k, ssr = stats.regress_subspace(sub)
    Z = np.hstack([x @ sub.V, np.ones((600, 1))])
    beta, res, *_ = np.linalg.lstsq(Z, F, rcond=None)
    np.testing.assert_allclose(-K.T, sub.V @ beta[:3], rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(k, beta[3], rtol=1e-8, atol=1e-10)
    assert ssr == pytest.approx(res.sum(), rel=1e-6)
    np.testing.assert_allclose(K @ (np.eye(4) - Pi), 0.0, atol=1e-9)


def test_subspace_mode_on_a_linear_model_names_the_constant_state():
    s = random_system(4, seed=1)
    x, F, _ = closed_loop(s, 2000, seed=1)
    x[:, 2] = 0.0
    model = LinearModel(s.A, s.B, np.eye(4), ("x0", "x1", "x2", "x3"), ("u0", "u1"))
    est = InverseLQR(tau=0.5, excitation="subspace").fit_stats(
        AffineStats.from_arrays(x, F), model)
    assert est.unexcited_ == ["x2"] and est.subspace_.rank == 3
    assert np.isfinite(est.r2_) and est.K_regressed_.shape == (2, 4)
    with pytest.raises(InfeasibleFitError, match="does not excite the states x2"):
        InverseLQR(tau=0.5).fit_stats(AffineStats.from_arrays(x, F), model)


def test_full_rank_joint_log_takes_the_ordinary_path():
    model = pin.buildSampleModelManipulator()
    log, _ = joint_log(model, 2000, q0=np.full(6, 0.3), seed=3)
    est = InverseLQR(model="joint", pin_model=model, tau=0.5).fit(log)
    assert est.unexcited_ == [] and not hasattr(est, "subspace_")


def test_stationarity_matrix_on_a_basis_is_the_projected_matrix():
    s = random_system(6, seed=2)
    model = LinearModel(s.A, s.B, np.eye(6), tuple("abcdef"), ("u", "v", "w"))
    st = make_structure("diagonal", model.state_names, model.force_names)
    W = np.linalg.qr(np.random.default_rng(0).standard_normal((6, 4)))[0]
    full = stationarity_matrix(model, st, s.K, 0.5)
    on_w = stationarity_matrix(model, st, s.K, 0.5, W)
    assert on_w.shape == (3 * 4, st.n_params)
    for j in range(st.n_params):
        np.testing.assert_allclose(on_w[:, j], (full[:, j].reshape(3, 6) @ W).ravel(),
                                   atol=1e-12)


def test_errors():
    rng = np.random.default_rng(0)
    x = np.ones((50, 3))
    stats = AffineStats.from_arrays(x, rng.standard_normal((50, 1)))
    with pytest.raises(InfeasibleFitError, match="no state varies over the log"):
        excited_subspace(stats.zz, stats.count, ("a", "b", "c"))
    with pytest.raises(InfeasibleFitError, match="fewer than the 5 needed"):
        excited_subspace(stats.zz, 3, ("a", "b", "c"))
    bad = stats.zz.copy()
    bad[0, 0] = np.nan
    with pytest.raises(InfeasibleFitError, match="not finite"):
        excited_subspace(bad, stats.count, ("a", "b", "c"))
    s = random_system(4, seed=1)
    with pytest.raises(UnknownNameError, match="unknown excitation 'sometimes'"):
        InverseLQR(excitation="sometimes").fit_gain(s.K, s.A, s.B)
    with pytest.raises(ConfigError, match=r"excitation_rtol must lie in \(0, 1\)"):
        InverseLQR(excitation_rtol=2.0).fit_gain(s.K, s.A, s.B)


def test_fit_report_names_the_unexcited_states(locked):
    from invopt.inverse.report import fit_report

    report = fit_report(locked[3])
    assert report["unexcited"] == [f"q.{LOCKED}", f"dq.{LOCKED}"]
    assert report["intervals"][f"tau.{LOCKED}"] == [0.0, np.inf]


def test_fit_json_of_open_intervals_reads_back(locked, tmp_path):
    """FIT.json writes an open interval's infinite end as the string "inf" (the one JSON
    convention of invopt.io); invopt report reads it back as open (not identified)."""
    import json

    from controllers.experiments.scoring_report import report_from_file
    from invopt.inverse.report import fit_report, write_fit

    path = write_fit(fit_report(locked[3], locked[1].meta), tmp_path / "fit.json")
    content = json.loads(path.read_text())
    assert content["intervals"][f"q.{LOCKED}"] == [0.0, "inf"]
    data = report_from_file(path)
    by = {w.term: w for w in data.weights}
    assert by[f"q.{LOCKED}"].high == np.inf and not by[f"q.{LOCKED}"].identified
    assert by["tau.shoulder3_joint"].identified
