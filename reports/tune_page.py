"""The HTML page of ``invopt tune``: optimisation history, Pareto front, best config, held-out.

One self-contained file like the score report (:mod:`reports.html`): Jinja2 with
autoescape, inline SVG figures (matplotlib's SVG backend, imported lazily), no
JavaScript, and a Content-Security-Policy of ``default-src 'none'``.

* history: every trial's objective and the best so far, against the trial number;
* Pareto front: tracking error against cost of transport of the trials that crossed
  every run (survival 100 %; the others in grey), the non-dominated ones joined;
* the best trial's values, and best against base on the held-out seeds.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["history_svg", "pareto", "pareto_svg", "render_tune_html", "write_tune_html"]

TEMPLATE = "tune.html.j2"


def pareto(rows: Sequence[dict[str, Any]], x: str = "tracking", y: str = "cot") -> list[int]:
    """Trial numbers of the non-dominated rows (lower ``x`` and ``y`` are better) among the
    rows with full survival and finite values, in order of ``x``."""
    pts = [(r[x], r[y], r["trial"]) for r in rows
           if r.get("survival") == 1.0 and _finite(r.get(x)) and _finite(r.get(y))]
    front = [p for p in pts if not any(q[0] <= p[0] and q[1] <= p[1] and q[:2] != p[:2]
                                       for q in pts)]
    return [p[2] for p in sorted(front)]


def _finite(value: Any) -> bool:
    return isinstance(value, int | float) and math.isfinite(value)


def history_svg(rows: Sequence[dict[str, Any]]) -> str:
    """Objective per trial (dots) and the best so far (line)."""
    import matplotlib

    from reports.figures import _RC, _figure, _to_svg

    rows = sorted(rows, key=lambda r: r["trial"])
    n = [r["trial"] for r in rows]
    v = [r["objective"] for r in rows]
    best, low = [], math.inf
    for value in v:
        low = min(low, value)
        best.append(low)
    with matplotlib.rc_context(_RC):
        fig = _figure(6.0, 2.6)
        ax = fig.add_subplot()
        ax.plot(n, v, "o", ms=3, color="#1f4e79", label="trial")
        ax.plot(n, best, "-", color="#d1495b", label="best so far")
        ax.set_xlabel("trial")
        ax.set_ylabel("objective (lower is better)")
        ax.legend(loc="upper right", frameon=False)
    return _to_svg(fig, "optimisation history: objective per trial and best so far",
                   "tune-history")


def pareto_svg(rows: Sequence[dict[str, Any]]) -> str:
    """Tracking error against cost of transport; the front of :func:`pareto` joined."""
    import matplotlib

    from reports.figures import _RC, _figure, _to_svg

    front = set(pareto(rows))
    ok = [r for r in rows if _finite(r.get("tracking")) and _finite(r.get("cot"))]
    with matplotlib.rc_context(_RC):
        fig = _figure(6.0, 3.0)
        ax = fig.add_subplot()
        full = [r for r in ok if r.get("survival") == 1.0]
        rest = [r for r in ok if r.get("survival") != 1.0]
        ax.plot([r["cot"] for r in rest], [r["tracking"] for r in rest], "o", ms=3,
                color="#bbbbbb", label="fell or did not cross")
        ax.plot([r["cot"] for r in full], [r["tracking"] for r in full], "o", ms=3,
                color="#1f4e79", label="crossed every run")
        pts = sorted((r["cot"], r["tracking"]) for r in full if r["trial"] in front)
        if pts:
            ax.plot(*zip(*pts, strict=True), "-", color="#d1495b", label="Pareto front")
        ax.set_xlabel("cost of transport")
        ax.set_ylabel("mean velocity error (m/s)")
        ax.legend(loc="upper right", frameon=False)
    return _to_svg(fig, "Pareto front: tracking error against cost of transport",
                   "tune-pareto")


def render_tune_html(summary: dict[str, Any], rows: Sequence[dict[str, Any]]) -> str:
    """The page's text (module docstring)."""
    import jinja2

    env = jinja2.Environment(loader=jinja2.FileSystemLoader(Path(__file__).parent / "templates"),
                             autoescape=True, undefined=jinja2.StrictUndefined,
                             trim_blocks=True, lstrip_blocks=True)
    env.filters["num"] = lambda v, d=3: ("not measured" if v is None else
                                         f"{v:.{d}g}" if isinstance(v, float) else str(v))
    holdout = summary.get("holdout", {})
    return env.get_template(TEMPLATE).render(
        s=summary, history=history_svg(rows) if rows else "",
        pareto=pareto_svg(rows) if rows else "", front=pareto(rows),
        holdout={k: holdout[k] for k in ("best", "base") if k in holdout},
        seeds=holdout.get("seeds", []))


def write_tune_html(path: str | Path, summary: dict[str, Any],
                    rows: Sequence[dict[str, Any]]) -> Path:
    """Write the page (temporary file, then rename)."""
    from invopt.io import atomic_write as _atomic_write

    text = render_tune_html(summary, rows)
    path = Path(path)
    _atomic_write(path, lambda tmp: Path(tmp).write_text(text, encoding="utf-8"))
    return path
