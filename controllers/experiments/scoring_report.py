"""The scorecard, ReportData and files of ``invopt score`` (step 6 of
:mod:`controllers.experiments.scoring`).

``scorecard.json`` holds :meth:`reports.data.ReportData.summary` (verdict, weights with
intervals, tau, r2, scorecard) plus ``model_key`` (``srb`` or ``joint``),
``resimulated`` (whether closed-loop entries come from re-running the log's controller),
``qgradient`` (the Q-gradient run's survival, velocity errors and returns),
``analytic_gap``, ``files``, ``timings_s`` and ``excitation`` (a joint-space fit on the
excited subspace: its rank, the unexcited states, their description and the r2 there;
``null`` otherwise).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from invopt import score
from invopt.score_record import ScoreEntry
from reports.load import MODEL_NAMES, report_from_file

__reexported__ = (report_from_file,)  # importers of this module read it here

__all__ = ["report_from_file", "unexcited_sentence", "write_json", "write_reports"]



def write_json(path: Path, content: dict[str, Any]) -> Path:
    """Write ``content`` as JSON atomically (non-finite numbers as the strings ``"inf"``,
    ``"-inf"``, ``"nan"``: :mod:`invopt.io`)."""
    from invopt.io import atomic_write, dumps

    text = dumps(_clean(content), indent=2)
    return atomic_write(path, lambda tmp: Path(tmp).write_text(text + "\n"))


def _clean(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, Path):
        return str(obj)
    return obj


def _reward_class(est: Any) -> str:
    kind = est.structure_.kind
    tau = "tau fitted" if est.tau == "auto" else f"tau fixed at {est.tau:g} s"
    return f"{kind} H_X and H_F, no state-force cross term; {tau}"


def _closed_loop_entries(ev: dict[str, Any]) -> list[ScoreEntry]:
    if "reason" in ev:
        if ev.get("log_only"):
            return [score.not_measured(c, ev["reason"]) for c in ("stability", "adaptability")]
        return [ScoreEntry(c, None, "", ev["reason"]) for c in ("stability", "adaptability")]
    stab, adapt = ev["stability"], ev["adaptability"]
    velocity = stab.tracking == "velocity"
    key, unit = ("vel_err_mean", "m/s") if velocity else ("height_err_mean", "m")
    entries = [score.stability_entry(stab.overall.survival_rate, getattr(stab.overall, key),
                                     stab.tracking, unit, stab.overall.n, stab.how)]
    rows = {name: score.TerrainRow(getattr(r, key), adapt.relative[name][key], r.survived,
                                   r.feature, r.feature_note, r.fall_time)
            for name, r in adapt.by_terrain.items()}
    entries.append(score.adaptability_entry(rows, stab.tracking, adapt.how))
    return entries


def _qgradient_entry(qg: dict[str, Any], label: str = "", command: str = "") -> ScoreEntry:
    name = "Q-gradient controller" + (f", {label}" if label else "")
    if "reason" in qg:
        return ScoreEntry(name, None, "", qg["reason"])
    ratio = qg["vel_err"] / qg["vel_err_original"] if qg["vel_err_original"] > 0 else math.nan
    fell = (f"fell at {qg['fall']['t']:.2f} s ({qg['fall']['reason']})" if qg["fell"]
            else f"survived {qg['duration']:.1f} s")
    finite = math.isfinite(ratio) and not qg["fell"]  # a fall is the headline, not a ratio
    value = round(ratio, 4) if finite else "fell" if qg["fell"] else None
    passed = bool(ratio <= 1.5) if finite else False if qg["fell"] else None
    return ScoreEntry(
        name, value, "x velocity error" if finite else "",
        f"the controller the fitted Q function defines (friction-cone QP per tick, same gait, "
        f"footsteps, swing, scenario and seed{command}) {fell}; mean velocity error "
        f"{qg['vel_err']:.3g} m/s vs the original's {qg['vel_err_original']:.3g} m/s"
        f"{' (the original fell)' if qg.get('original_fell') else ''}, height error "
        f"{qg['height_err']:.3g} m vs {qg['height_err_original']:.3g} m (from t = settle); "
        "pass: no fall and at most 1.5x the original's velocity error",
        passed=passed)


def _qgradient_entries(qg: dict[str, Any]) -> list[ScoreEntry]:
    out = [_qgradient_entry(qg)]
    for extra in qg.get("extra", []):
        vx, vy, w = extra["command"]
        out.append(_qgradient_entry(extra, f"{extra['factor']:g}x command",
                                    f"; command vx {vx:g} m/s, vy {vy:g} m/s, yaw rate "
                                    f"{w:g} rad/s"))
    return out


def _optimality(est: Any, run: Any, qg: dict[str, Any], s: Any) -> tuple[list, dict]:
    from controllers.experiments import score_analysis as sa
    from invopt.errors import InvoptError

    if "reason" in qg:
        sim, sim_how = None, f"not measured in simulation: {qg['reason']}"
    else:
        sim = {"J_controller": qg["J_controller"], "J_optimal": qg["J_optimal"]}
        sim_how = (f"discounted returns (tau = {est.tau_:.3g} s) of the two runs from the "
                   f"same initial state and seed over the first {qg['t_end']:.2f} s under "
                   "r = -(x-x_d)^T H_X (x-x_d) - F^T H_F F")
    H_X, H_F = sa.reward_matrices(est)
    # a subspace fit: the log gives the gain on the excited directions only; the rest is
    # the fitted gain's (InverseLQR.K_regressed_)
    K = getattr(est, "K_regressed_", None)
    K = sa.regressed_gain(est, run.log) if K is None else K
    Sigma = s.e.T @ s.e / len(s.e)
    try:
        gap = score.analytic_gap(est.model_.A, est.model_.B, H_X, H_F, K, est.tau_, Sigma)
    except (InvoptError, np.linalg.LinAlgError, ValueError) as exc:
        why = f"not measured: the CARE of the recovered weights has no solution ({exc})"
        return score.optimality_entries(sim, sim_how, None, why), {"reason": why}
    how = ("P_K from the discounted Lyapunov equation of the gain regressed from the log, P* "
           "from the discounted CARE of the recovered weights, both on the linearised "
           f"{MODEL_NAMES[est.model_.name]} model; S = second moment of the logged state "
           "errors")
    dt = 1.0 / run.log.meta.control_hz if run.log.meta.control_hz else None
    return score.optimality_entries(sim, sim_how, gap, how, est.tau_, dt), gap


def _command(run: Any) -> np.ndarray | None:
    """The velocity command of a log that does not carry it: the config's command through
    its rate limiter, zeros for a controller without one (a stand holds still); ``None``
    for a log whose controller is not known."""
    from reports.series import command_of

    log = run.log
    if command_of(log) is not None or run.config is None:
        return None
    command = getattr(run.config, "command", None)
    if command is None:
        return np.zeros((len(log), 3))
    from controllers.commands import CommandFilter

    filt = CommandFilter(command, 1.0 / log.meta.control_hz)
    return np.array([filt(tk)[:3] for tk in log.t])


def _tracking(run: Any) -> list:
    from controllers.experiments.evaluation import reference_height
    from reports.series import tracking_traces

    height = reference_height(run.robot, run.config) if run.robot is not None else None
    return list(tracking_traces(run.log, height, _command(run)))


def force_zoom(log: Any) -> tuple[tuple[float, float] | None, str]:
    """The zoom of the force panels and what it shows: two gait cycles of ``log``
    (:func:`reports.series.gait_window`), else (a stand, whose feet never lift) its first
    second, where the transient is; ``None`` for a log of at most 2 s."""
    from reports.series import gait_window

    window = gait_window(log.t, log.field("contact")) if log.has("contact") else None
    if window is not None:
        return window, "two gait cycles"
    t0, t1 = float(log.t[0]), float(log.t[-1])
    if t1 - t0 <= 2.0:
        return None, ""
    return (t0, t0 + 1.0), "the first second, where the transient is: no gait cycle to zoom on"


def _traces(est: Any, run: Any, s: Any, F_hat: np.ndarray, qg: dict[str, Any]):
    from reports.data import Trace
    from reports.series import force_traces

    log = run.log
    if est.model_.name == "srb":
        forces = force_traces(log.t, s.F.reshape(-1, 4, 3), F_hat, list(log.meta.feet),
                              axes=("x", "y", "z"), by="axis")
    else:
        forces = force_traces(log.t, s.F, F_hat, list(log.meta.joint_names))
    tracking = _tracking(run)
    if "log" in qg and qg["log"].meta.control_hz == log.meta.control_hz:
        from reports.series import heading_velocity

        v = np.full(len(log), np.nan)
        vq = heading_velocity(qg["log"])[:, 0]
        n = min(len(v), len(vq))
        v[:n] = vq[:n]
        first = tracking[0]
        tracking[0] = Trace(first.name, first.unit, first.t,
                            (*first.lines, ("Q-gradient measured", v)))
    return forces, tuple(tracking)


def _force_share(est: Any, s: Any) -> float:
    from controllers.experiments import score_analysis as sa

    H_X, H_F = sa.reward_matrices(est)
    cx = float(np.einsum("ni,ij,nj->", s.e, H_X, s.e))
    cf = float(np.einsum("ni,ij,nj->", s.F, H_F, s.F))
    return cf / (cx + cf) if cx + cf > 0 else math.nan


def _fitted(run: Any, est: Any, ev: dict[str, Any], qg: dict[str, Any]) -> dict[str, Any]:
    """ReportData fields (and extras) of a successful fit."""
    from controllers.experiments import score_analysis as sa

    s = sa.samples(est, run.log)
    F_hat = sa.reproduced(est, s)
    rows = score.weight_rows(est.weights_, est.intervals_,
                             (*est.model_.force_names, "fx", "fy", "fz"), est.identified_)
    model = MODEL_NAMES[est.model_.name]
    reward_class = _reward_class(est)
    entries = _closed_loop_entries(ev)
    hz = run.log.meta.control_hz
    span = float(run.log.t[-1] - run.log.t[0])
    entries.insert(1, score.horizon_entry(est.tau_, f"fitted on the {model} model",
                                          1.0 / hz if hz else None, span, est.tau_interval_,
                                          est.tau_identified_))
    entries.append(score.simplicity_entry(est.r2_, rows, est.explained_,
                                          est.family_dimension_))
    entries.append(_efficiency(run.log, getattr(run, "source", None)))
    opt, gap = _optimality(est, run, qg, s)
    entries += [*opt, *_qgradient_entries(qg)]
    forces, tracking = _traces(est, run, s, F_hat, qg)
    verdict = score.verdict(rows, model, reward_class, est.r2_, _force_share(est, s))
    if getattr(est, "subspace_", None) is not None:
        verdict = (*verdict, unexcited_sentence(est.subspace_, run.log))
    fields = dict(
        model=model, reward_class=reward_class, verdict=verdict,
        weights=tuple(rows),
        normalisation=est.normalisation_,
        tau=est.tau_ if est.tau_ is not None and math.isfinite(est.tau_) else None,
        r2=float(min(est.r2_, 1.0)) if math.isfinite(est.r2_) else None,
        scorecard=entries, forces=forces, tracking=tracking)
    fields["force_zoom"], fields["force_zoom_label"] = force_zoom(run.log)
    return {"fields": fields, "gap": gap, "grf": F_hat if est.model_.name == "srb" else None}


def unexcited_sentence(sub: Any, log: Any) -> str:
    """The verdict's sentence on the state directions a joint-space log does not excite
    (:class:`invopt.excitation.ExcitedSubspace`) and why."""
    cols = [f"contact.{f}" for f in log.meta.feet if f"contact.{f}" in log.frame]
    planted = bool(cols) and bool(log.frame[cols].to_numpy(bool).all())
    why = ("with every foot planted throughout the log, the joints of each leg move only "
           "together with the body (and the legs follow one common motion), so "
           if planted else "so ")
    return (f"not identified because not excited: {sub.describe()}; {why}the controller's "
            "feedback along the other directions cannot be separated from this log, and "
            "every weight that acts only there is not identified (open intervals above). The "
            "reward was fitted on the excited subspace only; a log with independent joint "
            "disturbances would identify the rest.")


def _unfitted(run: Any, model_key: str, ev: dict[str, Any], reason: str) -> dict[str, Any]:
    """ReportData fields when the fit failed: closed-loop entries only, and why."""

    model = MODEL_NAMES[model_key]
    why = "not measured: no reward was fitted (the verdict says why)"
    entries = _closed_loop_entries(ev)
    entries.insert(1, ScoreEntry("long-term evaluation", None, "s", why))
    entries += [ScoreEntry("simplicity", None, "R^2", why),
                _efficiency(run.log, getattr(run, "source", None)),
                ScoreEntry("optimality (simulation)", None, "", why),
                ScoreEntry("optimality (linearised model)", None, "", why),
                ScoreEntry("Q-gradient controller", None, "", why)]
    fields = dict(
        model=model, reward_class="diagonal H_X and H_F (fit failed)",
        verdict=(f"Relative to the {model} model: no reward could be fitted to this log.",
                 reason), weights=(), normalisation="none (no fit)", tau=None, r2=None,
        scorecard=entries, forces=(), tracking=tuple(_tracking(run)))
    return {"fields": fields, "gap": {"reason": why}, "grf": None}


def _efficiency(log: Any, source: Any = None) -> ScoreEntry:
    """The efficiency entry from the log's timing columns (``source``: a score --log
    input, whose full-rate columns are used when the report log is decimated)."""
    from invopt.efficiency import efficiency_entry, tick_columns

    cols = tick_columns(log.frame)
    if source is not None:
        names = {"wall": "sim.compute_time", "cpu": "sim.compute_cpu_time", "jit": "sim.jit",
                 "solve": "ctrl.mpc.new_solve"}
        cols = {k: source.timing.get(c) for k, c in names.items()}
    return efficiency_entry(cols["wall"], log.meta.control_hz, cpu_time=cols["cpu"],
                            jit=cols["jit"], solve=cols["solve"],
                            machine=log.meta.extra.get("machine"))


def _kkt_parts(kkt: dict[str, Any]) -> tuple[ScoreEntry, str]:
    """Scorecard entry and verdict sentence of the inverse-KKT fit of an MPC's plans."""
    if "error" in kkt:
        why = f"not measured: the inverse KKT fit failed ({kkt['error']})"
        return ScoreEntry("MPC weights (inverse KKT)", None, "R^2", why), why
    def shown_term(k: str, v: float) -> str:
        lo, hi = kkt["intervals"][k]
        return f"{k} {v:.3g} [{lo:.3g}, {'inf' if hi is None else format(hi, '.3g')}]"

    ranked = sorted(kkt["weights"].items(), key=lambda kv: -kv[1])
    shown = [shown_term(k, v) for k, v in ranked if k != "force" and v > 0][:6]
    n_id = sum(kkt["identified"].values())
    verdict = "explained" if kkt["explained"] else "NOT explained"
    method = (f"{kkt['method']} on {kkt['n_solves']} logged solves ({kkt['source']}): median "
              f"KKT residual {kkt['kkt_residual_median']:.2g}; the plans are {verdict} by a QP "
              f"of the MPC's form; R^2 of re-solved first-step forces; {n_id} of "
              f"{len(kkt['weights'])} weights identified ({kkt['normalisation']}): "
              + ", ".join(shown))
    sentence = (f"From its logged plans (inverse KKT, the exact answer for a QP of the MPC's "
                f"form): {', '.join(shown[:4])}; force weight {kkt['weights']['force']:.3g} "
                f"({kkt['normalisation']}); the plans are {verdict} by that class "
                f"(median KKT residual {kkt['kkt_residual_median']:.2g}).")
    return ScoreEntry("MPC weights (inverse KKT)", kkt["r2"], "R^2", method,
                       bool(kkt["explained"])), sentence


