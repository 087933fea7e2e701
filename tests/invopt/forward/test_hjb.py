"""HJB policy iteration: LQ vs the CARE, closed-form nonlinear values, monotone steps, errors."""

import numpy as np
import pytest
import scipy.linalg as sla

from invopt.errors import ConfigError, InfeasibleFitError, NotFittedError, ShapeError
from invopt.forward import ControlAffineSystem, HJBPolicyIteration, PolynomialFeatures
from invopt.lqr import care, kleinman, stabilising_gain
from invopt.testing.synthetic import random_system


def scalar_system(f, b, q):
    return ControlAffineSystem(1, f, lambda X: np.full((len(X), 1, 1), b), np.eye(1),
                               state_cost=q)


# -- features ----------------------------------------------------------------------------------
def test_features_count_and_gradient_against_finite_differences():
    feats = PolynomialFeatures(3, degree=4)
    # monomials of degree 1..4 in 3 variables: C(3+4, 4) - 1
    assert feats.n_features == 34
    rng = np.random.default_rng(0)
    X = rng.uniform(-1, 1, (5, 3))
    h = 1e-6
    fd = np.stack([(feats.transform(X + h * e) - feats.transform(X - h * e)) / (2 * h)
                   for e in np.eye(3)], axis=-1)
    assert np.abs(feats.gradient(X) - fd).max() < 1e-8
    # the monomial x0 * x2^2 evaluates as such
    j = next(i for i, e in enumerate(feats.exponents_) if tuple(e) == (1, 0, 2))
    assert np.allclose(feats.transform(X)[:, j], X[:, 0] * X[:, 2] ** 2)


def test_quadratic_part_reproduces_the_quadratic_form():
    feats = PolynomialFeatures(3, degree=2, min_degree=2)
    rng = np.random.default_rng(1)
    W = rng.standard_normal((3, 3))
    P = W @ W.T
    X = rng.standard_normal((20, 3))
    theta = np.linalg.lstsq(feats.transform(X), np.einsum("ni,ij,nj->n", X, P, X),
                            rcond=None)[0]
    assert np.abs(feats.quadratic_part(theta) - P).max() < 1e-12


# -- (a) LQ: policy iteration on the PDE is Kleinman and agrees with the CARE -------------------
@pytest.mark.parametrize("tau", [None, 0.5])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_lq_case_agrees_with_care(tau, seed):
    s = random_system(4, m=2, seed=seed)
    system = ControlAffineSystem.linear(s.A, s.B, s.H_X, s.H_F)
    pi = HJBPolicyIteration(degree=2, tau=tau, tol=1e-12).solve(
        system, stabilising_gain(s.A, s.B))
    P, K = care(s.A, s.B, s.H_X, s.H_F, tau)
    P_pi = pi.features_.quadratic_part(pi.theta_)
    K_pi = -pi.policy(np.eye(4)).T  # F = -K x evaluated at the unit states
    assert np.abs(P_pi - P).max() <= 1e-8 * np.abs(P).max()
    assert np.abs(K_pi - K).max() <= 1e-8 * np.abs(K).max()
    # the linear features carry nothing and the HJB holds at the points
    lin = pi.features_.exponents_.sum(axis=1) == 1
    assert np.abs(pi.theta_[lin]).max() <= 1e-8 * np.abs(P).max()
    assert pi.residual_ <= 1e-8 * np.abs(P).max()
    assert 2 <= pi.n_iter_ <= 15


def test_first_evaluation_is_the_lyapunov_solution_and_final_is_kleinman():
    # evaluation of F = -K0 x: (A - B K0)^T P0 + P0 (A - B K0) + H_X + K0^T H_F K0 = 0
    s = random_system(4, m=1, seed=3)
    K0 = stabilising_gain(s.A, s.B)
    system = ControlAffineSystem.linear(s.A, s.B, s.H_X, s.H_F)
    pi = HJBPolicyIteration(degree=2, tol=1e-12).solve(system, K0)
    Acl = s.A - s.B @ K0
    P0 = sla.solve_continuous_lyapunov(Acl.T, -(s.H_X + K0.T @ s.H_F @ K0))
    X = pi.points_
    V0 = np.einsum("ni,ij,nj->n", X, P0, X)
    assert np.abs(pi.value_history_[0] - V0).max() <= 1e-9 * np.abs(V0).max()
    P_k, _ = kleinman(s.A, s.B, s.H_X, s.H_F, None, K0=K0)
    assert np.abs(pi.features_.quadratic_part(pi.theta_) - P_k).max() <= 1e-8 * np.abs(P_k).max()


