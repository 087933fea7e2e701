"""The scorecard and the plain-words verdict (theory.md sec. 7).

One :class:`~invopt.score_record.ScoreEntry` per criterion, each with its number and how it
was measured:

================  ==========================================================
stability         survival rate and tracking error over seeded pushes and
                  sensor noise (measured in closed loop by the caller)
long-term         the fitted discount time constant :math:`\\tau`
adaptability      tracking on terrains crossed, absolute and relative to flat
simplicity        :math:`R^2` of the reproduced forces and how many weights
                  the data identify
efficiency        compute time per control tick against the control period
                  (thread CPU time, compilation excluded: :mod:`invopt.efficiency`)
optimality        the gap between the controller's discounted return and
                  the optimal controller's under the recovered reward, in
                  simulation and analytically on the linearised model
================  ==========================================================

The optimality figures are computed by :mod:`invopt.score_optimality` (discounted returns,
the analytic gap on the linearised model), the weights table and the plain-words verdict
by :mod:`invopt.score_weights`; both are re-exported here, with the records of
:mod:`invopt.score_record`.

Nothing here simulates: closed-loop figures are inputs (``controllers.experiments.scoring`` runs
them), so this module imports neither MuJoCo nor the controllers.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence

from invopt.score_optimality import analytic_gap, discounted_return
from invopt.score_record import ScoreEntry, Weight
from invopt.score_weights import (
    TERM_UNITS,
    TERM_WORDS,
    identified,
    verdict,
    weight_rows,
    weight_unit,
)

__all__ = [
    "ADAPTABILITY_BOUND",
    "NOT_MEASURED_LOG_ONLY",
    "TERM_UNITS",
    "TERM_WORDS",
    "ScoreEntry",
    "TerrainRow",
    "Weight",
    "adaptability_entry",
    "analytic_gap",
    "discounted_return",
    "horizon_entry",
    "identified",
    "not_measured",
    "optimality_entries",
    "simplicity_entry",
    "stability_entry",
    "verdict",
    "weight_rows",
    "weight_unit",
]

NOT_MEASURED_LOG_ONLY = "not measured: log only"


def not_measured(criterion: str, reason: str) -> ScoreEntry:
    """An entry not measured because only a log is available: ``"not measured: log only:
    <reason>"``."""
    return ScoreEntry(criterion, None, "", f"{NOT_MEASURED_LOG_ONLY}: {reason}")


def stability_entry(survival_rate: float, tracking_error: float, tracking: str,
                    unit: str, n: int, how: str) -> ScoreEntry:
    """Stability: survival rate (the value) and mean tracking error over ``n`` trials."""
    return ScoreEntry("stability", round(float(survival_rate), 4), "survival",
                 f"survived {survival_rate:.0%} of {n} trials, mean {tracking} error "
                 f"{tracking_error:.3g} {unit}; {how}", passed=bool(survival_rate >= 1.0))


def horizon_entry(tau: float | None, how: str, dt: float | None = None,
                  span: float | None = None, interval: Sequence[float] | None = None,
                  tau_identified: bool | None = None) -> ScoreEntry:
    """Long-term evaluation: the fitted discount time constant tau, s (``inf``: no
    discount), with its confidence interval; ``dt`` is the control period (a tau below
    it only sees the next tick), ``span`` the log's duration."""
    crit = "long-term evaluation (discount time constant tau)"
    iv = ""
    if interval is not None:
        lo, hi = (float(v) for v in interval)
        iv = f"95 % interval [{lo:.3g}, {'inf' if math.isinf(hi) else f'{hi:.3g}'}] s; "
    if tau is None:
        return ScoreEntry(crit, None, "s", f"not measured: tau was not estimated; {how}")
    if tau_identified is False:
        return ScoreEntry(crit, None if math.isinf(tau) else float(tau), "s",
                     f"not identified: {iv}the data do not pin the discount (best estimate "
                     f"{tau:.3g} s); {how}")
    if math.isinf(tau):
        return ScoreEntry(crit, None, "s", f"no discount (tau = inf, the undiscounted problem) "
                     f"explains the forces best; {iv}{how}")
    if span is not None and tau > span:
        return ScoreEntry(crit, float(tau), "s",
                     f"not identified: tau exceeds the log's {span:.3g} s, so the data cannot "
                     f"tell this reward from an undiscounted one; {iv}{how}")
    if dt is not None and tau < dt:
        return ScoreEntry(crit, float(tau), "s",
                     f"degenerate: tau is below the {dt * 1e3:.3g} ms control period, so the "
                     f"fit found no horizon (a failed or poorly excited fit); {iv}{how}",
                     passed=False)
    return ScoreEntry(crit, float(tau), "s",
                 f"discount time constant tau (gamma = exp(-dt/tau)) that best explains the "
                 f"forces; {iv}{how}")


