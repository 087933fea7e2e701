"""Inline SVG figures of a report (matplotlib, SVG backend, imported lazily).

Every function returns the text of one ``<svg>`` element, ready to be placed in
an HTML page: no XML prolog, no external references, text kept as text
(``svg.fonttype = none``) so it stays searchable and small. Long series are
decimated with a min/max envelope (:func:`decimate`), so a 10 s log at 500 Hz
draws as fast as a short one and no peak is lost.
"""

from __future__ import annotations

import io
import math
import re
from collections.abc import Sequence
from typing import Any

import numpy as np

from reports.data import Trace, Weight

__all__ = ["LINE_STYLES", "MAX_POINTS", "configured_svg", "decimate", "traces_svg", "weights_svg"]

#: Points per plotted line after decimation.
MAX_POINTS = 600

_COLORS = ("#1f4e79", "#d1495b", "#2e8b57", "#edae49", "#6a4c93")
_RC = {
    "svg.fonttype": "none",
    "font.family": "sans-serif",
    "font.size": 8.0,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.grid": True,
    "grid.color": "#dddddd",
    "grid.linewidth": 0.5,
    "lines.linewidth": 1.0,
    "path.simplify": True,
    "axes.formatter.useoffset": False,
}


def _plain(text: str) -> str:
    """User text shown as typed: escape ``$`` so matplotlib does not parse mathtext."""
    return str(text).replace("$", r"\$")


def decimate(
    t: np.ndarray, y: np.ndarray, max_points: int | None = None
) -> tuple[np.ndarray, ...]:
    """Reduce a line to at most ``max_points`` points, keeping each bin's min and max.

    The samples are cut into ``max_points // 2`` bins of equal count; each bin
    keeps the samples of its minimum and its maximum, in time order, so the
    envelope (and every peak) survives. A line with NaN gaps is strided instead.

    Parameters
    ----------
    t, y : numpy.ndarray
        Time and values, shape ``(N,)``.
    max_points : int, optional
        Upper bound on the points returned (>= 2); default :data:`MAX_POINTS`.

    Returns
    -------
    t, y : numpy.ndarray
        The kept samples (a subset of the input, in order).
    """
    max_points = MAX_POINTS if max_points is None else max_points
    n = len(t)
    if n <= max_points:
        return t, y
    if np.isnan(y).any():
        idx = np.unique(np.r_[np.arange(0, n, math.ceil(n / max_points)), n - 1])
        return t[idx], y[idx]
    bins = max(1, max_points // 2)
    m = math.ceil(n / bins)
    padded = np.full(bins * m, np.nan)
    padded[:n] = y
    rows = padded.reshape(bins, m)
    valid = ~np.all(np.isnan(rows), axis=1)
    base = np.arange(bins)[valid] * m
    lo = base + np.nanargmin(rows[valid], axis=1)
    hi = base + np.nanargmax(rows[valid], axis=1)
    idx = np.unique(np.concatenate([lo, hi]))
    return t[idx], y[idx]


def _figure(width: float, height: float, layout: str | None = "constrained") -> Any:
    from matplotlib.backends.backend_svg import FigureCanvasSVG
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout=layout)
    FigureCanvasSVG(fig)
    return fig


def _to_svg(fig: Any, label: str, salt: str) -> str:
    import matplotlib

    buf = io.StringIO()
    with matplotlib.rc_context({"svg.hashsalt": salt, "svg.fonttype": "none"}):
        fig.savefig(buf, format="svg", metadata={"Date": None, "Creator": None})
    text = buf.getvalue()
    text = text[text.index("<svg") :]
    # drop fixed pt sizes so CSS can scale it; keep the viewBox for the aspect ratio
    text = re.sub(r'<svg([^>]*?) width="[^"]*" height="[^"]*"', r"<svg\1", text, count=1)
    label = label.replace("&", "&amp;").replace('"', "&quot;").replace("<", "&lt;")
    return text.replace("<svg", f'<svg role="img" aria-label="{label}"', 1)


_WARM: list[bool] = []  # a figure was drawn in this process


def warm_up() -> None:
    """Draw one small figure to SVG, once per process: matplotlib loads its fonts and fills
    its caches on the first draw (some 0.4 s). A process that forks figure work calls it
    before forking, so each child starts warm instead of repeating it."""
    if _WARM:
        return
    import matplotlib

    with matplotlib.rc_context(_RC):
        fig = _figure(1.5, 1.0)
        ax = fig.add_subplot()
        ax.plot([1.0, 2.0], [0.0, 1.0], label="x")
        ax.set_title("x")
        ax.set_xlabel("time [s]")
        _log_x(ax)
        _to_svg(fig, "warm-up", "warm")
    _WARM.append(True)


def _log_x(ax: Any) -> None:
    """A log-scale x axis whose decade labels are plain text ("0.001", "1", "1e+06"), not
    mathtext: parsing a mathtext label per tick took a third of a weights figure's time,
    and plain labels are searchable text in the SVG."""
    from matplotlib.ticker import FuncFormatter, NullFormatter

    ax.set_xscale("log")
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.xaxis.set_minor_formatter(NullFormatter())


