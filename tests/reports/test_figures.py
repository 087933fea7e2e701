"""Inline SVG figures: decimation keeps the envelope, user text is escaped, SVG is clean."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from conftest import EVIL

from reports.data import Trace, Weight
from reports.figures import MAX_POINTS, decimate, traces_svg, weights_svg

SVG = "{http://www.w3.org/2000/svg}"


def _texts(svg: str) -> list[str]:
    root = ET.fromstring(svg)
    return ["".join(el.itertext()) for el in root.iter(f"{SVG}text")]


def test_decimate_keeps_every_bin_extreme_and_the_global_peaks():
    rng = np.random.default_rng(0)
    t = np.arange(5003) * 0.002
    y = rng.normal(size=t.size)
    y[1234] = 50.0  # a one-sample spike must survive
    td, yd = decimate(t, y, max_points=400)
    assert len(td) <= 400 and np.all(np.diff(td) > 0)
    assert set(td).issubset(set(t))
    assert yd.max() == 50.0 and yd.min() == y.min()
    # oracle: every bin's min and max (bins of ceil(N / 200) samples) are kept
    m = math.ceil(t.size / 200)
    for b in range(0, t.size, m):
        seg = y[b : b + m]
        assert seg.max() in yd and seg.min() in yd


def test_decimate_leaves_short_lines_alone_and_strides_lines_with_gaps():
    t = np.arange(10.0)
    assert decimate(t, t, max_points=20)[0] is t
    y = np.sin(np.arange(3000.0))
    y[100:200] = np.nan
    td, yd = decimate(np.arange(3000.0), y, max_points=300)
    assert len(td) <= 301 and td[-1] == 2999.0 and np.isnan(yd).any()


def test_weights_svg_shows_terms_as_text_and_escapes_markup():
    weights = [Weight("height", 1.0, 0.5, 2.0), Weight("roll", 0.0, 0.0, math.inf, False),
               Weight(EVIL, 0.1, 0.05, 0.2), Weight("cost $x$", 1e-3, group="force")]
    svg = weights_svg(weights)
    assert svg.startswith("<svg") and "<?xml" not in svg and "<script" not in svg
    texts = _texts(svg)
    for term in ("height", "roll", EVIL, "cost $x$"):
        assert term in texts, term
    root = ET.fromstring(svg)
    assert root.get("role") == "img" and root.get("viewBox")
    assert "href" not in svg.replace("xlink:href=\"#", "")  # only internal references


def test_traces_svg_draws_one_panel_per_trace_with_all_lines():
    t = np.linspace(0, 10, 5000)
    traces = [Trace.pair(f"leg {i}", "N", t, np.sin(t + i), np.cos(t + i)) for i in range(3)]
    svg = traces_svg(traces, title="forces")
    texts = _texts(svg)
    assert {"leg 0 [N]", "leg 1 [N]", "leg 2 [N]", "logged", "reproduced", "forces"} <= set(
        texts)
    root = ET.fromstring(svg)
    ids = [g.get("id") or "" for g in root.iter(f"{SVG}g")]
    # the unused fourth cell of the 2x2 grid is hidden
    assert sorted(i for i in ids if "-panel-" in i) == [f"traces-panel-{k}" for k in range(3)]
    lines = [i for i in ids if i.startswith("traces-line-")]
    assert sorted(lines) == sorted(f"traces-line-{k}-{lb}" for k in range(3)
                                   for lb in ("logged", "reproduced"))
    assert len(svg) < 60 * MAX_POINTS * 6  # decimated: size bounded by points, not samples


def _stroke(group) -> tuple[str, str]:
    """(stroke colour, dash array) of the first path of an SVG group."""
    import re

    path = next(group.iter(f"{SVG}path"))
    style = path.get("style") or ""
    colour = re.search(r"stroke: *(#[0-9a-f]+)", style)
    dash = re.search(r"stroke-dasharray: *([^;]+)", style)
    return (colour.group(1) if colour else "", dash.group(1).strip() if dash else "")


def test_one_style_per_label_and_the_legend_lists_every_label_drawn():
    """Issue 14: the shared legend said "measured" for the height panel's solid black line,
    the commanded set point; now each label has one style everywhere and the legend
    names every label drawn, with that style."""
    t = np.linspace(0, 10, 500)
    traces = [Trace("forward velocity", "m/s", t, (("measured", np.sin(t)),
                                                   ("Q-gradient measured", np.cos(t)))),
              Trace("height", "m", t, (("commanded", np.full(t.size, 0.32)),
                                       ("measured", 0.3 + 0.01 * np.sin(t))))]
    root = ET.fromstring(traces_svg(traces, salt="tr"))
    groups = {g.get("id"): g for g in root.iter(f"{SVG}g") if g.get("id")}
    legend = {i[len("tr-legend-"):]: _stroke(g) for i, g in groups.items()
              if i.startswith("tr-legend-") and not i.startswith("tr-legend-text-")}
    assert set(legend) == {"measured", "q-gradient-measured", "commanded"}
    for i, g in groups.items():
        if i.startswith("tr-line-"):
            label = i.split("-", 3)[3]
            assert _stroke(g) == legend[label], (i, _stroke(g), legend[label])
    texts = {i[len("tr-legend-text-"):]: "".join(g.itertext()).strip()
             for i, g in groups.items() if i.startswith("tr-legend-text-")}
    assert texts == {"measured": "measured", "q-gradient-measured": "Q-gradient measured",
                     "commanded": "commanded"}
    assert legend["commanded"] != legend["measured"]


def test_zoom_draws_a_window_beside_each_panel():
    t = np.linspace(0, 10, 5001)
    traces = [Trace.pair(f"leg {i}", "N", t, np.sin(5 * t), np.cos(5 * t)) for i in range(2)]
    svg = traces_svg(traces, salt="f", zoom=(2.0, 3.0))
    root = ET.fromstring(svg)
    ids = [g.get("id") or "" for g in root.iter(f"{SVG}g")]
    assert {"f-panel-0", "f-zoom-0", "f-panel-1", "f-zoom-1"} <= set(ids)
    assert "f-zline-1-reproduced" in ids and "zoom" in _texts(svg)


def test_figures_refuse_empty_input():
    with pytest.raises(ValueError, match="at least one weight"):
        weights_svg([])
    with pytest.raises(ValueError, match="at least one trace"):
        traces_svg([])