@dataclasses.dataclass(frozen=True)
class TerrainRow:
    """One terrain trial for :func:`adaptability_entry`: the mean tracking ``error`` (the
    entry's unit), its ``ratio`` to flat's, ``survived`` (else ``fall_time``, s),
    ``status`` (``""`` for the flat baseline, ``crossed``/``stood on``: measured on the
    feature, ``not crossed``: reached and not crossed, ``not reached``/``not on``: not
    measured) and ``note`` (where the feet were)."""

    error: float
    ratio: float
    survived: bool
    status: str = ""
    note: str = ""
    fall_time: float | None = None


#: Pass bound of the adaptability entry: mean tracking error on every terrain, by metric.
ADAPTABILITY_BOUND = {"velocity": (0.15, "m/s"), "pose": (0.03, "m")}


def _terrain_part(name: str, r: TerrainRow, unit: str, bound: float) -> tuple[str, bool | None]:
    """The text of one terrain and its verdict (``None``: not measured)."""
    ratio = f" (x{r.ratio:.2f} flat)" if math.isfinite(r.ratio) else ""
    if not r.survived:
        when = "" if r.fall_time is None else f" at {r.fall_time:.2f} s"
        return f"{name} fell{when}" + (f" ({r.note})" if r.note else ""), False
    if r.status in ("not reached", "not on"):
        return f"{name} not measured ({r.note})", None
    if r.status == "not crossed":
        return f"{name} not crossed ({r.note})", False
    ok = bool(math.isfinite(r.error) and r.error <= bound)
    return f"{name} {r.error:.3g} {unit}{ratio}" + ("" if ok else f", above {bound:g} {unit}"), ok


def adaptability_entry(terrains: Mapping[str, TerrainRow], metric: str, how: str) -> ScoreEntry:
    """Adaptability: the worst mean tracking error over the terrains measured (the value, in
    the metric's unit, :data:`ADAPTABILITY_BOUND`), each beside its ratio to flat's.

    Pass: every terrain other than flat survived and crossed (stood on, for a stand), with
    a mean error within the bound; a fall, a feature reached and not crossed, or an error
    above the bound fails, and the value then names the terrains that failed (``"fell on
    stairs"``), not an error of the others; a terrain whose feature the trial never reached
    is not measured, and the entry is then neither pass nor fail.
    """
    bound, unit = ADAPTABILITY_BOUND[metric]
    metric = {"pose": "height"}.get(metric, metric)
    flat = terrains.get("flat")
    parts = [] if flat is None else [f"flat {flat.error:.3g} {unit}"]
    verdicts, errors, unmeasured, failed = [], [], [], []
    for name, r in terrains.items():
        if name == "flat":
            continue
        text, ok = _terrain_part(name, r, unit, bound)
        parts.append(text)
        verdicts.append(ok)
        if ok is None:
            unmeasured.append(name)
        elif not r.survived:
            failed.append(f"fell on {name}")
        elif r.status == "not crossed":
            failed.append(f"{name} not crossed")
        else:
            errors.append(r.error)
    passed = False if False in verdicts else None if (unmeasured or not verdicts) else True
    worst = max(errors) if errors and all(math.isfinite(e) for e in errors) else None
    value: float | str | None = None if worst is None else round(float(worst), 4)
    if failed:
        value, unit_shown = ", ".join(failed), ""
    else:
        unit_shown = unit
    lead = f"not measured on {', '.join(unmeasured)}; " if unmeasured else ""
    return ScoreEntry("adaptability", value, unit_shown,
                 f"{lead}mean {metric} error on each terrain, absolute and relative to flat "
                 f"ground: {'; '.join(parts) or 'no terrain'}. Pass: every terrain survived "
                 f"and crossed (a stand: stood on its feature) with a mean {metric} error "
                 f"<= {bound:g} {unit} (absolute: a ratio to flat's error is shown, not "
                 f"judged); {how}", passed=passed)


