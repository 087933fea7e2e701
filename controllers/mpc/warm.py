"""Compile the convex MPC's QP kernel into the on-disk cache: ``python -m controllers.mpc.warm``.

The background process of :func:`controllers.convex_mpc.prefetch_kernels`: it builds a
:class:`~controllers.convex_mpc.ConvexMPC` of the default config, whose throw-away solve
calls the kernel with the argument types of the closed loop (the types, not the values,
select the compiled version), and exits; the process that started it then loads the
kernel from the cache.
"""

from __future__ import annotations

import numpy as np


def main() -> None:
    """Compile (or load) the kernel with the closed loop's argument types."""
    from controllers.convex_mpc import ConvexMPC, MPCConfig

    ConvexMPC(MPCConfig(), 15.0, np.diag([0.1, 0.25, 0.3]), 0.026)


if __name__ == "__main__":
    main()
