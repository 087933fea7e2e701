"""Test and benchmark support: known-answer data and oracles, not used by the toolkit itself.

* :mod:`invopt.testing.synthetic` -- linear systems with known LQR weights, their
  closed-loop data, and Go2 single-rigid-body logs from a known reward;
* :mod:`invopt.testing.trot` -- a synthetic Go2 trot with joint angles (inverse kinematics),
  the source of the importers' sample files;
* :mod:`invopt.testing.reference_mpc` -- a direct cvxpy + Clarabel formulation of the convex
  MPC, the oracle of the condensed QP.

Nothing in :mod:`invopt`, :mod:`controllers` or :mod:`reports` imports this package (a test
checks it); the tests, ``bench/`` and ``datasets/make_samples.py`` do.
"""

__all__: list[str] = []
