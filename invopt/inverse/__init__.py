"""Inverse optimal control: the reward a controller optimises, from its log.

* :class:`InverseLQR` (:mod:`invopt.inverse.estimator`): weights, tau and the
  quadratic Q function of an LQ-optimal policy, with identifiability intervals.
* :func:`fit_log`, :func:`fit_report`, :func:`write_fit`: FIT.json.
* :mod:`invopt.inverse.kkt`: inverse KKT of a logged MPC (its own module).
"""

from invopt.inverse.estimator import InverseLQR
from invopt.inverse.report import fit_log, fit_report, write_fit

__all__ = ["InverseLQR", "fit_log", "fit_report", "write_fit"]
