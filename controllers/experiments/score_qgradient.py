"""Step 5 of ``invopt score``: the Q-gradient controller of the fitted SRB Q function.

The same scenario (same initial state, seed, terrain and command) runs with the
Q-gradient controller (:mod:`controllers.qgradient`) in place of the original, then with
the command scaled by each of ``settings.qgradient_factors`` (both controllers); the
discounted returns of both runs under the recovered reward give the optimality gap in
simulation.
"""

from __future__ import annotations

import dataclasses
from typing import Any

__all__ = ["qg_skip", "qgradient"]


def qg_skip(run: Any, est: Any, settings: Any) -> str | None:
    """Why the Q-gradient controller is not run (``None``: it is)."""
    if est is None:
        return "no reward was fitted"
    if est.model_.name != "srb":
        return ("the Q-gradient controller is defined on the single-rigid-body model "
                "(ground-reaction forces); not run for a joint-space fit")
    if not settings.qgradient:
        return "the Q-gradient run was switched off for this run"
    if run.controller is None or run.config is None:
        return f"log only: {run.resim_reason}"
    return None


def qgradient(run: Any, est: Any, settings: Any) -> dict[str, Any]:
    """Closed-loop Q-gradient runs: the same scenario (and both returns), then the
    command scaled by each of ``settings.qgradient_factors`` (both controllers)."""
    from controllers.qgradient import QFunction

    qf = QFunction.from_estimator(est)
    main = _qg_run(run, est, qf, run.config, settings.evaluation.settle, run.log)
    main["extra"] = []
    cmd = getattr(run.config, "command", None)
    if cmd is None or cmd.schedule or not any((cmd.vx, cmd.vy, cmd.yaw_rate)):
        return main
    for k in settings.qgradient_factors:
        scaled = dataclasses.replace(cmd, vx=k * cmd.vx, vy=k * cmd.vy, yaw_rate=k * cmd.yaw_rate)
        config = dataclasses.replace(run.config, command=scaled)
        extra = _qg_run(run, est, qf, config, settings.evaluation.settle, None)
        main["extra"].append({"factor": k, "command": [scaled.vx, scaled.vy, scaled.yaw_rate],
                              **{n: v for n, v in extra.items() if n != "log"}})
    return main


def _qg_run(run: Any, est: Any, qf: Any, config: Any, settle: float,
            original: Any) -> dict[str, Any]:
    """One Q-gradient run of ``config``'s scenario beside the original controller's run
    (``original``: its log, else it is simulated too)."""
    from controllers.experiments import score_analysis as sa
    from controllers.experiments.evaluation import trial_metrics
    from controllers.experiments.registry import get_entry
    from controllers.qgradient import QGradientController
    from controllers.sim.runner import Simulator

    result = Simulator(run.robot, run.sim, run.terrain).run(
        QGradientController(run.robot, config, qf))
    if original is None:
        original = Simulator(run.robot, run.sim, run.terrain).run(
            get_entry(run.controller).make(run.robot, config)).log
    qlog = result.log
    m_q = trial_metrics(qlog, run.robot, config, run.terrain, settle)
    m_o = trial_metrics(original, run.robot, config, run.terrain, settle)
    t_end = float(min(qlog.t[-1], original.t[-1]))
    return {"log": qlog, "fell": result.fell, "fall": qlog.meta.fall,
            "original_fell": original.meta.fall is not None,
            "vel_err": m_q[0], "vel_err_original": m_o[0], "height_err": m_q[2],
            "height_err_original": m_o[2],
            "J_optimal": sa.recovered_return(est, sa.samples(est, qlog), t_end),
            "J_controller": sa.recovered_return(est, sa.samples(est, original), t_end),
            "t_end": t_end, "duration": float(qlog.t[-1] - qlog.t[0] + 1 / qlog.meta.control_hz)}
