"""The report's figures and layout as a reader sees them, in headless Chromium (issue 14).

A report as ``invopt score`` builds it (tracking traces of a trotting log with its
command and a Q-gradient line, every force component with a zoom, weights of the joint
space with long names, scorecard entries of :mod:`invopt.score`) is rendered and
measured in the browser:

* the tracking legend matches the drawn series: in the height panel the flat line (the
  set point, found by its geometry: a path of zero height) has the style of the legend
  entry "commanded", the varying one that of "measured";
* every tracking panel draws a command line, and no panel draws a style the legend lacks;
* at a 420 px viewport nothing is wider than the page (``scrollWidth <= 420``, and every
  element's right edge within 420 px outside the scrolling ``pre`` of the metadata).
"""

from __future__ import annotations

import dataclasses
import tempfile

import numpy as np
import pytest
from conftest import make_report_data, make_trot_log
from test_html_browser import ARGS

from invopt import score
from invopt.efficiency import efficiency_entry
from reports.data import Trace, Weight
from reports.html import write_html
from reports.series import force_traces, gait_window, tracking_traces

pytestmark = pytest.mark.browser


@pytest.fixture(scope="module")
def browser():
    from conftest import chromium_or_fail

    executable = chromium_or_fail()
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory() as profile, sync_playwright() as pw:
        ctx = pw.chromium.launch_persistent_context(
            profile, executable_path=executable, headless=True, args=ARGS,
            viewport={"width": 1200, "height": 900}, offline=True)
        yield ctx
        ctx.close()


def scored_report():
    """ReportData shaped like ``invopt score``'s (see the module docstring)."""
    log = make_trot_log(duration=3.0)
    base = make_report_data(log)
    tracking = list(tracking_traces(log, height=0.32))
    first = tracking[0]
    qg = 0.9 * first.lines[1][1]
    tracking[0] = Trace(first.name, first.unit, first.t, (*first.lines,
                                                          ("Q-gradient measured", qg)))
    grf = log.field("grf")
    forces = force_traces(log.t, grf, 0.95 * grf, log.meta.feet, axes=("x", "y", "z"),
                          by="axis")
    names = [f"{p}.{leg}_{j}_joint" for p in ("q", "dq", "tau")
             for leg in ("FR", "FL", "RR", "RL") for j in ("hip", "thigh", "calf")]
    weights = tuple(Weight(n, 5.17e-25 if i % 3 else 186.0, 5.17e-25,
                           8.66e-06 if i % 3 else float("inf"), False,
                           "force" if n.startswith("tau.") else "state")
                    for i, n in enumerate(names))
    T = score.TerrainRow
    entries = [
        score.adaptability_entry({"flat": T(0.0213, 1.0, True),
                                  "slope": T(0.0247, 1.16, True, "crossed"),
                                  "stairs": T(0.3, 14.0, False, "not crossed",
                                              "the rear-most foot at x = 0.21 m", 1.61)},
                                 "velocity", "one trial per terrain " * 12),
        score.horizon_entry(0.01, "fitted", interval=(0.01, 0.0303), tau_identified=False),
        *score.optimality_entries({"J_controller": -216.0, "J_optimal": -216.3}, "returns",
                                  None, "not run"),
        efficiency_entry(np.full(100, 1e-4), 500.0, cpu_time=np.full(100, 9e-5)),
    ]
    scorecard = tuple(entries)
    return dataclasses.replace(
        base, model="joint space", weights=weights, tracking=tuple(tracking), forces=forces,
        force_zoom=gait_window(log.t, log.field("contact")),
        scorecard=(*base.scorecard, *scorecard),
        normalisation="weights scaled so that trace(H_F) = 12, the number of force "
                      "components (mean force weight 1)")


