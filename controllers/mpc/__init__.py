"""Convex MPC internals: the single-rigid-body model, the condensed QP and its solvers."""

__all__: list[str] = []