def weights_svg(weights: Sequence[Weight], salt: str = "weights") -> str:
    """Horizontal bar chart of normalised weights with interval whiskers, log scale.

    Bars are the point estimates; whiskers span ``[low, high]``; an unbounded
    ``high`` is drawn as an arrow to the right edge; unidentified weights are grey
    and hatched. A zero weight is drawn at the floor of the axis (marked "0").
    """
    import matplotlib

    if not weights:
        raise ValueError("weights_svg needs at least one weight")
    with matplotlib.rc_context(_RC):
        fig = _figure(6.4, 0.9 + 0.28 * len(weights))
        ax = fig.add_subplot()
        positive = [v for w in weights for v in (w.value, w.low, w.high) if v and math.isfinite(v)]
        lo_axis = min(positive) / 3 if positive else 1e-3
        hi_axis = max(positive) * 3 if positive else 1.0
        y = np.arange(len(weights))[::-1]
        for yi, w in zip(y, weights, strict=True):
            color = _COLORS[0] if w.group == "state" else _COLORS[1]
            kwargs = {"color": color} if w.identified else {
                "color": "#bbbbbb", "hatch": "///", "edgecolor": "#777777"}
            value = max(w.value, lo_axis)
            ax.barh(yi, value - lo_axis, left=lo_axis, height=0.6, **kwargs)
            if w.value == 0:
                ax.annotate("0", (lo_axis, yi), xytext=(3, -3), textcoords="offset points")
            if w.low is not None and w.high is not None:
                low = max(w.low, lo_axis)
                high = w.high if math.isfinite(w.high) else hi_axis
                ax.plot([low, high], [yi, yi], color="#222222", linewidth=1.2)
                ax.plot([low], [yi], marker="|", color="#222222", markersize=8)
                marker = "|" if math.isfinite(w.high) else ">"
                ax.plot([high], [yi], marker=marker, color="#222222", markersize=8)
        _log_x(ax)
        ax.set_xlim(lo_axis, hi_axis)
        ax.set_yticks(y, [_plain(w.term) for w in weights])
        ax.set_xlabel("normalised weight (log scale); whiskers: identifiability interval")
        ax.grid(axis="y", visible=False)
        return _to_svg(fig, "bar chart of the normalised weights with intervals", salt)


def configured_svg(rows: Sequence[Any], salt: str = "configured") -> str:
    """Configured (open markers) and recovered (filled, with interval whiskers) weights per
    term, log scale; a zero is drawn at the floor of the axis and marked "0"."""
    import matplotlib

    if not rows:
        raise ValueError("configured_svg needs at least one row")
    with matplotlib.rc_context(_RC):
        fig = _figure(6.4, 0.9 + 0.28 * len(rows))
        ax = fig.add_subplot()
        vals = [v for r in rows for v in (r.configured, r.recovered, r.low, r.high)
                if v and math.isfinite(v) and v > 0]
        # a floor 1e-8 below the largest: round-off values (1e-19) do not stretch the axis
        lo_axis = max(min(vals) / 3, max(vals) * 1e-8) if vals else 1e-3
        hi_axis = max(vals) * 3 if vals else 1.0
        y = np.arange(len(rows))[::-1]
        for yi, r in zip(y, rows, strict=True):
            if r.low is not None and r.high is not None:
                high = r.high if math.isfinite(r.high) else hi_axis
                ax.plot([max(r.low, lo_axis), high], [yi - 0.15] * 2, color="#222222",
                        linewidth=1.0)
            ax.plot([max(r.recovered, lo_axis)], [yi - 0.15], "o", color=_COLORS[0],
                    markersize=5, label="recovered" if yi == y[0] else None)
            ax.plot([max(r.configured, lo_axis)], [yi + 0.15], "D", markerfacecolor="none",
                    color=_COLORS[1], markersize=5, label="configured" if yi == y[0] else None)
            if r.configured < lo_axis:
                ax.annotate("0" if r.configured == 0 else "< axis", (lo_axis, yi),
                            xytext=(3, -3), textcoords="offset points")
        _log_x(ax)
        ax.set_xlim(lo_axis, hi_axis)
        ax.set_yticks(y, [_plain(r.term) for r in rows])
        ax.set_xlabel("normalised weight (log scale); whiskers: 95 % interval")
        ax.grid(axis="y", visible=False)
        ax.legend(loc="lower right", frameon=False)
        return _to_svg(fig, "configured and recovered weights", salt)


#: Style of a line by its label, the same in every panel (so one legend fits them all).
LINE_STYLES = {
    "commanded": {"color": "#222222", "linestyle": "-", "linewidth": 1.3, "zorder": 3},
    "logged": {"color": "#222222", "linestyle": "-", "linewidth": 1.0},
    "measured": {"color": "#1f4e79", "linestyle": "-", "linewidth": 1.0},
    "reproduced": {"color": "#d1495b", "linestyle": "--", "linewidth": 1.0},
    "Q-gradient measured": {"color": "#d1495b", "linestyle": "--", "linewidth": 1.0},
}