# one legend entry: its text and the computed stroke of its handle; one panel: its title
# and the computed stroke and bounding-box height of every line path
_READ = """(section) => {
  const svg = document.querySelector(`section#${section} svg`);
  const style = (p) => { const c = getComputedStyle(p); return [c.stroke, c.strokeDasharray]; };
  const legend = {};
  for (const g of svg.querySelectorAll(`g[id^="${section}-legend-text-"]`)) {
    const slug = g.id.slice(`${section}-legend-text-`.length);
    const handle = svg.querySelector(`g[id="${section}-legend-${slug}"] path`);
    legend[g.textContent.trim()] = style(handle);
  }
  const panels = [];
  for (const p of svg.querySelectorAll(`g[id^="${section}-panel-"]`)) {
    const title = [...p.querySelectorAll('text')].map(t => t.textContent)
      .find(t => t.includes('[') && t !== 'time [s]');
    const lines = [...p.querySelectorAll(`g[id^="${section}-line-"] path`)].map(
      (path) => ({style: style(path), height: path.getBBox().height}));
    panels.push({title, lines});
  }
  return {legend, panels};
}"""


def _read(browser, tmp_path, section):
    path = write_html(tmp_path / "report.html", scored_report())
    page = browser.new_page()
    try:
        page.goto(path.resolve().as_uri(), wait_until="load")
        return page.evaluate(_READ, section)
    finally:
        page.close()


def test_height_legend_matches_the_drawn_series(browser, tmp_path):
    got = _read(browser, tmp_path, "tracking")
    legend = got["legend"]
    assert {"commanded", "measured", "Q-gradient measured"} <= set(legend), legend
    assert len({tuple(v) for v in legend.values()}) == len(legend)  # told apart by style
    (height,) = [p for p in got["panels"] if p["title"] == "height [m]"]
    flat = [ln for ln in height["lines"] if ln["height"] < 1e-6]
    varying = [ln for ln in height["lines"] if ln["height"] > 1.0]
    assert len(flat) == 1 and len(varying) == 1, height
    assert flat[0]["style"] == legend["commanded"]
    assert varying[0]["style"] == legend["measured"]


def test_every_tracking_panel_has_a_command_line(browser, tmp_path):
    got = _read(browser, tmp_path, "tracking")
    legend = got["legend"]
    assert [p["title"] for p in got["panels"]] == [
        "forward velocity [m/s]", "lateral velocity [m/s]", "yaw rate [rad/s]", "height [m]"]
    for panel in got["panels"]:
        styles = [ln["style"] for ln in panel["lines"]]
        assert legend["commanded"] in styles, panel["title"]
        assert all(s in legend.values() for s in styles), panel  # nothing unlabelled


def test_forces_show_every_component_with_a_zoom(browser, tmp_path):
    got = _read(browser, tmp_path, "forces")
    titles = [p["title"] for p in got["panels"]]
    assert sorted(titles) == sorted(f"{f} f_{a} [N]" for f in ("FR", "FL", "HR", "HL")
                                    for a in "xyz")
    assert set(got["legend"]) == {"logged", "reproduced"}


def test_no_horizontal_overflow_at_420_px(browser, tmp_path):
    path = write_html(tmp_path / "report.html", scored_report())
    page = browser.new_page()
    try:
        page.set_viewport_size({"width": 420, "height": 900})
        page.goto(path.resolve().as_uri(), wait_until="load")
        width = page.evaluate("document.documentElement.scrollWidth")
        wide = page.evaluate("""() => [...document.querySelectorAll('body *')]
            .filter(e => !e.closest('pre') && !e.closest('svg'))
            .map(e => [e.tagName + (e.id ? '#' + e.id : ''), e.getBoundingClientRect().right])
            .filter(([, r]) => r > 420.5).slice(0, 5)""")
        svgs = page.evaluate("""() => [...document.querySelectorAll('svg')]
            .map(s => s.getBoundingClientRect().right)""")
    finally:
        page.close()
    assert width <= 420 and wide == [], (width, wide)
    assert svgs and max(svgs) <= 420.5
