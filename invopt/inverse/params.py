"""The scikit-learn estimator protocol the inverse estimators share.

Constructor arguments are the parameters (:meth:`Estimator.get_params`,
:meth:`Estimator.set_params`); what a fit learns ends in ``_`` and every fit starts by
removing what the previous one learned (:meth:`Estimator._reset`).
"""

from __future__ import annotations

from typing import Any, ClassVar

from invopt.errors import UnknownNameError

__all__ = ["Estimator"]


class Estimator:
    """Base of :class:`~invopt.inverse.InverseLQR`, :class:`~invopt.inverse.kkt.InverseKKT`
    and :class:`~invopt.inverse.mpc.InverseMPC`: ``_PARAMS`` names the constructor's
    arguments."""

    _PARAMS: ClassVar[tuple[str, ...]] = ()

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """The constructor's parameters."""
        return {k: getattr(self, k) for k in self._PARAMS}

    def set_params(self, **params: Any):
        """Set constructor parameters; return ``self``.

        Raises
        ------
        UnknownNameError
            On a name that is not a parameter (listing the parameters).
        """
        for k in params:
            if k not in self._PARAMS:
                raise UnknownNameError(f"{type(self).__name__} parameter", k, self._PARAMS)
        for k, v in params.items():
            setattr(self, k, v)
        return self

    def _reset(self) -> None:
        """Remove every fitted attribute (public names ending in ``_``)."""
        for name in [k for k in vars(self) if k.endswith("_") and not k.startswith("_")]:
            delattr(self, name)
