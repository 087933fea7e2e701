"""Class selection: one headline answer per log, the other classes beside it.

The candidate classes of a log (:mod:`invopt.inverse.classes`) are ranked by what supports
them, in this order:

1. **supported**: held-out force prediction :math:`R^2 \\ge` :data:`R2_HEADLINE` on the
   common time folds, and a closed-loop reproduction (the fitted class simulated in place
   of the controller, same scenario and seed) that survives with tracking error at most
   :data:`TRACKING_RATIO` times the original's, when it was run;
2. a closed-loop reproduction that passed (over one not run);
3. **exact**: fitted from the controller's own plans (inverse KKT), not by output error;
4. the held-out :math:`R^2` (to 3 decimals), then the share of weights identified.

The first verdict sentence is the leading class's answer, with its name and why it leads;
when no class is supported it says so plainly, with what was measured. Where the leading
class and another disagree on what is weighted most, :func:`disagreements` says where and
why (finite horizon and contact switching vs a discounted infinite horizon).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from invopt.inverse.classes import Candidate

__all__ = ["R2_HEADLINE", "TRACKING_RATIO", "class_rows", "closed_loop_ok", "disagreements",
           "headline", "rank", "short_closed_loop", "supported", "top_terms"]

R2_HEADLINE = 0.9
TRACKING_RATIO = 1.5
_WHY = {
    frozenset({"mpc-kkt", "srb-lqr"}): "the MPC plans over a finite horizon with a known "
    "contact schedule, while the SRB LQR assumes one discounted infinite-horizon gain for "
    "every contact state, so it spreads the finite-horizon behaviour over other weights",
    frozenset({"mpc-output", "srb-lqr"}): "the MPC plans over a finite horizon with a known "
    "contact schedule, while the SRB LQR assumes one discounted infinite-horizon gain for "
    "every contact state",
    frozenset({"mpc-kkt", "mpc-output"}): "the closed-loop fit sees only the applied "
    "first-step forces, the exact fit the whole plans: weakly excited directions differ",
}


def closed_loop_ok(c: Candidate) -> bool | None:
    """Closed-loop reproduction passed (``None``: not run)."""
    if c.closed_loop is None:
        return None
    ratio = c.closed_loop.get("ratio", math.nan)
    return bool(c.closed_loop["survived"] and math.isfinite(ratio) and ratio <= TRACKING_RATIO)


def supported(c: Candidate) -> bool:
    """Held-out :math:`R^2 \\ge` :data:`R2_HEADLINE` and no failed closed-loop run."""
    return bool(math.isfinite(c.r2_heldout) and c.r2_heldout >= R2_HEADLINE
                and closed_loop_ok(c) is not False)


def _key(c: Candidate) -> tuple:
    r2 = c.r2_heldout if math.isfinite(c.r2_heldout) else -math.inf
    share = c.n_identified / max(len(c.identified), 1)
    return (supported(c), closed_loop_ok(c) is True, c.exact, round(r2, 3), share)


def rank(candidates: Sequence[Candidate]) -> list[Candidate]:
    """Candidates, best supported first (module docstring)."""
    if not candidates:
        raise ValueError("rank: no candidate class was fitted")
    return sorted(candidates, key=_key, reverse=True)


def top_terms(c: Candidate, n: int = 2) -> list[str]:
    """The ``n`` largest state weights' terms."""
    state = sorted(((c.weights[k], k) for k in c.state_terms), reverse=True)
    return [k for _, k in state[:n]]


def _fmt_term(c: Candidate, k: str) -> str:
    lo, hi = c.intervals.get(k, (math.nan, math.nan))
    hi_t = "inf" if not math.isfinite(hi) else f"{hi:.3g}"
    return f"{k} {c.weights[k]:.3g} [{lo:.3g}, {hi_t}]"


def _closed_text(c: Candidate) -> str:
    if c.closed_loop is None:
        return f"closed-loop reproduction not run ({c.closed_loop_reason})"
    return f"its closed-loop reproduction {short_closed_loop(c)}"


def short_closed_loop(c: Candidate) -> str:
    """Closed-loop reproduction in a few words."""
    cl = c.closed_loop
    if cl is None:
        return "not run"
    fate = "survives" if cl["survived"] else "falls"
    return f"{fate} with tracking error {cl['ratio']:.2f}x the original's"


