"""The classes table and configured-vs-recovered rows: console, HTML, figure, JSON round trip."""

from __future__ import annotations

import dataclasses
import json

import pytest

from reports.console import render_console
from reports.data import ClassRow, ConfiguredRow, ReportDataError
from reports.figures import configured_svg
from reports.html import render_html
from reports.load import from_scorecard

CLASSES = (ClassRow("Exact inverse KKT on 400 logged plans", 1.0, "survives with tracking "
                    "error 1.00x the original's", "13 of 13", "z, yaw", True),
           ClassRow("Discounted LQR", None, "not run", "0 of 15", "z, y", False))
CONFIGURED = (ConfiguredRow("z", 0.766, 0.7665, 0.765, 0.768, True),
              ConfiguredRow("wx", 0.0, 0.0, 0.0, 1e-9, True),
              ConfiguredRow("y", 0.0306, 0.03, None, None, False))


@pytest.fixture()
def data(example_report_data):
    return dataclasses.replace(example_report_data, classes=CLASSES, configured=CONFIGURED,
                               configured_note="configured over the sum of state weights")


def test_console_shows_both_tables(data):
    text = render_console(data, width=120)
    assert "Classes (ranked by held-out force prediction" in text
    assert "(leads)" in text and "13 of 13" in text
    assert "Configured vs recovered: configured over the sum" in text
    assert "+0.07 %" in text  # (0.7665 - 0.766) / 0.766
    assert "not computed" in text


def test_the_header_names_the_leading_class_and_what_the_weights_table_describes(data):
    """The first lines a user reads name the class the verdict leads with; the weights
    table (another class's) says whose it is, instead of a header that contradicts it."""
    text = render_console(data, width=120)
    head = text.split("Verdict")[0]
    assert "leading class: Exact inverse KKT on 400 logged plans" in head
    assert "relative to:" not in head
    assert f"weights table, tau and r2 below: {data.model} model" in head
    assert f"Weights of the {data.model} model; reward class" in text
    assert "weights table's class: tau =" in text
    html = render_html(data)
    assert '<span id="leading-class">Exact inverse KKT on 400 logged plans</span>' in html
    assert "the leading class's weights are in Configured vs recovered" in html
    plain = render_console(dataclasses.replace(data, classes=()), width=120)
    assert "relative to:" in plain and "leading class" not in plain


def test_html_has_the_sections_and_the_plot(data):
    html = render_html(data)
    assert 'id="classes"' in html and 'id="configured"' in html
    assert html.count('aria-label="configured and recovered weights"') == 1
    assert "+0.07 %" in html


def test_scorecard_round_trip_keeps_the_rows(data):
    card = json.loads(json.dumps(data.summary()))
    again = from_scorecard(card)
    assert again.classes == data.classes and again.configured == data.configured
    assert card["configured"][0]["error"] == pytest.approx(0.0005 / 0.766)
    assert card["configured"][1]["error"] is None


def test_error_paths():
    with pytest.raises(ValueError, match="needs at least one row"):
        configured_svg(())
    with pytest.raises(ReportDataError, match="expected a finite number"):
        ConfiguredRow("z", float("nan"), 1.0)
    with pytest.raises(ReportDataError, match="r2_heldout: expected a finite number"):
        ClassRow("c", float("inf"), "", "", "", False)