def simplicity_entry(r2: float, rows: Sequence[Weight], explained: bool,
                     family_dimension: int, explained_how: str = "on held-out data") -> ScoreEntry:
    """Simplicity: whether a reward of the small quadratic class explains the forces.

    The value is :math:`R^2` of the reproduced forces. Pass: :math:`R^2 \\ge 0.8` and the
    class explains held-out data as well as a free regression of the same inputs, i.e. the
    behaviour *has* a simple description. Which reward of the class it is, is another
    question: the entry states how many weights the data identify, and says so in its
    result when not all are (the pass is then about the class, not about the weights).
    """
    n_id = sum(r.identified for r in rows)
    ok = bool(r2 >= 0.8 and explained)
    if not ok:
        why = "R^2 below 0.8" if not r2 >= 0.8 else f"not explained {explained_how}"
        lead = (f"no reward of this class is shown to describe the forces ({why}); "
                f"{n_id} of {len(rows)} weights identified; ")
    elif rows and n_id < len(rows):
        lead = (f"a reward of this class explains the forces, but only {n_id} of {len(rows)} "
                "weights are identified, so this says nothing about which reward of the class "
                "it is (see the weights table); ")
    else:
        lead = f"all {len(rows)} weights identified; " if rows else "no weights were fitted; "
    return ScoreEntry("simplicity", round(float(r2), 4), "R^2",
                 f"{lead}R^2 = share of the force variance the fitted quadratic-reward policy "
                 f"explains; {'explained' if explained else 'not explained'} by the class "
                 f"{explained_how}; identified: 95 % interval within a factor 1.5 of the "
                 f"estimate; {family_dimension} directions of exactly equivalent rewards. "
                 f"Pass: R^2 >= 0.8 and explained {explained_how} (a small quadratic reward "
                 "describes the behaviour; identification is not part of the rule)", passed=ok)


def optimality_entries(simulated: Mapping[str, float] | None, sim_how: str,
                       analytic: Mapping[str, float] | None, analytic_how: str,
                       tau: float | None = None, dt: float | None = None) -> list[ScoreEntry]:
    """The two optimality lines: in simulation and on the linearised model.

    ``simulated`` holds ``J_controller`` and ``J_optimal`` (discounted returns, <= 0);
    ``analytic`` is the output of :func:`analytic_gap`. ``None``: not measured, the
    ``*_how`` text says why. A ``tau`` below the control period ``dt`` makes the
    simulated returns one-tick rewards: then not measured.
    """
    out = []
    if simulated is not None and tau is not None and dt is not None and tau < dt:
        simulated, sim_how = None, (f"not measured: tau = {tau:.3g} s is below the "
                                    f"{dt * 1e3:.3g} ms control period, so the discounted "
                                    "returns would weigh the first tick only")
    if simulated is None:
        out.append(ScoreEntry("optimality (simulation)", None, "", sim_how))
    else:
        jc, jo = simulated["J_controller"], simulated["J_optimal"]
        rel = (jo - jc) / abs(jo) if jo != 0 else math.nan
        sign = ("" if not math.isfinite(rel) else
                "positive: the Q-gradient controller earned more of the recovered reward than "
                "the controller, which is then that far from optimal for it; " if rel > 0 else
                "negative: the Q-gradient controller, optimal for the recovered reward on the "
                "linearised model only, earned less of it in closed loop than the controller "
                "itself, so no shortfall of the controller is seen; " if rel < 0 else
                "zero: both earned the same return; ")
        out.append(ScoreEntry("optimality (simulation)",
                         round(rel, 4) if math.isfinite(rel) else None, "relative gap",
                         f"(J_opt - J) / |J_opt| with J = {jc:.4g} (the controller) and J_opt "
                         f"= {jo:.4g} (the Q-gradient controller); {sign}{sim_how}",
                         passed=None))
    if analytic is None:
        out.append(ScoreEntry("optimality (linearised model)", None, "", analytic_how))
    elif not analytic["stable"]:
        # the linear model fails to describe the closed loop, not the controller its task:
        # no finite cost of the controller to compare with the optimum's
        out.append(ScoreEntry("optimality (linearised model)", None, "",
                         f"not measured: the gain regressed from the log does not stabilise "
                         f"the discounted linearised model, which gives it no finite cost "
                         f"there (that model does not describe this closed loop); "
                         f"{analytic_how}"))
    else:
        out.append(ScoreEntry("optimality (linearised model)", round(analytic["relative"], 4),
                         "relative gap", f"tr((P_K - P*) S) / tr(P* S) = {analytic['gap']:.4g} "
                         f"/ {analytic['value_opt']:.4g}: the regressed gain's extra cost over "
                         f"the optimal gain's, >= 0 (0: optimal); {analytic_how}"))
    return out
