"""Policy iteration on the discounted HJB equation by collocation.

For a control-affine system :math:`\\dot x = f(x) + B(x) F` and the discounted cost
(the convention of :mod:`invopt.lqr`)

.. math::

    J = \\int_0^\\infty e^{-t/\\tau} r(x, F)\\, dt , \\qquad
    r(x, F) = q(x) + F^T H_F F , \\quad q(x) = x^T H_X x \\text{ (or any } q \\ge 0),

the cost-to-go :math:`V(x)` solves the Hamilton-Jacobi-Bellman equation

.. math::

    \\frac{1}{\\tau} V(x) = \\min_F \\left[ r(x, F) + \\frac{\\partial V}{\\partial x}
    \\left(f(x) + B(x) F\\right) \\right] , \\qquad
    F^*(x) = -\\tfrac12 H_F^{-1} B(x)^T \\frac{\\partial V}{\\partial x}^T .

The proposal (theory.md sec. 2) writes the same with the reward :math:`Q = -V`
(:math:`Q \\le 0`, maximised): :math:`F^* = \\tfrac12 H_F^{-1} B^T \\partial Q/\\partial p^T`.

With :math:`V(x) = \\theta^T \\phi(x)` (monomials of degree ``min_degree`` to
``degree``), policy evaluation of a policy :math:`F_k` is linear in :math:`\\theta`:

.. math::

    \\theta^T \\left[ \\tfrac{1}{\\tau} \\phi(x_i)
    - \\frac{\\partial \\phi}{\\partial x}(x_i) \\left(f(x_i) + B(x_i) F_k(x_i)\\right) \\right]
    = r(x_i, F_k(x_i)) ,

solved by least squares at collocation points :math:`x_i`; the improvement is
:math:`F_{k+1} = -\\tfrac12 H_F^{-1} B^T \\partial V_k/\\partial x^T`. In the LQ case
(:math:`f = A x`, constant :math:`B`, quadratic features) this is Kleinman's
algorithm (:func:`invopt.lqr.kleinman`) and converges to the CARE solution.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable

import numpy as np

from invopt.errors import ConfigError, InfeasibleFitError, NotFittedError, ShapeError

__all__ = ["ControlAffineSystem", "HJBPolicyIteration", "PolynomialFeatures"]

Array = np.ndarray


class PolynomialFeatures:
    """All monomials :math:`\\prod_j x_j^{e_j}` with ``min_degree <= sum e <= degree``.

    Parameters
    ----------
    n_states : int
        State dimension ``n``.
    degree, min_degree : int
        Largest and smallest total degree (``min_degree >= 1``: no constant, so
        :math:`V(0) = 0`).

    Attributes
    ----------
    exponents_ : ndarray (p, n)
        Exponents of the monomials, ordered by degree then lexicographically.
    """

    def __init__(self, n_states: int, degree: int = 2, min_degree: int = 1) -> None:
        if not (isinstance(n_states, int | np.integer) and n_states >= 1):
            raise ConfigError(f"expected n_states >= 1, found {n_states!r}", key="n_states")
        if not 1 <= min_degree <= degree:
            raise ConfigError(
                f"expected 1 <= min_degree <= degree, found min_degree={min_degree}, "
                f"degree={degree}; use degree >= 2 for a quadratic value function",
                key="degree",
            )
        self.n_states, self.degree, self.min_degree = int(n_states), int(degree), int(min_degree)
        combos = [c for d in range(min_degree, degree + 1)
                  for c in itertools.combinations_with_replacement(range(n_states), d)]
        self.exponents_ = np.array([np.bincount(c, minlength=n_states) for c in combos])
        # variable indices of each monomial, padded with index n (a column of ones)
        self._combos = np.array([c + (n_states,) * (degree - len(c)) for c in combos])

    @property
    def n_features(self) -> int:
        """Number of monomials ``p``."""
        return len(self.exponents_)

    def _factors(self, X: Array) -> Array:
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[1] != self.n_states:
            raise ShapeError(f"expected (N, {self.n_states}), found {X.shape} for the states X")
        Xp = np.concatenate([X, np.ones((len(X), 1))], axis=1)
        return Xp[:, self._combos]  # (N, p, degree): the factors of each monomial

    def transform(self, X: Array) -> Array:
        """Features :math:`\\phi(X)`, shape (N, p), of states ``X`` (N, n)."""
        return self._factors(X).prod(axis=2)

    def gradient(self, X: Array) -> Array:
        """Jacobian :math:`\\partial \\phi / \\partial x`, shape (N, p, n)."""
        F = self._factors(X)
        p = np.arange(self.n_features)
        out = np.zeros((len(F), self.n_features, self.n_states + 1))
        for k in range(self.degree):  # product rule over the factors of each monomial
            out[:, p, self._combos[:, k]] += np.delete(F, k, axis=2).prod(axis=2)
        return out[:, :, : self.n_states]

    def quadratic_part(self, theta: Array) -> Array:
        """Symmetric P (n, n) whose :math:`x^T P x` is the degree-2 part of :math:`V`."""
        theta = np.asarray(theta, dtype=float)
        P = np.zeros((self.n_states, self.n_states))
        for e, c in zip(self.exponents_, theta, strict=True):
            if e.sum() != 2:
                continue
            idx = np.flatnonzero(e)
            if len(idx) == 1:
                P[idx[0], idx[0]] = c
            else:
                P[idx[0], idx[1]] = P[idx[1], idx[0]] = c / 2.0
        return P


@dataclasses.dataclass(frozen=True, eq=False)
class ControlAffineSystem:
    """:math:`\\dot x = f(x) + B(x) F` with running cost :math:`q(x) + F^T H_F F`.

    Parameters
    ----------
    n_states : int
        State dimension ``n``.
    f : callable
        Drift, states (N, n) -> (N, n); the origin must be an equilibrium.
    B : callable
        Input matrix, states (N, n) -> (N, n, m).
    H_F : ndarray (m, m)
        Force weight, positive definite.
    H_X : ndarray (n, n), optional
        Quadratic state weight, :math:`q(x) = x^T H_X x` (give this or ``state_cost``).
    state_cost : callable, optional
        States (N, n) -> (N,), a general :math:`q(x) \\ge 0` with :math:`q(0) = 0`.
    """

    n_states: int
    f: Callable[[Array], Array]
    B: Callable[[Array], Array]
    H_F: Array
    H_X: Array | None = None
    state_cost: Callable[[Array], Array] | None = None

    @classmethod
    def linear(cls, A: Array, B: Array, H_X: Array, H_F: Array) -> ControlAffineSystem:
        """The LQ problem :math:`\\dot x = A x + B F`, cost :math:`x^T H_X x + F^T H_F F`."""
        A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
        return cls(len(A), lambda X: X @ A.T, lambda X: np.broadcast_to(B, (len(X), *B.shape)),
                   np.asarray(H_F, dtype=float), H_X=np.asarray(H_X, dtype=float))

    def q(self, X: Array) -> Array:
        """State cost :math:`q(X)`, shape (N,)."""
        if self.state_cost is not None:
            return np.asarray(self.state_cost(X), dtype=float).reshape(len(X))
        return np.einsum("ni,ij,nj->n", X, self.H_X, X)


def _check_system(system: ControlAffineSystem) -> tuple[int, int]:
    n = system.n_states
    H_F = np.asarray(system.H_F, dtype=float)
    if H_F.ndim != 2 or H_F.shape[0] != H_F.shape[1]:
        raise ShapeError(f"expected a square (m, m) matrix, found {H_F.shape} for H_F")
    m = H_F.shape[0]
    if (system.H_X is None) == (system.state_cost is None):
        raise ConfigError("give exactly one of H_X and state_cost for the state cost q(x)",
                          key="state_cost")
    if system.H_X is not None and np.shape(system.H_X) != (n, n):
        raise ShapeError(f"expected ({n}, {n}), found {np.shape(system.H_X)} for H_X")
    if np.linalg.eigvalsh(0.5 * (H_F + H_F.T)).min() <= 0:
        raise ConfigError("H_F must be positive definite (the minimiser over F is unique only "
                          "then); found a non-positive eigenvalue", key="H_F")
    z = np.zeros((1, n))
    f0, B0 = np.asarray(system.f(z)), np.asarray(system.B(z))
    if f0.shape != (1, n):
        raise ShapeError(f"expected (1, {n}), found {f0.shape} for f(x) of one state")
    if B0.shape != (1, n, m):
        raise ShapeError(f"expected (1, {n}, {m}), found {B0.shape} for B(x) of one state")
    if np.abs(f0).max() > 1e-9:
        raise ConfigError(f"expected an equilibrium at the origin, found |f(0)| = "
                          f"{np.abs(f0).max():.3g}; shift the state so the target is x = 0",
                          key="f")
    return n, m


def _linearised_gain(system: ControlAffineSystem, tau: float | None, h: float = 1e-5) -> Array:
    """LQR gain of the linearisation at the origin (central differences)."""
    from invopt.lqr import care

    n = system.n_states
    E = h * np.eye(n)
    A = (system.f(E) - system.f(-E)).T / (2 * h)
    B = np.asarray(system.B(np.zeros((1, n))))[0]
    if system.H_X is not None:
        H_X = np.asarray(system.H_X, dtype=float)
    else:  # Hessian of q at 0 by second differences, halved
        H_X = np.empty((n, n))
        for i, j in itertools.product(range(n), repeat=2):
            pts = np.stack([E[i] + E[j], E[i] - E[j], -E[i] + E[j], -E[i] - E[j]])
            qq = system.q(pts)
            H_X[i, j] = (qq[0] - qq[1] - qq[2] + qq[3]) / (8 * h * h)
        H_X = 0.5 * (H_X + H_X.T)
    try:
        return care(A, B, H_X, system.H_F, tau)[1]
    except InfeasibleFitError as exc:
        raise InfeasibleFitError(
            f"no LQR gain for the linearisation at the origin ({exc}); pass a stabilising "
            "policy0 to solve()"
        ) from exc


class HJBPolicyIteration:
    """Policy iteration on the HJB PDE with a polynomial value function.

    Parameters
    ----------
    degree, min_degree : int
        Monomial degrees of :math:`\\phi` (see :class:`PolynomialFeatures`).
    tau : float or None
        Discount time constant, s (``None``: undiscounted).
    max_iter : int
        Largest number of policy evaluations.
    tol : float
        Stop when :math:`\\|\\theta_{k} - \\theta_{k-1}\\| \\le` ``tol`` :math:`\\|\\theta_k\\|`.
    box : float or array (n,)
        Collocation points are drawn uniformly in :math:`[-\\mathrm{box}, \\mathrm{box}]`
        (when ``points`` is not given to :meth:`solve`).
    n_points : int or None
        Number of drawn points (default ``max(100, 10 p)``).
    random_state : int
        Seed of the point sampler.
    rcond : float
        Smallest relative singular value of the (column-scaled) evaluation matrix.

    Attributes
    ----------
    theta_ : ndarray (p,)
        Coefficients of :math:`V = \\theta^T \\phi`.
    features_ : PolynomialFeatures
    points_ : ndarray (N, n)
        Collocation points.
    n_iter_ : int
        Policy evaluations performed.
    value_history_ : ndarray (n_iter_, N)
        :math:`V_k(x_i)` of each evaluated policy (non-increasing in ``k`` when the
        evaluations are exact).
    residual_ : float
        RMS of the HJB residual of :math:`V` at the collocation points.
    """

    def __init__(self, degree: int = 2, tau: float | None = None, max_iter: int = 50,
                 tol: float = 1e-10, box: float | Array = 1.0, n_points: int | None = None,
                 random_state: int = 0, min_degree: int = 1, rcond: float = 1e-12) -> None:
        self.degree, self.tau, self.max_iter, self.tol = degree, tau, max_iter, tol
        self.box, self.n_points, self.random_state = box, n_points, random_state
        self.min_degree, self.rcond = min_degree, rcond

    # -- the learned functions -------------------------------------------------------------
    def _fitted(self) -> None:
        if not hasattr(self, "theta_"):
            raise NotFittedError("HJBPolicyIteration is not solved yet; call solve(system) first")

    def value(self, X: Array) -> Array:
        """Cost-to-go :math:`V(X)`, shape (N,)."""
        self._fitted()
        return self.features_.transform(X) @ self.theta_

    def value_gradient(self, X: Array) -> Array:
        """:math:`\\partial V/\\partial x`, shape (N, n)."""
        self._fitted()
        return np.einsum("npi,p->ni", self.features_.gradient(X), self.theta_)

    def policy(self, X: Array) -> Array:
        """Greedy force :math:`-\\tfrac12 H_F^{-1} B^T \\partial V/\\partial x^T`, shape (N, m)."""
        self._fitted()
        return self._improve(self.theta_, np.asarray(X, dtype=float))

    def _improve(self, theta: Array, X: Array, dPhi: Array | None = None) -> Array:
        dPhi = self.features_.gradient(X) if dPhi is None else dPhi
        G = np.einsum("npi,p->ni", dPhi, theta)
        BtG = np.einsum("nim,ni->nm", np.asarray(self._system.B(X)), G)
        return -0.5 * np.linalg.solve(self._system.H_F, BtG.T).T

    # -- the solver ------------------------------------------------------------------------
    def _points(self, n: int, points: Array | None) -> Array:
        p = self.features_.n_features
        if points is not None:
            X = np.asarray(points, dtype=float)
            if X.ndim != 2 or X.shape[1] != n:
                raise ShapeError(f"expected (N, {n}), found {X.shape} for points")
            return X
        box = np.broadcast_to(np.asarray(self.box, dtype=float), (n,))
        if not np.all(box > 0):
            raise ConfigError(f"expected a positive box half-width, found {self.box}", key="box")
        N = self.n_points if self.n_points is not None else max(100, 10 * p)
        return np.random.default_rng(self.random_state).uniform(-box, box, size=(N, n))

    def _evaluate(self, system, X, Phi, dPhi, q, F, k) -> Array:
        """Least-squares policy evaluation of the forces ``F`` (N, m) at ``X``."""
        xdot = system.f(X) + np.einsum("nim,nm->ni", np.asarray(system.B(X)), F)
        M = -np.einsum("npi,ni->np", dPhi, xdot)
        if self.tau is not None:
            M = M + Phi / self.tau
        rhs = q + np.einsum("nm,mk,nk->n", F, system.H_F, F)
        scale = np.linalg.norm(M, axis=0)
        scale[scale == 0] = 1.0
        U, s, Vt = np.linalg.svd(M / scale, full_matrices=False)
        if len(X) < M.shape[1] or s[-1] <= self.rcond * s[0]:
            raise InfeasibleFitError(
                f"policy evaluation {k} is singular: {len(X)} collocation points for "
                f"{M.shape[1]} features, smallest relative singular value "
                f"{s[-1] / s[0]:.2e} (expected > {self.rcond:g}); use more points spread over "
                "the box, a lower degree, or a policy that stabilises the closed loop"
            )
        theta = (Vt.T @ ((U.T @ rhs) / s)) / scale
        V = Phi @ theta
        if V.min() < -1e-6 * max(np.abs(V).max(), 1e-300):
            raise InfeasibleFitError(
                f"policy evaluation {k} gives a negative cost-to-go (min V = {V.min():.3g}): the "
                "policy does not stabilise the system on the box, or the basis cannot represent "
                "its cost; start from a stabilising policy0 (e.g. the LQR gain of the "
                "linearisation), raise the degree or shrink the box"
            )
        return theta

    def solve(self, system: ControlAffineSystem, policy0: Callable[[Array], Array] | Array | None
              = None, points: Array | None = None) -> HJBPolicyIteration:
        """Run policy iteration from ``policy0``.

        Parameters
        ----------
        system : ControlAffineSystem
        policy0 : callable (N, n) -> (N, m), ndarray (m, n) gain ``K0`` (:math:`F = -K_0 x`),
            or None for the LQR gain of the linearisation at the origin.
        points : ndarray (N, n), optional
            Collocation points (default: drawn in the box).

        Raises
        ------
        InfeasibleFitError
            If a policy evaluation is singular or gives a negative cost (non-stabilising
            policy), or the iteration does not converge in ``max_iter``.
        """
        if self.tau is not None and not self.tau > 0:
            raise ConfigError(f"tau must be a positive number of seconds or None, found "
                              f"{self.tau}", key="tau")
        if not (self.max_iter >= 1 and self.tol > 0):
            raise ConfigError(f"expected max_iter >= 1 and tol > 0, found {self.max_iter}, "
                              f"{self.tol}", key="max_iter")
        n, m = _check_system(system)
        self._system = system
        self.features_ = PolynomialFeatures(n, self.degree, self.min_degree)
        X = self._points(n, points)
        if policy0 is None:
            policy0 = _linearised_gain(system, self.tau)
        if not callable(policy0):
            K0 = np.asarray(policy0, dtype=float)
            if K0.shape != (m, n):
                raise ShapeError(f"expected ({m}, {n}), found {K0.shape} for the gain policy0")
            F = -X @ K0.T
        else:
            F = np.asarray(policy0(X), dtype=float)
            if F.shape != (len(X), m):
                raise ShapeError(f"expected ({len(X)}, {m}), found {F.shape} for policy0(points)")
        Phi, dPhi, q = self.features_.transform(X), self.features_.gradient(X), system.q(X)
        history, theta_old, change = [], None, np.inf
        for k in range(self.max_iter):
            theta = self._evaluate(system, X, Phi, dPhi, q, F, k)
            history.append(Phi @ theta)
            if theta_old is not None:
                change = np.linalg.norm(theta - theta_old) / max(np.linalg.norm(theta), 1e-300)
                if change <= self.tol:
                    break
            theta_old = theta
            F = self._improve(theta, X, dPhi)
        else:
            raise InfeasibleFitError(
                f"policy iteration did not converge in {self.max_iter} iterations (last relative "
                f"change of theta {change:.2e}, expected <= {self.tol:g}); raise max_iter, loosen "
                "tol, or raise the degree so the value function fits the PDE"
            )
        self.theta_, self.points_, self.n_iter_ = theta, X, k + 1
        self.value_history_ = np.array(history)
        self.residual_ = float(np.sqrt(np.mean(self.hjb_residual(X) ** 2)))
        return self

    def hjb_residual(self, X: Array) -> Array:
        """HJB residual :math:`V/\\tau - \\min_F[r + \\partial V/\\partial x (f + B F)]`, (N,)."""
        self._fitted()
        X = np.asarray(X, dtype=float)
        s = self._system
        F = self.policy(X)
        xdot = s.f(X) + np.einsum("nim,nm->ni", np.asarray(s.B(X)), F)
        ham = s.q(X) + np.einsum("nm,mk,nk->n", F, s.H_F, F) + np.einsum(
            "ni,ni->n", self.value_gradient(X), xdot)
        lhs = self.value(X) / self.tau if self.tau is not None else 0.0
        return lhs - ham
