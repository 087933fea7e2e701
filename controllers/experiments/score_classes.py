"""Step 4 of ``invopt score``: every candidate class fitted, tested and reproduced.

For a simulated locomotion controller (``mpc``, ``leg-utility``) the identification
protocol (:mod:`controllers.mpc.protocol`: command steps in vy and yaw rate, pushes along
the six base directions) is simulated with the same sim config and seed, and the MPC and
SRB-LQR classes are fitted on the pooled logs (standard scenario, then protocol). The MPC
class is the exact inverse KKT when the logs carry the plans (and ``plans`` is on), else
the closed-loop :class:`~invopt.inverse.mpc.InverseMPC` on the stack's replayed inputs.

Closed-loop reproduction (same scenario, seed and terrain as the scored run): the MPC
class runs the controller with the fitted weights (and horizon and step, when fitted);
the SRB LQR is the Q-gradient run of :mod:`controllers.experiments.scoring`. Ranking and sentences:
:mod:`invopt.inverse.select`.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

__all__ = ["LOCOMOTION", "PROTOCOL", "UNMODELLED", "ClassResults", "configured_weights",
           "finish_classes", "fit_classes", "fit_mpc_class", "hide_plans", "identified_parts",
           "lqr_parts", "mpc_reproduction", "pooled_log", "protocol_log", "report_fields",
           "reproduce_classes"]

LOCOMOTION = ("mpc", "leg-utility")
#: The protocol's settings: steady seconds, hold of each command step, steps vy, yaw rate;
#: and the pushes' force, N. Leg-utility stepping falls on the vy 0.3 m/s step (measured:
#: tilt above 1 rad at 1.9 s), so it gets half the steps and 20 N pushes.
PROTOCOL = {"mpc": ({"steady": 1.0, "hold": 0.75, "vy": 0.3, "yaw_rate": 0.6}, 40.0),
            "leg-utility": ({"steady": 1.0, "hold": 0.75, "vy": 0.15, "yaw_rate": 0.3}, 20.0)}


@dataclasses.dataclass
class ClassResults:
    """What step 4 gives the report: the candidates (unranked), the pooled logs and what
    each part of the protocol identified."""

    candidates: list = dataclasses.field(default_factory=list)
    logs: list = dataclasses.field(default_factory=list)
    protocol: str = ""
    parts: list = dataclasses.field(default_factory=list)
    errors: list = dataclasses.field(default_factory=list)
    mpc_estimator: Any = None
    ranked: list = dataclasses.field(default_factory=list)
    lqr_parts: list = dataclasses.field(default_factory=list)
    oracle: dict | None = None


def hide_plans(log: Any) -> Any:
    """The log without its MPC plan columns (``ctrl.mpc.*``): what a robot's log has."""
    from invopt.log import Log

    keep = [c for c in log.frame.columns if not c.startswith("ctrl.mpc.")]
    return Log(log.frame[keep].copy(), log.meta)


def protocol_log(run: Any) -> tuple[Any, str]:
    """Simulate the identification protocol of a locomotion controller (same sim config,
    seed and terrain as the run); the log and the protocol in words."""
    from controllers.experiments.registry import get_entry
    from controllers.mpc.protocol import describe_protocol, protocol_pushes, with_protocol
    from controllers.sim.runner import Simulator

    vx = float(run.config.command.vx)
    steps, force = PROTOCOL[run.controller]
    config, duration = with_protocol(run.config, vx=vx, **steps)
    pushes = protocol_pushes(force=force)
    sim = dataclasses.replace(run.sim, duration=duration, pushes=pushes)
    log = Simulator(run.robot, sim, run.terrain).run(get_entry(run.controller).make(
        run.robot, config)).log
    text = describe_protocol(vx, pushes=pushes, **steps)
    if log.meta.fall is not None:
        text += (f" (the robot fell at {log.meta.fall['t']:.2f} s of it: "
                 f"{log.meta.fall['reason']}; the log up to the fall was pooled)")
    return log, text


def pooled_log(logs: list[Any]) -> Any:
    """The logs one after the other (time shifted to follow on): the statistics of every
    fit add up over them (one spurious lag at each seam among thousands of ticks)."""
    import pandas as pd

    from invopt.log import Log

    frames, t0 = [], 0.0
    for log in logs:
        f = log.frame.copy()
        dt = 1.0 / float(log.meta.control_hz or 500.0)
        f["t"] = f["t"] - f["t"].iloc[0] + t0
        t0 = float(f["t"].iloc[-1]) + dt
        frames.append(f)
    cols = [c for c in frames[0].columns if all(c in f.columns for f in frames)]
    return Log(pd.concat([f[cols] for f in frames], ignore_index=True), logs[0].meta)


