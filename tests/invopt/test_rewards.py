"""Reward structures: terms, bases, normalisation and error paths."""

import numpy as np
import pytest

from invopt.errors import ShapeError, UnknownNameError
from invopt.models import SRBModel
from invopt.rewards import Group, make_structure


def test_diagonal_structure_matrices_and_normalisation():
    s = make_structure("diagonal", ["a", "b", "c"], ["u", "v"])
    assert s.terms == ("a", "b", "c", "u", "v")
    theta = np.array([1.0, 2.0, 3.0, 4.0, 6.0])
    assert np.array_equal(s.H_X(theta), np.diag([1.0, 2.0, 3.0]))
    assert np.array_equal(s.H_F(theta), np.diag([4.0, 6.0]))
    th = s.normalise(theta)
    assert np.trace(s.H_F(th)) == pytest.approx(2.0)
    assert np.allclose(th / theta, th[0] / theta[0])  # a pure rescaling
    assert "trace(H_F) = 2, the number of force components" in s.normalisation
    assert np.allclose(s.theta_from(s.H_X(theta), s.H_F(theta)), theta)
    assert s.nonnegative


def test_srb_groups_tie_force_weights_across_feet():
    sg, fg = SRBModel(15.0, np.eye(3), np.zeros(3)).groups()
    names = [f"s{i}" for i in range(12)]
    fn = [f"f{i}" for i in range(12)]
    diag = make_structure("diagonal", names, fn, sg, fg)
    assert diag.force_terms == ("fx", "fy", "fz")
    H_F = diag.H_F(np.r_[np.ones(12), 1.0, 2.0, 3.0])
    assert np.array_equal(H_F, np.kron(np.eye(4), np.diag([1.0, 2.0, 3.0])))
    block = make_structure("block", names, fn, sg, fg)
    assert len(block.state_terms) == 4 * 6 and len(block.force_terms) == 6
    assert "orientation[roll,pitch]" in block.state_terms
    E = block.force_basis[block.force_terms.index("f[fx,fy]")]
    assert E[0, 1] == E[1, 0] == E[3, 4] == 1.0 and E[0, 0] == 0.0


def test_full_structure_term_count():
    s = make_structure("full", [f"x{i}" for i in range(5)], ["u", "v"])
    assert s.n_params == 15 + 3
    assert not s.nonnegative
    H = s.H_X(np.arange(s.n_params, dtype=float))
    assert np.array_equal(H, H.T)


def test_errors():
    with pytest.raises(UnknownNameError, match="unknown reward structure 'sparse'"):
        make_structure("sparse", ["a"], ["u"])
    with pytest.raises(ShapeError, match=r"without a weight"):
        make_structure("diagonal", ["a", "b"], ["u"], state_groups=[Group("g", ((0,),), ("a",))])
    with pytest.raises(ShapeError, match=r"must hold 2 indices"):
        make_structure("block", ["a", "b"], ["u"], state_groups=[Group("g", ((0,),), ("a", "b"))])
    s = make_structure("diagonal", ["a"], ["u"])
    with pytest.raises(ShapeError, match=r"expected \(2,\), found \(3,\)"):
        s.H_X(np.ones(3))
    with pytest.raises(ShapeError, match="not positive"):
        s.normalise(np.array([1.0, 0.0]))
    with pytest.raises(ShapeError, match=r"for H_F"):
        s.theta_from(np.eye(1), np.eye(2))
