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
    axes = [g for g in root.iter(f"{SVG}g") if (g.get("id") or "").startswith("axes_")]
    assert len(axes) == 3  # the unused fourth cell of the 2x2 grid is hidden
    lines = [g for g in root.iter(f"{SVG}g") if (g.get("id") or "").startswith("line2d_")]
    assert len(lines) >= 6
    assert len(svg) < 60 * MAX_POINTS * 6  # decimated: size bounded by points, not samples


def test_figures_refuse_empty_input():
    with pytest.raises(ValueError, match="at least one weight"):
        weights_svg([])
    with pytest.raises(ValueError, match="at least one trace"):
        traces_svg([])
