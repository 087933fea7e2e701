"""The MPC class in the score: exact inverse KKT, closed-loop inverse MPC with the plans
hidden, closed-loop reproduction, protocol pooling (short real simulations)."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.experiments import score_classes as sc
from controllers.experiments.scoring import _rerun_setup
from invopt.errors import ConfigError

TERMS = ("roll", "pitch", "yaw", "x", "y", "z", "wx", "wy", "wz", "vx", "vy", "vz")


@pytest.fixture(scope="module")
def run():
    from controllers.experiments.scenario import simulate_command

    result = simulate_command(controller="mpc", robot="go2", duration=4.0, seed=0, vx=0.5)
    return _rerun_setup(result.log)


@pytest.fixture(scope="module")
def configured(run):
    return sc.configured_weights(run.config)


def test_configured_weights_are_normalised_like_the_mpc_class(run, configured):
    total = sum(run.config.mpc.state_weights)
    assert sum(configured[k] for k in TERMS) == pytest.approx(1.0)
    assert configured["z"] == pytest.approx(run.config.mpc.state_weights[5] / total)
    assert configured["force"] == pytest.approx(run.config.mpc.force_weight / total)
    assert sc.configured_weights(object()) is None


@pytest.mark.slow
def test_exact_kkt_recovers_the_config_and_reproduces_in_closed_loop(run, configured):
    cand, _est, how = sc.fit_mpc_class([run.log], plans=True)
    assert cand.key == "mpc-kkt" and cand.exact and how.startswith("inverse KKT")
    for k, v in configured.items():
        assert cand.weights[k] == pytest.approx(v, rel=1e-6, abs=1e-9), k
    assert cand.r2_heldout > 0.9999 and "5 contiguous time folds" in cand.heldout_how
    assert cand.extra["departures"] == 0.0  # the MPC applies its plans' first steps
    rep = sc.mpc_reproduction(run, cand, 0.5, run.log)
    assert rep["survived"] and rep["ratio"] == pytest.approx(1.0, abs=0.02)


@pytest.mark.slow
def test_closed_loop_inverse_mpc_without_plans_agrees_with_the_config(run, configured):
    bare = sc.hide_plans(run.log)
    assert not any(c.startswith("ctrl.mpc.") for c in bare.frame.columns)
    cand, _est, how = sc.fit_mpc_class([run.log], plans=False)
    assert cand.key == "mpc-output" and not cand.exact and "plans hidden" in how
    assert (cand.extra["horizon"], round(cand.extra["dt"] * 500)) == (10, 13)
    top = sorted(TERMS, key=lambda k: -cand.weights[k])[:2]
    assert top == ["z", "yaw"]
    ratio = cand.weights["z"] / cand.weights["yaw"]
    assert ratio == pytest.approx(configured["z"] / configured["yaw"], rel=0.02)
    assert cand.r2_heldout > 0.99


def test_pooling_refuses_logs_of_different_structure():
    from invopt.inverse.mpc_inputs import PooledSource

    class Src:
        def __init__(self, period):
            self.period, self.control_hz, self.period_support = period, 500.0, {}
            self.force_source = self.command_source = "x"

    with pytest.raises(ConfigError, match="different solve periods"):
        PooledSource([Src(13), Src(10)], [100, 100])
    with pytest.raises(ConfigError, match="one length per source"):
        PooledSource([Src(13)], [100, 100])


def test_pooled_log_follows_on_in_time(run):
    pooled = sc.pooled_log([run.log, run.log])
    t = pooled.t
    assert len(pooled) == 2 * len(run.log) and np.all(np.diff(t) > 0)
    assert np.diff(t).max() == pytest.approx(1.0 / run.log.meta.control_hz, rel=1e-6)