def fit_mpc_class(logs: list[Any], plans: bool) -> tuple[Any, Any, str]:
    """The MPC class on the pooled ``logs``: ``(candidate, estimator, how)``."""
    from invopt.inverse.classes import kkt_candidate, mpc_candidate
    from invopt.inverse.kkt_log import has_plans

    if plans and all(has_plans(lg) for lg in logs):
        pooled = pooled_log(logs)
        cand, est = kkt_candidate(pooled)
        return cand, est, "inverse KKT on the logged plans"
    from controllers.mpc.replay import StackReplay
    from invopt.inverse.mpc import InverseMPC
    from invopt.inverse.mpc_inputs import PooledSource

    bare = [hide_plans(lg) for lg in logs]
    lengths = [len(lg) for lg in bare]

    def replay(_log: Any) -> PooledSource:
        return PooledSource([StackReplay(lg) for lg in bare], lengths)

    est = InverseMPC(replay=replay).fit(max(bare, key=len))
    cand = mpc_candidate(est, sum(lengths))
    return cand, est, "closed-loop inverse MPC (plans hidden)" if plans is False else \
        "closed-loop inverse MPC (the log has no plans)"


def mpc_reproduction(run: Any, cand: Any, settle: float, original: Any) -> dict[str, Any]:
    """Run the controller with the MPC class's fitted weights (and horizon and step when
    they were fitted) on the run's scenario; survival and tracking beside the original's."""
    from controllers.experiments.evaluation import trial_metrics
    from controllers.experiments.registry import get_entry
    from controllers.sim.runner import Simulator

    w = cand.weights
    terms = ("roll", "pitch", "yaw", "x", "y", "z", "wx", "wy", "wz", "vx", "vy", "vz")
    changes: dict[str, Any] = {"state_weights": tuple(float(w[k]) for k in terms),
                               "force_weight": float(w["force"])}
    if "horizon" in cand.extra:
        changes["horizon"] = int(cand.extra["horizon"])
        hz = float(run.config.control_hz)
        changes["iterations_between_mpc"] = max(round(float(cand.extra["dt"]) * hz), 1)
    config = run.config.with_mpc(**changes)
    result = Simulator(run.robot, run.sim, run.terrain).run(
        get_entry(run.controller).make(run.robot, config))
    m_r = trial_metrics(result.log, run.robot, config, run.terrain, settle)
    m_o = trial_metrics(original, run.robot, run.config, run.terrain, settle)
    ratio = m_r[0] / m_o[0] if m_o[0] > 0 else float("nan")
    fate = (f"fell at {result.log.meta.fall['t']:.2f} s" if result.fell else
            f"survived {float(result.log.t[-1] - result.log.t[0]):.1f} s")
    how = (f"the {run.controller} controller re-run with the fitted weights"
           + (f", horizon {changes['horizon']} and step {changes['iterations_between_mpc']} "
              "ticks" if "horizon" in changes else "")
           + f" (same scenario and seed): {fate}; mean velocity error {m_r[0]:.3g} m/s vs the "
           f"original's {m_o[0]:.3g} m/s ({ratio:.3g}x), height error {m_r[2]:.3g} m vs "
           f"{m_o[2]:.3g} m")
    return {"survived": not result.fell, "ratio": float(ratio), "how": how,
            "vel_err": m_r[0], "vel_err_original": m_o[0]}


def identified_parts(logs: list[Any], names: list[str], plans: bool) -> list[dict[str, Any]]:
    """How many MPC weights each part of the protocol identifies alone (inverse KKT on its
    plans; only with plans: the closed-loop fit of each part would cost a fit each)."""
    from invopt.errors import InvoptError
    from invopt.inverse.kkt import InverseKKT
    from invopt.inverse.kkt_log import has_plans

    out = []
    for name, log in zip(names, logs, strict=True):
        if not (plans and has_plans(log)):
            continue
        try:
            s = InverseKKT().fit(log).summary()
        except InvoptError as exc:
            out.append({"part": name, "error": str(exc)})
            continue
        out.append({"part": name, "identified": int(sum(s["identified"].values())),
                    "weights": len(s["identified"]),
                    "not_identified": [k for k, v in s["identified"].items() if not v]})
    return out


def configured_weights(config: Any) -> dict[str, float] | None:
    """The MPC's configured weights normalised as the MPC class reports them (state weights
    sum to 1, force weight on the same scale); ``None`` for a controller without them."""
    mpc = getattr(config, "mpc", None)  # a LocomotionConfig's MPC section
    sw = getattr(mpc, "state_weights", None)
    if sw is None:
        return None
    sw = np.asarray(sw, float)
    total = float(sw.sum())
    terms = ("roll", "pitch", "yaw", "x", "y", "z", "wx", "wy", "wz", "vx", "vy", "vz")
    out = {k: float(v / total) for k, v in zip(terms, sw, strict=True)}
    out["force"] = float(mpc.force_weight) / total
    return out