def write_reports(run: Any, est: Any, ev: dict[str, Any], qg: dict[str, Any], out: Path,
                  model_key: str = "srb", fit_error: str = "",
                  kkt: dict[str, Any] | None = None, classes: Any = None):
    """Build the scorecard and ReportData; write report.html, recording.rrd, scorecard.json.

    ``est`` is the fitted ``InverseLQR``, or ``None`` when the fit failed (``fit_error``
    says why; the report then holds the closed-loop entries only). ``kkt`` is the
    inverse-KKT summary of an MPC log with plans (shown beside the Q-function fit);
    ``classes`` the candidate classes (:mod:`controllers.experiments.score_classes`): the leading
    class's answer heads the verdict, the others are the classes table.
    """
    from controllers.experiments.score_result import ScoreResult
    from invopt.parallel import Forked
    from reports.data import ReportData, provenance_from_log
    from reports.html import write_html
    from reports.rerun import write_recording

    log = run.log
    parts = _fitted(run, est, ev, qg) if est is not None else _unfitted(run, model_key, ev,
                                                                        fit_error)
    fields = parts["fields"]
    if kkt is not None:
        entry, sentence = _kkt_parts(kkt)
        fields["scorecard"] = [*fields["scorecard"], entry]
        if classes is None:
            fields["verdict"] = (*fields["verdict"], sentence)
    cls = None
    if classes is not None:
        from controllers.experiments.score_classes import report_fields

        cls = report_fields(run, classes)
        if cls["head"]:
            fields["verdict"] = (*cls["head"], "Details of the discounted LQR class:"
                                 if est is not None else "", *fields["verdict"])
            fields["verdict"] = tuple(v for v in fields["verdict"] if v)
        fields.update(classes=cls["classes"], configured=cls["configured"],
                      configured_note=cls["note"])
    data = ReportData(title=f"What does {log.meta.controller} optimise?",
                      controller=log.meta.controller, provenance=provenance_from_log(log),
                      **fields)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"html": out / "report.html", "recording": out / "recording.rrd",
             "scorecard": out / "scorecard.json"}
    # the recording (Rerun's import, the robot's meshes' poses) in a forked child on a
    # spare core while this process renders the page's figures
    recording = Forked(write_recording, paths["recording"], data, log,
                       reproduced_grf=parts["grf"])
    try:
        write_html(paths["html"], data)
    except BaseException:
        recording.cancel()  # not needed: the score fails
        raise
    recording.result()
    resim = "" if run.controller is None else (
        f"closed-loop entries re-simulate {run.controller!r} with the log's config")
    summary = data.summary()
    summary.update(model_key=model_key, resimulated=bool(resim),
                   resimulation=resim or run.resim_reason, fit_error=fit_error or None,
                   analytic_gap=parts["gap"], files={k: p.name for k, p in paths.items()},
                   qgradient={k: v for k, v in qg.items() if k != "log"},
                   inverse_kkt=kkt, excitation=_excitation(est),
                   classes=None if cls is None else cls["json"])
    write_json(paths["scorecard"], summary)
    return ScoreResult(data, summary, paths, log, est)


def _excitation(est: Any) -> dict[str, Any] | None:
    """scorecard.json ``excitation``: rank, unexcited states and the r2 on the excited
    subspace of a subspace fit; ``None`` otherwise."""
    sub = getattr(est, "subspace_", None) if est is not None else None
    if sub is None:
        return None
    return {"rank": sub.rank, "n": len(sub.names), "rtol": sub.rtol,
            "constant": list(sub.constant), "unexcited": list(est.unexcited_),
            "description": sub.describe(), "r2_excited": est.r2_excited_}

