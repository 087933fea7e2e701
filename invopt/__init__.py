"""invopt: what is this legged-robot controller optimising, and how well?

The analysis core: the Log schema and its I/O, importers, reduced models,
reward structures, forward and inverse solvers and the scorecard. It imports no
MuJoCo; heavy modules load only when used.
"""

__version__ = "0.1.0"
__all__ = ["__version__"]
