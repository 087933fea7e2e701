"""The MuJoCo simulation harness: closed-loop runs logged tick by tick.

>>> from controllers.sim import SimConfig, run                     # doctest: +SKIP
>>> result = run(controller, load_robot("go2"), SimConfig(duration=10))  # doctest: +SKIP
"""

from __future__ import annotations

from controllers.sim.config import Push, SensorNoise, SimConfig
from controllers.sim.runner import SimResult, Simulator, run

__all__ = ["Push", "SensorNoise", "SimConfig", "SimResult", "Simulator", "run"]
