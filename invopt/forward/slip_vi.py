"""Value iteration on the SLIP runner's apex return map (:mod:`invopt.forward.slip`).

At a fixed energy the apex state is its height alone (the forward speed follows from
it), so the map :math:`y_{k+1} = P(y_k, \\alpha_k)` over a grid of apex heights and
touchdown angles is a finite Markov decision process: :func:`transition_table` tabulates
it once (the batch integrator, linear interpolation between grid heights),
:func:`value_iteration` minimises the discounted cost of the next apex height's distance
from a target (a fall costs ``fall_cost`` and ends the run), :func:`evaluate_policy`
solves the same Bellman equation for a fixed policy as one linear system (the
independent check of the value iteration), and :func:`rollout` runs a policy on the real
map.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from invopt.errors import ConfigError, InfeasibleFitError, ShapeError, UnknownNameError
from invopt.forward.slip import SLIPParams, apex_map, apex_map_batch

__all__ = ["TransitionTable", "ValueIterationResult", "evaluate_policy", "rollout",
           "transition_table", "value_iteration"]


@dataclasses.dataclass(frozen=True, eq=False)
class TransitionTable:
    """Next apex heights for every (grid height, touchdown angle) at a fixed energy.

    ``next_height`` and ``fell`` have shape (n_heights, n_alphas); ``next_height`` is nan
    where the step falls. ``build_time`` is the wall time of :func:`transition_table`, s.
    """

    heights: np.ndarray
    alphas: np.ndarray
    energy: float
    params: SLIPParams
    next_height: np.ndarray
    fell: np.ndarray
    build_time: float


def transition_table(heights: np.ndarray, alphas: np.ndarray, energy: float,
                     params: SLIPParams | None = None, method: str = "batch"
                     ) -> TransitionTable:
    """Next heights for every grid height and angle, computed once and reused.

    ``method="batch"``: :func:`apex_map_batch` (all steps in one vectorised pass);
    ``"solve_ivp"``: :func:`apex_map` point by point (adaptive DOP853 with events).

    Raises
    ------
    ShapeError
        If the grids are not increasing 1-D arrays of at least two points.
    ConfigError
        If the energy is too low for the largest height, a height is not positive or an
        angle is outside (0, pi/2).
    UnknownNameError
        On an unknown ``method``.
    """
    if method not in ("batch", "solve_ivp"):
        raise UnknownNameError("transition-table method", method, ("batch", "solve_ivp"))
    p = params if params is not None else SLIPParams()
    heights, alphas = np.asarray(heights, dtype=float), np.asarray(alphas, dtype=float)
    for name, grid in (("heights", heights), ("alphas", alphas)):
        if grid.ndim != 1 or len(grid) < 2 or np.any(np.diff(grid) <= 0):
            raise ShapeError(f"expected an increasing 1-D grid of >= 2 points, found shape "
                             f"{grid.shape} for {name}; use np.linspace")
    if not (heights[0] > 0 and alphas[0] > 0 and alphas[-1] < np.pi / 2):
        raise ConfigError(f"expected heights > 0 m and angles in (0, pi/2) rad, found heights "
                          f"from {heights[0]:.4g} m, angles {alphas[0]:.4g}..{alphas[-1]:.4g} "
                          "rad; convert degrees with np.radians", key="alphas")
    t0 = time.perf_counter()
    speeds = p.apex_speed(heights, energy)
    if method == "batch":
        nxt = apex_map_batch(heights[:, None], speeds[:, None], alphas[None, :], p)
    else:
        nxt = np.array([[apex_map((y, v), alpha, p).height for alpha in alphas]
                        for y, v in zip(heights, speeds, strict=True)])
    return TransitionTable(heights, alphas, float(energy), p, nxt, np.isnan(nxt),
                           time.perf_counter() - t0)


@dataclasses.dataclass(frozen=True, eq=False)
class ValueIterationResult:
    """Value table, greedy policy and the model they were computed on.

    ``value`` (n_heights,), ``policy`` (n_heights,) indices into ``table.alphas``,
    ``alpha`` the greedy angles, rad; ``cost`` (n_heights, n_alphas) stage costs and
    ``transition`` (n_alphas, n_heights, n_heights) the interpolation matrices.
    """

    table: TransitionTable
    target: float
    gamma: float
    value: np.ndarray
    policy: np.ndarray
    alpha: np.ndarray
    n_iter: int
    cost: np.ndarray
    transition: np.ndarray


def _model(table: TransitionTable, target: float, fall_cost: float):
    """Stage costs (nh, na) and interpolation matrices (na, nh, nh); falls are terminal."""
    h, nh = table.heights, len(table.heights)
    cost = np.where(table.fell, fall_cost, (table.next_height - target) ** 2)
    y = np.clip(np.nan_to_num(table.next_height, nan=h[0]), h[0], h[-1])
    j = np.clip(np.searchsorted(h, y, side="right") - 1, 0, nh - 2)
    w = (y - h[j]) / (h[j + 1] - h[j])
    P = np.zeros((len(table.alphas), nh, nh))
    ii, aa = np.meshgrid(np.arange(nh), np.arange(len(table.alphas)), indexing="ij")
    live = ~table.fell
    np.add.at(P, (aa[live], ii[live], j[live]), 1.0 - w[live])
    np.add.at(P, (aa[live], ii[live], j[live] + 1), w[live])
    return cost, P


def _check_task(gamma: float, fall_cost: float) -> None:
    if not 0 < gamma < 1:
        raise ConfigError(f"expected a discount gamma in (0, 1), found {gamma}", key="gamma")
    if not fall_cost > 0:
        raise ConfigError(f"expected a positive fall cost, found {fall_cost}", key="fall_cost")


def value_iteration(table: TransitionTable, target: float, gamma: float = 0.9,
                    fall_cost: float = 10.0, tol: float = 1e-12, max_iter: int = 10_000
                    ) -> ValueIterationResult:
    """Value iteration :math:`V \\leftarrow \\min_a [c_a + \\gamma P_a V]` to ``max |dV| <= tol``.

    The stopping rule bounds the distance to the fixed point by
    ``tol * gamma / (1 - gamma)``; the greedy policy is taken from the final ``V``.

    Raises
    ------
    ConfigError
        On gamma outside (0, 1) or a non-positive fall cost.
    InfeasibleFitError
        If the iteration does not converge in ``max_iter`` sweeps.
    """
    _check_task(gamma, fall_cost)
    if not (max_iter >= 1 and tol > 0):
        raise ConfigError(f"expected max_iter >= 1 and tol > 0, found {max_iter}, {tol}",
                          key="max_iter")
    cost, P = _model(table, target, fall_cost)
    V = np.zeros(len(table.heights))
    n_iter = 0
    while n_iter < max_iter:
        V_new = (cost + gamma * np.einsum("aij,j->ia", P, V)).min(axis=1)
        delta, V, n_iter = np.abs(V_new - V).max(), V_new, n_iter + 1
        if delta <= tol:
            break
    else:
        raise InfeasibleFitError(
            f"value iteration did not converge in {max_iter} sweeps (last change {delta:.2e}, "
            f"expected <= {tol:g}); raise max_iter (about log(tol)/log(gamma) sweeps are "
            "needed) or lower gamma")
    Qv = cost + gamma * np.einsum("aij,j->ia", P, V)
    policy = Qv.argmin(axis=1)
    return ValueIterationResult(table, float(target), float(gamma), V, policy,
                                table.alphas[policy], n_iter, cost, P)


def evaluate_policy(result: ValueIterationResult, policy: np.ndarray | None = None
                    ) -> np.ndarray:
    """Value of a grid policy by one linear solve, :math:`(I - \\gamma P_\\pi) V = c_\\pi`.

    ``policy`` (n_heights,) angle indices; default the greedy policy of ``result``.
    """
    pol = result.policy if policy is None else np.asarray(policy, dtype=int)
    nh = len(result.table.heights)
    if pol.shape != (nh,):
        raise ShapeError(f"expected ({nh},), found {pol.shape} for policy")
    rows = np.arange(nh)
    P_pi = result.transition[pol, rows, :]
    return np.linalg.solve(np.eye(nh) - result.gamma * P_pi, result.cost[rows, pol])


def rollout(result: ValueIterationResult, height: float, hops: int) -> np.ndarray:
    """Closed-loop apex heights from ``height`` under the greedy policy, on the real map.

    The angle at an off-grid height is the linear interpolation of the greedy angles.
    Returns the heights visited (length ``hops + 1``, shorter if the runner falls).
    """
    t = result.table
    heights = [float(height)]
    for _ in range(hops):
        y = heights[-1]
        alpha = float(np.interp(y, t.heights, result.alpha))
        step = apex_map((y, float(t.params.apex_speed(y, t.energy))), alpha, t.params)
        if step.fell:
            break
        heights.append(step.height)
    return np.array(heights)