def _why(best: Candidate, others: Sequence[Candidate]) -> str:
    parts = [c.heldout_how.split(" (")[0] for c in (best,)]
    parts.append(_closed_text(best))
    if best.exact:
        parts.append("exact (the controller's own plans, no output error)")
    beaten = [c for c in others if _key(c) < _key(best)]
    if beaten:
        parts.append("ahead of " + "; ".join(
            f"{c.name.split(' (')[0]} (held-out r2 {c.r2_heldout:.3g}, "
            f"{c.n_identified} of {len(c.identified)} weights identified)" for c in beaten))
    return "; ".join(parts)


def headline(ranked: Sequence[Candidate], what: str = "weights", unexplained: str = "") -> str:
    """The verdict's first sentence: the leading class's answer and why it leads, or that no
    class explains the controller (``unexplained`` names the part that does not fit)."""
    best, others = ranked[0], list(ranked[1:])
    if not supported(best):
        measured = "; ".join(f"{c.name}: held-out r2 {c.r2_heldout:.3g}, {_closed_text(c)}"
                             for c in ranked)
        part = f" ({unexplained})" if unexplained else ""
        plans = [c for c in ranked if c.exact and c.explained]
        plan_note = "" if not plans else (
            f" The MPC's own plans are explained exactly by {plans[0].name} ({plans[0].note}; "
            f"largest weights {', '.join(_fmt_term(plans[0], k) for k in top_terms(plans[0]))})"
            ": those are the planner's weights, and what no class captures is how the applied "
            "forces depart from the plans' first steps.")
        return (f"No class of the toolkit explains this controller{part}: none predicts "
                f"held-out forces with r2 >= {R2_HEADLINE:g} and reproduces it in closed loop "
                f"(tracking <= {TRACKING_RATIO:g}x); measured: {measured}.{plan_note}")
    tops = top_terms(best, 2)
    rest = [k for k in top_terms(best, 4)[2:] if best.weights[k] > 0]
    shown = ", ".join(_fmt_term(best, k) for k in tops)
    then = ("; then " + ", ".join(_fmt_term(best, k) for k in rest)) if rest else ""
    force = (f"; force weight {best.weights['force']:.3g}" if "force" in best.weights else "")
    return (f"{best.name}: the {what} weights {' and '.join(tops)} most ({shown}){then}{force} "
            f"({best.normalisation}); this class leads because: {_why(best, others)}.")


def disagreements(ranked: Sequence[Candidate]) -> list[str]:
    """Sentences on where another class ranks the state weights differently from the
    leading one, and why."""
    best = ranked[0]
    lead = top_terms(best, 2)
    out = []
    for c in ranked[1:]:
        mine = top_terms(c, 2)
        if not mine or mine == lead or set(mine) == set(lead):
            continue
        if not set(mine) <= set(best.weights):
            continue  # another model's coordinates: no term-by-term comparison
        order = sorted(best.state_terms, key=lambda k: -best.weights[k])
        where = ", ".join(f"{k} (rank {order.index(k) + 1} in the leading class)"
                          for k in mine if k not in lead)
        why = _WHY.get(frozenset({best.key, c.key}), "the classes differ in form")
        ident = ("" if c.n_identified else
                 f"; none of its {len(c.identified)} weights is identified")
        out.append(f"{c.name.split(' (')[0]} disagrees: it weights {' and '.join(mine)} most, "
                   f"where {where}; why: {why}{ident}.")
    return out


def class_rows(ranked: Sequence[Candidate]) -> list[dict[str, Any]]:
    """The classes table (scorecard.json ``classes``): one row per class, leading first."""
    rows = []
    for i, c in enumerate(ranked):
        cl = c.closed_loop
        rows.append({
            "rank": i + 1, "key": c.key, "class": c.name, "r2_heldout": c.r2_heldout,
            "heldout": c.heldout_how,
            "closed_loop_survived": None if cl is None else bool(cl["survived"]),
            "closed_loop_tracking_ratio": None if cl is None else cl.get("ratio"),
            "closed_loop": short_closed_loop(c),
            "closed_loop_how": c.closed_loop_reason if cl is None else cl.get("how", ""),
            "weights_identified": c.n_identified, "weights": len(c.identified),
            "top_weights": top_terms(c, 2), "exact": c.exact, "supported": supported(c),
            "explained": c.explained, "note": c.note})
    return rows
