"""Forward solvers beyond the LQ oracles of :mod:`invopt.lqr`.

* :class:`HJBPolicyIteration` (:mod:`invopt.forward.hjb`): policy iteration on the
  discounted HJB PDE by collocation with a polynomial value function.
* :func:`apex_map`, :func:`transition_table`, :func:`value_iteration`,
  :func:`evaluate_policy`, :func:`rollout`
  (:mod:`invopt.forward.slip`, :mod:`invopt.forward.slip_vi`): value iteration on the
  apex return map of a planar spring-loaded inverted pendulum runner.

Only numpy is imported here; scipy loads inside the functions that need it.
"""

from invopt.forward.hjb import ControlAffineSystem, HJBPolicyIteration, PolynomialFeatures
from invopt.forward.slip import ApexStep, SLIPParams, apex_map, apex_map_batch, fixed_point_angle
from invopt.forward.slip_vi import (
    TransitionTable,
    ValueIterationResult,
    evaluate_policy,
    rollout,
    transition_table,
    value_iteration,
)

__all__ = [
    "ApexStep",
    "ControlAffineSystem",
    "HJBPolicyIteration",
    "PolynomialFeatures",
    "SLIPParams",
    "TransitionTable",
    "ValueIterationResult",
    "apex_map",
    "apex_map_batch",
    "evaluate_policy",
    "fixed_point_angle",
    "rollout",
    "transition_table",
    "value_iteration",
]
