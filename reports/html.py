"""The HTML report: one self-contained file (no network), Jinja2 with autoescape.

The page has six sections (verdict, weights with intervals, logged vs
reproduced forces, tracking, scorecard, provenance). Figures are inline SVG
from :mod:`reports.figures`; there is no JavaScript, and a Content-Security-Policy
of ``default-src 'none'`` forbids the browser to fetch anything. All text of
:class:`~reports.data.ReportData` is escaped by the template engine.
"""

from __future__ import annotations

import functools
import json
import math
from pathlib import Path
from typing import Any

from reports.data import ReportData, Weight

__all__ = ["TEMPLATE", "command_text", "render_html", "write_html"]

#: Template file, in ``reports/templates``.
TEMPLATE = "report.html.j2"
_TEMPLATES = Path(__file__).parent / "templates"


def _num(value: Any, digits: int = 3, suffix: str = "") -> str:
    """Format a number with ``digits`` significant digits (text passes through)."""
    if value is None:
        return "not measured"
    if isinstance(value, bool) or not isinstance(value, int | float):
        return f"{value}{suffix}"
    if isinstance(value, int):
        return f"{value}{suffix}"
    if math.isinf(value):
        return "∞" if value > 0 else "-∞"
    return f"{value:.{digits}g}{suffix}"


def command_text(tracking: Any) -> str:
    """What was commanded, from the ``commanded`` lines of the tracking traces: a constant
    as its value, a varying command as its range (``""`` without any)."""
    import numpy as np

    parts = []
    for trace in tracking:
        for label, values in trace.lines:
            v = values[np.isfinite(values)]
            if label != "commanded" or v.size == 0:
                continue
            lo, hi = float(v.min()), float(v.max())
            unit = f" {trace.unit}" if trace.unit else ""
            if hi - lo <= 1e-9 * max(1.0, abs(hi)):
                parts.append(f"{trace.name} {_num(lo + 0.0)}{unit}")
            else:
                parts.append(f"{trace.name} {_num(lo)} to {_num(hi)}{unit} (at the end "
                             f"{_num(float(v[-1]))}{unit})")
    return ", ".join(parts)


def _interval(w: Weight) -> str:
    if w.low is None or w.high is None:
        return "not computed"
    return f"[{_num(w.low)}, {_num(w.high)}]"


@functools.lru_cache(maxsize=1)
def _environment() -> Any:
    import jinja2

    env = jinja2.Environment(
        loader=jinja2.FileSystemLoader(_TEMPLATES),
        autoescape=True,
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
    )
    env.filters["num"] = _num
    env.filters["interval"] = _interval
    return env


def render_html(data: ReportData) -> str:
    """Return the report page as HTML text.

    Parameters
    ----------
    data : ReportData
        What to show; every string in it is escaped.

    Returns
    -------
    str
        A complete, self-contained HTML document.
    """
    from markupsafe import Markup

    from invopt.parallel import Forked
    from invopt.score import weight_unit
    from reports.figures import configured_svg, traces_svg, warm_up, weights_svg

    # the largest figure (every force component, with its zoom) in a forked child on a
    # spare core while this process draws the others (the same SVG either way); both
    # start with matplotlib warm
    warm_up()
    forces_job = (Forked(traces_svg, data.forces, ncols=2, salt="forces",
                         zoom=data.force_zoom) if data.forces else None)
    try:
        weights = Markup(weights_svg(data.weights)) if data.weights else ""
        configured = Markup(configured_svg(data.configured)) if data.configured else ""
        tracking = (
            Markup(traces_svg(data.tracking, ncols=2, salt="tracking")) if data.tracking
            else ""
        )
    except BaseException:
        if forces_job is not None:  # not needed: the page fails
            forces_job.cancel()
        raise
    forces = Markup(forces_job.result()) if forces_job is not None else ""
    metadata = (
        json.dumps(data.provenance.metadata, indent=2, sort_keys=True, default=str)
        if data.provenance
        else ""
    )
    versions = dict(data.provenance.versions) if data.provenance else {}
    return _environment().get_template(TEMPLATE).render(
        data=data,
        weights_svg=weights,
        configured_svg=configured,
        forces_svg=forces,
        tracking_svg=tracking,
        metadata_json=metadata,
        versions=versions,
        n_identified=sum(w.identified for w in data.weights),
        command=command_text(data.tracking),
        units=[weight_unit(data.model, w.term) for w in data.weights],
    )


def write_html(path: str | Path, data: ReportData) -> Path:
    """Render ``data`` and write it to ``path`` atomically (temp file + rename).

    Returns
    -------
    pathlib.Path
        The path written.
    """
    from invopt.io import atomic_write as _atomic_write

    path = Path(path)
    text = render_html(data)
    _atomic_write(path, lambda tmp: Path(tmp).write_text(text, encoding="utf-8"))
    return path