# -- (b) nonlinear, closed-form value by the converse-HJB construction -------------------------
def test_converse_hjb_scalar_value_recovered():
    # x' = sin x + b u, cost q(x) + u^2, V(x) = x^2 + x^4 / 2 chosen, q from the HJB:
    # q = V/tau + b^2 V'^2 / 4 - V' sin x >= V/tau (b^2 >= 2 and |sin x| <= |x + x^3|)
    b, tau = 1.5, 4.0
    V = lambda x: x**2 + 0.5 * x**4  # noqa: E731
    dV = lambda x: 2 * x + 2 * x**3  # noqa: E731

    def q(X):
        x = X[:, 0]
        return V(x) / tau + 0.25 * b * b * dV(x) ** 2 - dV(x) * np.sin(x)

    system = scalar_system(np.sin, b, q)
    pi = HJBPolicyIteration(degree=6, tau=tau, box=1.5, tol=1e-12).solve(system)
    xs = np.linspace(-1.5, 1.5, 61)[:, None]
    assert np.abs(pi.value(xs) - V(xs[:, 0])).max() <= 1e-10
    assert np.abs(pi.policy(xs)[:, 0] + 0.5 * b * dV(xs[:, 0])).max() <= 1e-9
    assert pi.residual_ <= 1e-10


def polynomial_change_system():
    """LQ in z = T(x) = (x1, x2 + x1^2): nonlinear in x, every value is T^T P_k T."""
    A = np.array([[0.0, 1.0], [2.0, -0.5]])
    Bz = np.array([[0.0], [1.0]])
    H_X, H_F = np.diag([1.0, 0.5]), np.array([[0.3]])

    def T(X):
        return np.column_stack([X[:, 0], X[:, 1] + X[:, 0] ** 2])

    def Jinv(X):  # inverse Jacobian of T
        J = np.zeros((len(X), 2, 2))
        J[:, 0, 0] = J[:, 1, 1] = 1.0
        J[:, 1, 0] = -2 * X[:, 0]
        return J

    f = lambda X: np.einsum("nij,nj->ni", Jinv(X), T(X) @ A.T)  # noqa: E731
    B = lambda X: Jinv(X) @ Bz  # noqa: E731
    q = lambda X: np.einsum("ni,ij,nj->n", T(X), H_X, T(X))  # noqa: E731
    system = ControlAffineSystem(2, f, B, H_F, state_cost=q)
    return system, T, A, Bz, H_X, H_F


@pytest.mark.parametrize("tau", [None, 1.0])
def test_polynomial_change_of_coordinates_value_and_monotone_improvement(tau):
    system, T, A, Bz, H_X, H_F = polynomial_change_system()
    K0 = stabilising_gain(A, Bz)
    pi = HJBPolicyIteration(degree=4, tau=tau, box=1.0, tol=1e-12).solve(
        system, lambda X: -T(X) @ K0.T)
    P, _ = care(A, Bz, H_X, H_F, tau)
    xs = np.random.default_rng(5).uniform(-1, 1, (50, 2))
    V_true = np.einsum("ni,ij,nj->n", T(xs), P, T(xs))
    assert np.abs(pi.value(xs) - V_true).max() <= 1e-9 * V_true.max()
    # (c) monotone improvement: V_{k+1} <= V_k at every collocation point
    H = pi.value_history_
    assert len(H) >= 3
    steps = np.diff(H, axis=0)
    assert steps.max() <= 1e-10 * H.max()
    assert steps[0].min() < -1e-3 * H.max()  # the first step improves markedly


def test_converse_hjb_improvement_is_monotone_up_to_the_fit():
    # sin example with an initial policy far from optimal (gain 3x the LQR gain):
    # the improvement of the first steps dominates the approximation error of the basis
    b, tau = 1.5, 4.0

    def q(X):
        x = X[:, 0]
        v, dv = x**2 + 0.5 * x**4, 2 * x + 2 * x**3
        return v / tau + 0.25 * b * b * dv**2 - dv * np.sin(x)

    pi = HJBPolicyIteration(degree=10, tau=tau, box=1.0, tol=1e-12).solve(
        scalar_system(np.sin, b, q), np.array([[6.0]]))
    H = pi.value_history_
    steps = np.diff(H, axis=0)
    assert steps[0].min() < -0.05 * H.max()
    assert steps.max() <= 1e-5 * H.max()


# -- error paths --------------------------------------------------------------------------------
def test_singular_policy_evaluation():
    s = random_system(4, m=2, seed=0)
    system = ControlAffineSystem.linear(s.A, s.B, s.H_X, s.H_F)
    with pytest.raises(InfeasibleFitError, match="singular: 5 collocation points for 14"):
        HJBPolicyIteration().solve(system, stabilising_gain(s.A, s.B),
                                   points=np.ones((5, 4)))
    with pytest.raises(InfeasibleFitError, match="smallest relative singular value"):
        HJBPolicyIteration().solve(system, stabilising_gain(s.A, s.B),
                                   points=np.ones((50, 4)))


