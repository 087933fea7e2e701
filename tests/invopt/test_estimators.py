"""One estimator protocol across invopt.inverse: parameters, state reset, one vocabulary."""

from __future__ import annotations

import control
import numpy as np
import pytest

from invopt.errors import NotFittedError, ShapeError, UnknownNameError
from invopt.inverse import InverseLQR
from invopt.inverse.kkt import InverseKKT
from invopt.inverse.mpc import InverseMPC
from invopt.lqr import CARESolution, care
from invopt.testing.synthetic import go2_srb_log, random_system


def test_care_returns_a_named_tuple_that_still_unpacks():
    s = random_system(4, seed=2)
    sol = care(s.A, s.B, s.H_X, s.H_F)
    assert isinstance(sol, CARESolution)
    P, K = sol
    assert P is sol.P and K is sol.K
    K_ref, P_ref, _ = control.lqr(s.A, s.B, s.H_X, s.H_F)  # python-control as the oracle
    np.testing.assert_allclose(sol.P, P_ref, rtol=1e-8)
    np.testing.assert_allclose(sol.K, K_ref, rtol=1e-8)


@pytest.mark.parametrize("cls", [InverseLQR, InverseKKT, InverseMPC])
def test_get_and_set_params_round_trip(cls):
    est = cls()
    params = est.get_params()
    assert params and cls(**params).get_params() == params
    key = next(iter(params))
    assert est.set_params(**{key: params[key]}) is est
    with pytest.raises(UnknownNameError, match=rf"unknown {cls.__name__} parameter 'nope'"):
        est.set_params(**{key: params[key]}, nope=1)
    assert est.get_params() == params  # nothing set when one name is wrong


@pytest.fixture(scope="module")
def srb_fit():
    log, _ = go2_srb_log(600, seed=4, gait="trot")
    return InverseLQR(model="srb").fit(log), log


def test_predict_samples_is_predict_on_the_samples_of_a_log(srb_fit):
    est, log = srb_fit
    s = est.reduced_.samples(log.frame)
    np.testing.assert_array_equal(est.predict_samples(s.e, s.rho, s.contact), est.predict(log))
    assert isinstance(est.residual_, float)
    assert all(type(v) is tuple and len(v) == 2 and all(type(x) is float for x in v)
               for v in est.intervals_.values())  # the type InverseKKT and InverseMPC use
    with pytest.raises(ShapeError, match="the SRB policy needs the samples' foot offsets"):
        est.predict_samples(s.e)


def test_regressed_gain_needs_a_log_fit():
    s = random_system(4, seed=3)
    est = InverseLQR().fit_gain(s.K, s.A, s.B)
    with pytest.raises(NotFittedError, match="fit it on a log to regress the gain"):
        est.regressed_gain(None)


def test_regressed_gain_of_a_joint_log_is_the_least_squares_gain():
    """Oracle: NumPy's least squares of the forces on the states and a constant (exact
    torques, so any subset of rows gives the same gain)."""
    import pinocchio as pin

    from invopt.testing.synthetic import joint_log

    model = pin.buildSampleModelManipulator()
    log, _ = joint_log(model, 2000, seed=5)  # exact torques: the regression is exact
    est = InverseLQR(model="joint", pin_model=model).fit(log)
    x, F = est.reduced_.samples(log.frame)
    X = np.column_stack([x, np.ones(len(x))])
    coef = np.linalg.lstsq(X, F, rcond=None)[0]
    np.testing.assert_allclose(est.regressed_gain(log), -coef[:-1].T, rtol=1e-6, atol=1e-9)

