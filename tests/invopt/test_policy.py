"""SRB policy regression: the profiled residual's analytic gradient against central
differences, and the force-weight search ending at a stationary point no worse than
its grid."""

import numpy as np
import pytest

from invopt.inverse.policy import _design, _Normal, regress_srb
from invopt.inverse.refine import SRBResidual
from invopt.models import SRBModel
from invopt.streaming import stream
from invopt.testing.synthetic import go2_srb_log


@pytest.fixture(scope="module")
def residual():
    log, truth = go2_srb_log(3000, gait="trot", seed=4, force_noise=0.05)
    return SRBResidual(stream(log.frame, SRBModel.from_meta(log.meta)), np.zeros(6)), truth


def test_profiled_residual_gradient_equals_central_differences(residual):
    res, _ = residual
    normal = _Normal(_design(res), res.Omega)
    rng = np.random.default_rng(0)
    for _ in range(3):
        d = np.exp(rng.uniform(-1.0, 1.0, 3))
        m, _ = normal.solve(np.diag(d))
        grad = normal.grad_diag(d, m)
        step = 1e-3 * d  # central differences: truncation ~1e-6, cancellation kept small
        fd = [
            (normal.solve(np.diag(d + s))[1] - normal.solve(np.diag(d - s))[1]) / (2 * step[a])
            for a, s in enumerate(np.diag(step))
        ]
        assert np.allclose(grad, fd, rtol=1e-5, atol=1e-6 * np.abs(grad).max())


def test_search_finds_the_grid_minimum_or_better_and_a_stationary_point(residual):
    res, _ = residual
    normal = _Normal(_design(res), res.Omega)
    _, _, h, ssr = regress_srb(res)
    assert h.mean() == pytest.approx(1.0, rel=1e-12)
    best_grid = min(
        normal.solve(np.diag(1.0 / hh))[1]
        for a in np.linspace(-6, 6, 9)
        for b in np.linspace(-6, 6, 9)
        for hh in [np.exp([0.0, a, b]) * 3 / np.exp([0.0, a, b]).sum()]
    )
    assert ssr - res.const <= best_grid
    # no direction of the two free ratios lowers the residual
    for u in np.vstack([np.eye(2), -np.eye(2)]):
        hh = h * np.exp(1e-3 * np.concatenate([[0.0], u]))
        hh *= 3 / hh.sum()
        assert normal.solve(np.diag(1.0 / hh))[1] >= ssr - res.const - 1e-12 * ssr