def test_non_stabilising_policy_is_reported():
    system = ControlAffineSystem.linear([[1.0]], [[1.0]], [[1.0]], [[1.0]])
    with pytest.raises(InfeasibleFitError, match="negative cost-to-go"):
        HJBPolicyIteration().solve(system, np.zeros((1, 1)))


def test_no_convergence():
    s = random_system(4, m=2, seed=0)
    system = ControlAffineSystem.linear(s.A, s.B, s.H_X, s.H_F)
    with pytest.raises(InfeasibleFitError, match="did not converge in 2 iterations"):
        HJBPolicyIteration(max_iter=2).solve(system, stabilising_gain(s.A, s.B))


def test_linearisation_without_lqr_gain():
    # B(x) = x: the linearisation at 0 has B = 0 and an unstable A
    system = ControlAffineSystem(1, lambda X: X, lambda X: X[:, :, None], np.eye(1),
                                 H_X=np.eye(1))
    with pytest.raises(InfeasibleFitError, match="pass a stabilising policy0"):
        HJBPolicyIteration().solve(system)


def test_not_solved():
    with pytest.raises(NotFittedError, match="call solve"):
        HJBPolicyIteration().value(np.zeros((1, 1)))


def test_configuration_errors():
    lin = ControlAffineSystem.linear([[-1.0]], [[1.0]], [[1.0]], [[1.0]])
    with pytest.raises(ConfigError, match="tau must be a positive"):
        HJBPolicyIteration(tau=-1.0).solve(lin)
    with pytest.raises(ConfigError, match="max_iter >= 1"):
        HJBPolicyIteration(max_iter=0).solve(lin)
    with pytest.raises(ConfigError, match="min_degree <= degree"):
        HJBPolicyIteration(degree=0).solve(lin)
    with pytest.raises(ConfigError, match="positive box"):
        HJBPolicyIteration(box=0.0).solve(lin)
    with pytest.raises(ConfigError, match="n_states >= 1"):
        PolynomialFeatures(0)
    bad_hf = ControlAffineSystem.linear([[-1.0]], [[1.0]], [[1.0]], [[-1.0]])
    with pytest.raises(ConfigError, match="H_F must be positive definite"):
        HJBPolicyIteration().solve(bad_hf)
    both = ControlAffineSystem(1, lambda X: -X, lambda X: np.ones((len(X), 1, 1)), np.eye(1))
    with pytest.raises(ConfigError, match="exactly one of H_X and state_cost"):
        HJBPolicyIteration().solve(both)
    offset = ControlAffineSystem(1, lambda X: 1.0 - X, lambda X: np.ones((len(X), 1, 1)),
                                 np.eye(1), H_X=np.eye(1))
    with pytest.raises(ConfigError, match="equilibrium at the origin"):
        HJBPolicyIteration().solve(offset)


def test_shape_errors():
    lin = ControlAffineSystem.linear([[-1.0, 0.0], [0.0, -2.0]], [[1.0], [0.0]], np.eye(2),
                                     [[1.0]])
    with pytest.raises(ShapeError, match=r"expected \(1, 2\), found \(2, 2\) for the gain"):
        HJBPolicyIteration().solve(lin, np.eye(2))
    with pytest.raises(ShapeError, match=r"expected \(N, 2\), found \(10, 3\) for points"):
        HJBPolicyIteration().solve(lin, np.zeros((1, 2)), points=np.zeros((10, 3)))
    with pytest.raises(ShapeError, match="for policy0"):
        HJBPolicyIteration().solve(lin, lambda X: X)
    bad_b = ControlAffineSystem(2, lambda X: -X, lambda X: np.ones((len(X), 2)), np.eye(1),
                                H_X=np.eye(2))
    with pytest.raises(ShapeError, match=r"expected \(1, 2, 1\), found \(1, 2\) for B"):
        HJBPolicyIteration().solve(bad_b)
    bad_hx = ControlAffineSystem(2, lambda X: -X, lambda X: np.ones((len(X), 2, 1)), np.eye(1),
                                 H_X=np.eye(3))
    with pytest.raises(ShapeError, match=r"found \(3, 3\) for H_X"):
        HJBPolicyIteration().solve(bad_hx)
    with pytest.raises(ShapeError, match=r"expected \(N, 3\)"):
        PolynomialFeatures(3).transform(np.zeros(3))