#: What no class of the toolkit models, per controller (the "not explained" verdict).
UNMODELLED = {
    "leg-utility": "its event-based lift-off and touchdown (leg-utility stepping decides "
                   "when a leg swings from the state, not from a fixed schedule)",
    "position": "a stand whose feet stay planted: the joints move only with the body",
    "impedance": "a stand whose feet stay planted: the joints move only with the body",
}


def fit_classes(run: Any, classes: ClassResults, plans: bool, progress: Any) -> dict | None:
    """Fit the MPC class on the pooled logs (when the controller is an MPC); the inverse
    KKT summary for the scorecard's entry (``None`` when the class is not the KKT)."""
    import time

    from invopt.errors import InvoptError
    from invopt.inverse.kkt_log import has_plans

    src = run.source
    if src is None:
        logs = classes.logs
    elif plans and src.solves is not None:
        logs = [src.solves]  # the solves kept, with every column
    elif src.stride == 1:
        logs = [run.log]
    else:
        classes.errors.append(
            f"MPC class not fitted: the closed-loop inverse MPC needs every tick, and the "
            f"report keeps every {src.stride}th of this log's {src.n_rows} rows")
        return None
    with_plans = all(has_plans(lg) for lg in logs)
    if not (with_plans or run.log.meta.controller in LOCOMOTION):
        return None
    what = ("inverse KKT on the logged plans" if with_plans and plans else
            "closed-loop inverse MPC (first-step output error, no plans)")
    progress(4, f"fitting the MPC class: {what} ...")
    start = time.perf_counter()
    try:
        cand, est, _how = fit_mpc_class(logs, plans)
    except InvoptError as exc:
        classes.errors.append(f"MPC class ({what}): {type(exc).__name__}: {exc}")
        return None
    finally:
        run.timings["fit_mpc_class"] = time.perf_counter() - start
    classes.candidates.append(cand)
    classes.mpc_estimator = est
    if len(logs) > 1:
        classes.parts = identified_parts(logs, ["standard scenario", "protocol"], plans)
        classes.parts.append({"part": "pooled", "identified": cand.n_identified,
                              "weights": len(cand.identified), "not_identified": [
                                  k for k, v in cand.identified.items() if not v]})
    return est.summary() if cand.key == "mpc-kkt" else None


def reproduce_classes(run: Any, classes: ClassResults, settle: float, progress: Any) -> None:
    """Run the MPC class's closed-loop reproduction (each candidate gets its closed loop)."""
    from invopt.errors import InvoptError

    cands = []
    for cand in classes.candidates:
        if run.controller is None:
            cands.append(cand.with_closed_loop(None, f"log only: {run.resim_reason}"))
            continue
        progress(5, "re-running the controller with the MPC class's fitted weights ...")
        try:
            cands.append(cand.with_closed_loop(mpc_reproduction(run, cand, settle, run.log)))
        except InvoptError as exc:
            cands.append(cand.with_closed_loop(None, f"the fitted MPC could not run: {exc}"))
    classes.candidates = cands


def finish_classes(run: Any, classes: ClassResults, est: Any, qg: dict, settle: float,
                   progress: Any) -> None:
    """Add the LQR class (its closed loop: the Q-gradient runs ``qg``) to the reproduced
    MPC classes (:func:`reproduce_classes`), rank."""
    from invopt.inverse.classes import lqr_candidate
    from invopt.inverse.select import rank

    cands = list(classes.candidates)
    if est is not None:
        lqr = lqr_candidate(est)
        from controllers.experiments.stand_oracle import STANDS, gain_oracle

        if run.controller in STANDS:
            progress(5, "comparing the fitted gain with the stand's configured gain ...")
            classes.oracle = gain_oracle(est, run.robot, run.controller, run.config)
            qg = {"reason": "the joint-space class is compared with the stand's configured "
                            "gain instead: no closed-loop controller is built from a gain "
                            "identified on the excited directions only"}
        if "reason" in qg:
            lqr = lqr.with_closed_loop(None, qg["reason"])
        else:
            ratio = qg["vel_err"] / qg["vel_err_original"] if qg["vel_err_original"] > 0 \
                else float("nan")
            lqr = lqr.with_closed_loop({
                "survived": not qg["fell"], "ratio": float(ratio),
                "how": (f"the Q-gradient controller of the fitted Q function (same scenario "
                        f"and seed): {'fell' if qg['fell'] else 'survived'}; mean velocity "
                        f"error {qg['vel_err']:.3g} m/s vs the original's "
                        f"{qg['vel_err_original']:.3g} m/s ({ratio:.3g}x)")})
        cands.append(lqr)
    classes.candidates = cands
    classes.ranked = rank(cands) if cands else []