def _styles(traces: Sequence[Trace]) -> dict[str, dict[str, Any]]:
    """Label -> style: :data:`LINE_STYLES`, other labels dashed colours by first appearance."""
    out: dict[str, dict[str, Any]] = {}
    for trace in traces:
        for label, _ in trace.lines:
            if label not in out:
                k = sum(1 for x in out if x not in LINE_STYLES)
                out[label] = LINE_STYLES.get(label) or {
                    "color": _COLORS[(k + 2) % len(_COLORS)], "linestyle": "--",
                    "linewidth": 1.0}
    return out


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", str(text).lower()).strip("-") or "x"


def _window(t: np.ndarray, y: np.ndarray, zoom: tuple[float, float]) -> tuple[np.ndarray, ...]:
    keep = (t >= zoom[0]) & (t <= zoom[1])
    return decimate(t[keep], y[keep])


def traces_svg(
    traces: Sequence[Trace], title: str = "", ncols: int = 2, salt: str = "traces",
    zoom: tuple[float, float] | None = None,
) -> str:
    """Small multiples: one panel per :class:`Trace`, its lines overlaid.

    Each label has one style in every panel (:data:`LINE_STYLES`: the command solid black,
    the measurement solid blue, a reproduction or second controller dashed red), and the
    one legend lists every label drawn, so it matches every panel. Every line is decimated
    to :data:`MAX_POINTS`. With ``zoom`` (``t0, t1``, s) each panel has a narrower one
    beside it showing that window. The SVG groups carry ids for tests and tools:
    ``SALT-panel-K`` (a panel), ``SALT-zoom-K``, ``SALT-line-K-LABEL`` and
    ``SALT-legend-LABEL`` (``LABEL`` in lower case, runs of other characters as ``-``).
    """
    import matplotlib

    if not traces:
        raise ValueError("traces_svg needs at least one trace")
    ncols = max(1, min(ncols, len(traces)))
    nrows = math.ceil(len(traces) / ncols)
    styles = _styles(traces)
    per = 2 if zoom is not None else 1
    with matplotlib.rc_context(_RC):
        width, height = 3.4 * ncols * (1.45 if zoom else 1.0), 0.7 + 1.75 * nrows
        # a fixed layout (margins in inches): constrained layout took half the time of a
        # page of 24 panels
        outer = _figure(width, height, layout=None).add_gridspec(
            nrows, ncols, left=0.6 / width, right=1 - 0.12 / width,
            top=1 - 0.55 / height, bottom=0.45 / height, wspace=0.3, hspace=0.45)
        fig = outer.figure
        for r in range(nrows):
            for c in range(ncols):
                k = r * ncols + c
                if k >= len(traces):
                    continue
                cell = (outer[r, c].subgridspec(1, 2, width_ratios=[2.2, 1.0], wspace=0.08)
                        if zoom else outer[r, c].subgridspec(1, 1))
                views = [fig.add_subplot(cell[0, v]) for v in range(per)]
                _panel(views, traces[k], k, styles, salt, zoom,
                       last_row=r == nrows - 1 or k + ncols >= len(traces))
        from matplotlib.lines import Line2D

        handles = [Line2D([], [], **style) for style in styles.values()]
        legend = fig.legend(handles, [_plain(lb) for lb in styles], loc="upper right",
                            bbox_to_anchor=(1 - 0.12 / width, 1.0), ncols=len(styles),
                            frameon=False)
        for line, text, label in zip(legend.get_lines(), legend.get_texts(), styles,
                                     strict=True):
            line.set_gid(f"{salt}-legend-{_slug(label)}")
            text.set_gid(f"{salt}-legend-text-{_slug(label)}")
        if title:
            fig.suptitle(_plain(title), fontsize=9, x=0.6 / width, y=1 - 0.08 / height,
                         ha="left", va="top")
        return _to_svg(fig, title or "time series", salt)


def _panel(views: Sequence[Any], trace: Trace, k: int, styles: dict[str, dict[str, Any]],
           salt: str, zoom: tuple[float, float] | None, last_row: bool) -> None:
    """Draw one trace in its overview axes (and its zoom axes)."""
    for v, ax in enumerate(views):
        ax.set_gid(f"{salt}-{'zoom' if v else 'panel'}-{k}")
        for label, values in trace.lines:
            td, yd = _window(trace.t, values, zoom) if v else decimate(trace.t, values)
            (line,) = ax.plot(td, yd, label=_plain(label), **styles[label])
            line.set_gid(f"{salt}-{'zline' if v else 'line'}-{k}-{_slug(label)}")
        if v:
            ax.set_title("zoom", fontsize=7.5, loc="left", color="#5b6475")
            ax.set_xlim(*zoom)
        else:
            name = f"{trace.name} [{trace.unit}]" if trace.unit else trace.name
            ax.set_title(_plain(name), fontsize=8.5, loc="left")
        if last_row:
            ax.set_xlabel("time [s]")
        else:
            ax.tick_params(labelbottom=False)
    if len(views) == 2:
        views[1].sharey(views[0])
        views[1].tick_params(labelleft=False)
