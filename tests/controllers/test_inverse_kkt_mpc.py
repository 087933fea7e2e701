"""Issue 7 acceptance: the MPC's weights from its logged plans (inverse KKT), in closed loop."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from controllers.experiments.registry import default_config, get_entry, make_controller
from controllers.sim import SimConfig, run
from invopt.inverse.kkt import KKT_TERMS, InverseKKT
from invopt.inverse.kkt_log import plans_from_log
from invopt.log import Log


def trot(go2, duration: float = 10.0, vx: float = 0.5, **weights):
    cfg = get_entry("mpc").apply_command(default_config("mpc", go2), gait="trot", vx=vx)
    # A late solve falls back on wall-clock time; make runs independent of the load.
    cfg = cfg.with_mpc(max_solve_time=10.0, **weights)
    result = run(make_controller("mpc", go2, cfg), go2, SimConfig(duration=duration,
                                                                   initial="stand"))
    return cfg, result


def truth(cfg) -> np.ndarray:
    w = np.asarray(cfg.mpc.state_weights, float)
    return np.append(w, cfg.mpc.force_weight) / w.sum()


def assert_identified_match(est: InverseKKT, true: np.ndarray, rtol: float,
                            at_least: int = 8) -> None:
    checked = 0
    for j, k in enumerate(KKT_TERMS):
        if not est.identified_[k]:
            continue
        checked += 1
        if true[j] == 0:  # relative to the identification floor (1e-3 of the largest)
            assert est.theta_[j] <= rtol * 1e-3 * true.max(), k
        else:
            assert abs(est.theta_[j] - true[j]) <= rtol * true[j], (k, est.theta_[j], true[j])
    assert checked >= at_least  # most weights are identified by a trot


@pytest.fixture(scope="module")
def default_trot(go2):
    return trot(go2)


@pytest.mark.slow
def test_random_stable_weights_are_recovered_from_a_ten_second_trot(go2):
    """Weights log-uniform within x10 of the defaults, two of them zero; unstable draws
    (the robot falls) are redrawn."""
    rng = np.random.default_rng(11)
    base = np.asarray(default_config("mpc", go2).mpc.state_weights, float)
    for _ in range(4):
        w = base * np.exp(rng.uniform(np.log(0.1), np.log(10.0), size=12))
        w[rng.choice([0, 1, 3, 4, 9, 10], size=2, replace=False)] = 0.0
        alpha = 1.25e-5 * np.exp(rng.uniform(np.log(0.3), np.log(3.0)))
        cfg, result = trot(go2, state_weights=tuple(w), force_weight=float(alpha))
        if not result.fell:
            break
    else:
        pytest.fail("no stable draw in four tries")
    est = InverseKKT().fit(result.log)
    assert est.source_ == "logged plans" and est.explained_
    assert np.median(est.residual_) < 1e-9 and est.r2_ > 0.999999
    assert_identified_match(est, truth(cfg), rtol=1e-4)
    for j, k in enumerate(KKT_TERMS):  # the intervals contain the truth, to the interval
        lo, hi = est.intervals_[k]  # SOCPs' accuracy (Clarabel's default tolerance, 1e-8)
        assert lo - 1e-8 <= truth(cfg)[j] <= hi + 1e-8, k


@pytest.mark.slow
def test_two_percent_noise_on_the_plans_within_three_percent(default_trot):
    cfg, result = default_trot
    plans, forces, _ = plans_from_log(result.log)
    rng = np.random.default_rng(0)
    noisy = [u * (1.0 + 0.02 * rng.standard_normal(u.shape)) for u in forces]
    exact = InverseKKT().fit_plans(plans, forces)
    est = InverseKKT().fit_plans(plans, noisy)
    assert exact.method_.startswith("inverse KKT (exact")
    assert "output error" in est.method_ and est.explained_
    assert_identified_match(est, truth(cfg), rtol=0.03, at_least=5)


@pytest.mark.slow
def test_a_log_without_plans_is_not_explained(go2, default_trot):
    """The Q-gradient controller, the impedance stand, and the MPC's own realised
    trajectory without its plans are not solutions of a QP of this form: the fit says so
    instead of fitting silently."""
    from controllers.experiments.scenario import simulate_command
    from controllers.qgradient import QGradientController, care_q_function
    from invopt.inverse.kkt_log import has_plans

    cfg, _ = default_trot
    qg = run(QGradientController(go2, cfg, care_q_function(go2, cfg.mpc)), go2,
             SimConfig(duration=4.0, initial="stand"))
    assert not qg.fell and not has_plans(qg.log)  # it logs its reference, not a plan
    est = InverseKKT().fit(qg.log)
    assert est.source_.startswith("realised trajectory") and not est.explained_
    assert np.median(est.residual_) > 0.05

    stand = simulate_command("impedance", "go2", 4.0, 0, None, None, None, None, None).log
    est = InverseKKT().fit(stand)
    assert est.source_.startswith("realised trajectory") and not est.explained_
    assert np.median(est.residual_) > 0.05
    _, result = default_trot
    frame = result.log.frame
    bare = Log(frame[[c for c in frame.columns if not c.startswith("ctrl.mpc.")]],
               result.log.meta)
    est = InverseKKT().fit(bare)
    assert not est.explained_ and np.median(est.residual_) > 0.05


@pytest.mark.slow
def test_fitted_weights_through_config_reproduce_the_trajectory(go2, default_trot, tmp_path):
    """Both directions: the recovered (normalised) weights, written as a --config TOML and
    put back into the MPC, give the same closed loop (same seed)."""
    from invopt.config import load_toml, to_toml

    cfg, result = default_trot
    est = InverseKKT().fit(result.log)
    fitted = cfg.with_mpc(state_weights=tuple(float(v) for v in est.theta_[:12]),
                          force_weight=float(est.theta_[12]))
    path = tmp_path / "fitted.toml"
    path.write_text(to_toml(fitted))
    back = load_toml(path, type(cfg), base=default_config("mpc", go2))
    assert back.mpc.state_weights == fitted.mpc.state_weights
    again = run(make_controller("mpc", go2, back), go2, SimConfig(duration=10.0,
                                                                  initial="stand"))
    a, b = result.log.field("base_pos"), again.log.field("base_pos")
    assert a.shape == b.shape
    assert np.abs(a - b).max() < 1e-6


@pytest.mark.slow
def test_fit_cli_mpc_writes_fit_json(default_trot, tmp_path):
    import json

    _, result = default_trot
    log_path = result.log.write(tmp_path / "trot.parquet")
    out = tmp_path / "FIT.json"
    res = subprocess.run([sys.executable, "-m", "cli", "fit", str(log_path), "--model", "mpc",
                          "--out", str(out)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    fit = json.loads(out.read_text())
    for key in ("weights", "intervals", "normalisation", "tau", "r2", "family_dimension",
                "provenance"):
        assert key in fit
    assert fit["model"] == "mpc" and fit["explained"] and fit["provenance"]["controller"] == "mpc"
    bad = subprocess.run([sys.executable, "-m", "cli", "fit", str(log_path), "--model", "mpc",
                          "--structure", "full", "--out", str(tmp_path / "x.json")],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "drop --structure" in bad.stderr
    assert "Traceback" not in bad.stderr and not (tmp_path / "x.json").exists()


def test_predict_re_solves_the_logged_plans_with_the_fitted_weights(default_trot):
    """InverseKKT.predict: the fitted weights' first-step forces equal the logged ones
    (exact plans), and the residual is one float, the median of the per-solve ones."""
    _, result = default_trot
    log = result.log
    est = InverseKKT().fit(log)
    plans, forces, _ = plans_from_log(log)
    pick = slice(0, 40)
    short = Log(log.frame.iloc[: int(np.flatnonzero(
        log.frame["ctrl.mpc.new_solve"].to_numpy() > 0.5)[39]) + 1].reset_index(drop=True),
                log.meta)
    predicted = est.predict(short)
    assert predicted.shape[1:] == (4, 3) and len(predicted) >= 40
    logged = np.zeros((40, 12))
    for i, (plan, u) in enumerate(zip(plans[pick], forces[pick], strict=True)):
        first = plan.columns < 12
        logged[i, plan.columns[first]] = u[first]
    np.testing.assert_allclose(predicted[:40].reshape(40, 12), logged,
                               atol=1e-5 * np.abs(logged).max())
    assert isinstance(est.residual_, float)
    assert est.residual_ == float(np.median(est.residuals_))