def _parts_text(parts: list[dict[str, Any]]) -> str:
    return ", ".join(f"{p['part']} {p['identified']} of {p['weights']}" if "identified" in p
                     else f"{p['part']} fit failed ({p['error']})" for p in parts)


def _parts_sentence(classes: ClassResults) -> str:
    if not classes.protocol:
        return ""
    out = (f"Excitation: the classes were fitted on the standard scenario and an "
           f"{classes.protocol}, pooled")
    mpc = [c for c in classes.candidates if c.key.startswith("mpc")]
    if classes.parts:
        label = "inverse KKT" if mpc and mpc[0].key == "mpc-kkt" else "closed-loop inverse MPC"
        out += f"; MPC weights identified ({label}): {_parts_text(classes.parts)}"
    if classes.lqr_parts:
        out += f"; SRB LQR weights identified: {_parts_text(classes.lqr_parts)}"
    return out + "."


def _configured_rows(run: Any, classes: ClassResults) -> tuple[list, str]:
    from reports.data import ConfiguredRow

    conf = configured_weights(run.config) if run.config is not None else None
    mpc = [c for c in classes.ranked if c.key in ("mpc-kkt", "mpc-output")]
    if conf is None or not mpc:
        return [], ""
    c = mpc[0]
    rows = []
    for k, v in conf.items():
        lo, hi = c.intervals.get(k, (None, None))
        rows.append(ConfiguredRow(k, v, float(c.weights[k]), lo, hi, bool(c.identified[k])))
    lead = "the leading class" if c is classes.ranked[0] else "the MPC class"
    note = (f"the controller's configured state_weights and force_weight divided by the sum "
            f"of its state weights ({sum(run.config.mpc.state_weights):.4g}), beside {lead}'s "
            f"recovered weights ({c.name}; {c.normalisation}) and their 95 % intervals")
    return rows, note


def report_fields(run: Any, classes: ClassResults) -> dict[str, Any]:
    """Verdict head, classes table, configured-vs-recovered rows and the JSON part."""
    from invopt.inverse.select import class_rows, disagreements, headline
    from reports.data import ClassRow

    ranked = classes.ranked
    errors = tuple(e.rstrip(".") + "." for e in classes.errors)
    if not ranked:
        return {"head": errors, "classes": (), "configured": (), "note": "",
                "json": {"ranked": [], "errors": classes.errors}}
    controller = run.log.meta.controller
    what = "MPC" if ranked[0].key.startswith("mpc") else "controller"
    head = [headline(ranked, what, UNMODELLED.get(controller, ""))]
    head += disagreements(ranked)
    head += errors
    parts = _parts_sentence(classes)
    if parts:
        head.append(parts)
    if classes.oracle is not None:
        from controllers.experiments.stand_oracle import oracle_sentence

        head.append(oracle_sentence(classes.oracle, controller))
        head.append("The joint-space class was fitted on the log after the timed stand-up "
                    f"(t >= {run.config.stand_up_time + 0.5:g} s): the stand-up follows a "
                    "moving target, not a feedback of the state.")
    rows = class_rows(ranked)
    table = tuple(ClassRow(r["class"], r["r2_heldout"] if np.isfinite(r["r2_heldout"]) else
                           None, r["closed_loop"],
                           f"{r['weights_identified']} of {r['weights']}",
                           ", ".join(r["top_weights"]), r["supported"]) for r in rows)
    configured, note = _configured_rows(run, classes)
    est = classes.mpc_estimator
    json_part = {"ranked": rows, "leading": ranked[0].key, "protocol": classes.protocol,
                 "parts": classes.parts, "lqr_parts": classes.lqr_parts,
                 "errors": classes.errors, "gain_oracle": classes.oracle,
                 "mpc_class": None if est is None or (ranked and not any(
                     c.key == "mpc-output" for c in ranked)) else est.summary()}
    return {"head": tuple(head), "classes": table, "configured": tuple(configured),
            "note": note, "json": json_part}


def lqr_parts(pooled: Any, standard: Any, error: str = "") -> list[dict[str, Any]]:
    """Weights the LQR class identifies from the standard scenario alone (``None``: its fit
    failed, ``error`` says why) and pooled."""
    def part(name: str, est: Any) -> dict[str, Any]:
        ident = est.identified_
        return {"part": name, "identified": int(sum(ident.values())), "weights": len(ident),
                "not_identified": [k for k, v in ident.items() if not v]}

    first = (part("standard scenario", standard) if standard is not None else
             {"part": "standard scenario", "error": error})
    return [first, part("pooled", pooled)]
