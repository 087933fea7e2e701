"""The HTML report in a real headless Chromium (Debian ``chromium``, driven by Playwright).

It renders (title, sections, visible SVG figures), raises no JavaScript or console
error, makes no request other than the report file itself, and shows a
controller name containing ``<script>`` as text without running it. Without
Chromium these tests FAIL with the install command; deselect with ``-m "not browser"``.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import pytest
from conftest import EVIL, chromium_or_fail

from reports.html import write_html

pytestmark = pytest.mark.browser

ARGS = [
    "--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--disable-default-apps", "--disable-extensions", "--metrics-recording-only",
]
SECTIONS = ("verdict", "weights", "forces", "tracking", "scorecard", "provenance")


@pytest.fixture(scope="module")
def context():
    """A fresh Chromium profile; every non-file request is recorded and aborted."""
    executable = chromium_or_fail()
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory() as profile, sync_playwright() as pw:
        ctx = pw.chromium.launch_persistent_context(
            profile, executable_path=executable, headless=True, args=ARGS,
            viewport={"width": 1200, "height": 900}, offline=True,
        )

        def route(r):
            if r.request.url.startswith("file://"):
                r.continue_()
            else:
                r.abort()

        ctx.route("**/*", route)
        yield ctx
        ctx.close()


class _Watch:
    """Everything a page does that the report must not do."""

    def __init__(self, page):
        self.requests: list[str] = []
        self.errors: list[str] = []
        self.console: list[str] = []
        self.dialogs: list[str] = []
        page.on("request", lambda r: self.requests.append(r.url))
        page.on("pageerror", lambda e: self.errors.append(str(e)))
        page.on("console", lambda m: self.console.append(f"{m.type}: {m.text}")
                if m.type in ("error", "warning") else None)
        page.on("dialog", lambda d: (self.dialogs.append(d.message), d.dismiss()))


def _open(context, path: Path):
    page = context.new_page()
    watch = _Watch(page)
    page.goto(path.resolve().as_uri(), wait_until="load")
    return page, watch


def test_report_renders_without_errors_or_requests(context, tmp_path, example_report_data):
    path = write_html(tmp_path / "report.html", example_report_data)
    page, watch = _open(context, path)
    try:
        assert page.title() == example_report_data.title
        for section in SECTIONS:
            assert page.locator(f"section#{section}").is_visible(), section
        assert page.locator("section#verdict").inner_text().count("Regulates height") == 1
        svgs = page.locator("svg")
        assert svgs.count() == 3
        for i in range(3):
            box = svgs.nth(i).bounding_box()
            assert box is not None and box["width"] > 300 and box["height"] > 100, box
        rows = page.locator("section#weights tbody tr")
        assert rows.count() == len(example_report_data.weights)
        assert page.locator("section#scorecard td.fail").count() == 1
        assert watch.errors == [] and watch.console == []
        assert watch.requests == [path.resolve().as_uri()]
    finally:
        page.close()


def test_script_in_controller_name_is_shown_as_text(context, tmp_path, evil_report_data):
    path = write_html(tmp_path / "evil.html", evil_report_data)
    page, watch = _open(context, path)
    try:
        assert page.locator("#controller-name").inner_text() == EVIL
        assert page.title() == f"What {EVIL} optimises"
        assert page.locator("script").count() == 0
        assert EVIL in page.locator("section#weights table").inner_text()
        assert watch.dialogs == [] and watch.errors == []
        # positive control: the dialog listener does catch an alert when one runs
        page.evaluate("setTimeout(() => alert('control'), 0)")
        page.wait_for_timeout(200)
        assert watch.dialogs == ["control"]
    finally:
        page.close()


def test_watch_catches_an_external_reference_and_a_csp_violation(context, tmp_path):
    """Positive controls: the request and console watches see what they must see."""
    img = '<img src="http://192.0.2.1/x.png">'
    open_page = tmp_path / "external.html"
    open_page.write_text(f"<!DOCTYPE html><title>x</title>{img}")
    csp = "<meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'\">"
    locked = tmp_path / "locked.html"
    locked.write_text(f"<!DOCTYPE html><head>{csp}<title>x</title></head>{img}")
    page, watch = _open(context, open_page)
    page2, watch2 = _open(context, locked)
    try:
        page.wait_for_timeout(100)
        assert "http://192.0.2.1/x.png" in watch.requests
        # the watch records an attempt even when the CSP blocks it, and the block is an error
        assert "http://192.0.2.1/x.png" in watch2.requests
        assert any("Content Security Policy" in c for c in watch2.console), watch2.console
    finally:
        page.close()
        page2.close()


def _with_classes(data):
    import dataclasses

    from reports.data import ClassRow, ConfiguredRow

    classes = (ClassRow("Exact inverse KKT on 400 logged plans", 1.0, "survives with tracking "
                        "error 1.00x the original's", "13 of 13", "z, yaw", True),
               ClassRow("Discounted infinite-horizon LQR on the single-rigid-body model "
                        "(tau 0.173 s)", 0.916, "survives with tracking error 0.90x the "
                        "original's", "8 of 15", "z, x", True))
    configured = (ConfiguredRow("z", 0.766, 0.766, 0.7659, 0.7661, True),
                  ConfiguredRow("yaw", 0.153, 0.1531, 0.153, 0.1532, True),
                  ConfiguredRow("wx", 0.0, 0.0, 0.0, 4e-10, True))
    return dataclasses.replace(data, classes=classes, configured=configured,
                               configured_note="configured weights over their sum")


def test_classes_and_configured_sections_fit_a_420_px_screen(context, tmp_path,
                                                             example_report_data):
    """Issue 14: the page does not overflow at 420 px; the classes table and the
    configured-vs-recovered table and plot are there."""
    data = _with_classes(example_report_data)
    path = write_html(tmp_path / "report.html", data)
    page = context.new_page()
    page.set_viewport_size({"width": 420, "height": 900})
    try:
        page.goto(path.resolve().as_uri(), wait_until="load")
        assert page.locator("section#classes tbody tr").count() == 2
        assert "(leads)" in page.locator("section#classes tbody tr").first.inner_text()
        assert page.locator("section#configured tbody tr").count() == 3
        assert page.locator("section#configured svg").count() == 1
        width = page.evaluate("document.documentElement.scrollWidth")
        assert width <= 420, width
    finally:
        page.close()
