"""The HTML report (without a browser): structure, escaping, self-containment, speed."""

from __future__ import annotations

import dataclasses
import html.parser
import re
from pathlib import Path

import pytest
from conftest import EVIL, chromium_or_fail, make_report_data, make_trot_log

from reports.html import render_html, write_html

SECTIONS = ("verdict", "weights", "forces", "tracking", "scorecard", "provenance")


class _Collector(html.parser.HTMLParser):
    """Tags, ids, attributes and the text of an HTML page (stdlib parser)."""

    def __init__(self) -> None:
        super().__init__()
        self.tags: list[str] = []
        self.ids: list[str] = []
        self.attrs: list[tuple[str, str]] = []
        self.text: list[str] = []
        self._stack: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        self.attrs.extend((k, v or "") for k, v in attrs)
        self.ids.extend(v for k, v in attrs if k == "id" and v)

    def handle_data(self, data):
        self.text.append(data)


def _parse(text: str) -> _Collector:
    c = _Collector()
    c.feed(text)
    return c


def test_page_has_every_section_and_the_numbers(example_report_data):
    page = _parse(render_html(example_report_data))
    assert all(s in page.ids for s in SECTIONS)
    text = " ".join(page.text)
    assert "Regulates height and yaw" in text and "single rigid body" in text
    assert "diagonal H_X, H_F; tau fitted" in text and "height weight = 1" in text
    assert "0.42 s" in text and "[0.8, 1.3]" in text and "[0, ∞]" in text
    assert "4 of 5" in text and "relative return gap to the Q-gradient controller" in text
    assert page.tags.count("svg") == 3 and "script" not in page.tags


def test_user_text_is_escaped_everywhere(evil_report_data):
    text = render_html(evil_report_data)
    assert "<script" not in text
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in text
    page = _parse(text)
    assert "script" not in page.tags
    assert EVIL in "".join(page.text)  # shown as text


def test_page_references_nothing_outside_itself(example_report_data):
    text = render_html(example_report_data)
    page = _parse(text)
    for key, value in page.attrs:
        if key in ("src", "href", "xlink:href", "action", "data"):
            assert value.startswith("#"), (key, value)
    assert "url(" not in text.replace("url(#", "")
    assert "@import" not in text and "<link" not in text
    csp = "default-src 'none'; style-src 'unsafe-inline'"
    assert f'content="{csp}"' in text


def test_sections_without_series_or_provenance_are_left_out_or_say_so(example_report_data):
    bare = dataclasses.replace(example_report_data, forces=(), tracking=(), provenance=None,
                               scorecard=(), verdict=(), tau=None, r2=None, weights=())
    page = _parse(render_html(bare))
    assert "forces" not in page.ids and "tracking" not in page.ids
    text = " ".join(page.text)
    assert "No provenance was recorded." in text and "No scorecard entries." in text
    assert "No verdict was given." in text and "not measured" in text
    assert "No weights were fitted." in text and "0 of 0" in text and "<svg" not in text


def test_write_is_atomic_and_leaves_no_temporary_file(tmp_path: Path, example_report_data):
    path = write_html(tmp_path / "out" / "report.html", example_report_data)
    assert path.read_text(encoding="utf-8") == render_html(example_report_data)  # deterministic
    assert sorted(p.name for p in path.parent.iterdir()) == ["report.html"]


def test_a_write_that_fails_half_way_keeps_the_previous_report(tmp_path: Path,
                                                               example_report_data):
    """The disk fills up in the middle of the new report (a file-size limit, the kernel's
    EFBIG after the bytes below it are written): the previous report stays whole and no
    temporary file is left. A plain ``path.write_text`` leaves half a page."""
    import errno
    import resource
    import signal

    path = write_html(tmp_path / "report.html", example_report_data)
    before = path.read_bytes()
    new = dataclasses.replace(example_report_data, title="new " * 5000)  # 20 kB more
    limit = len(before) + 4096  # past the old report's end, inside the new one
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    handler = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # EFBIG, not a signal
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, hard))
    try:
        with pytest.raises(OSError) as exc:
            write_html(path, new)
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))
        signal.signal(signal.SIGXFSZ, handler)
    assert exc.value.errno == errno.EFBIG
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.html"]


def test_ten_seconds_at_500_hz_render_decimated():
    """5000 samples per line are decimated to at most ``MAX_POINTS`` points per polyline
    (the render time is measured by bench/report_render.py, target < 2 s)."""
    from reports.figures import MAX_POINTS

    log = make_trot_log(duration=10.0, hz=500.0)
    text = render_html(make_report_data(log))
    paths = re.findall(r'<path[^>]* d="(M[^"]*)"', text)
    points = [len(re.findall(r"[ML] ", d)) for d in paths]  # moveto and lineto commands
    assert len(paths) > 10 and max(points) <= MAX_POINTS < 5000
    assert len(text) < 1_000_000


def test_browser_tests_fail_with_the_install_command_when_chromium_is_missing(tmp_path):
    with pytest.raises(pytest.fail.Exception, match=r"apt-get install -y chromium.*not browser"):
        chromium_or_fail(str(tmp_path / "no-chromium"))


def test_the_page_is_the_same_whether_its_forces_figure_is_drawn_in_a_child(
        example_report_data):
    """render_html draws the forces figure in a forked child where it can; with a second
    thread running (no fork) it draws it itself: the same page, byte for byte."""
    import threading

    from invopt.parallel import fork_safe

    assert example_report_data.forces
    forked = render_html(example_report_data) if fork_safe() else None
    stop = threading.Event()
    other = threading.Thread(target=stop.wait)
    other.start()
    try:
        alone = render_html(example_report_data)
    finally:
        stop.set()
        other.join()
    if forked is None:  # this process could not fork: compare two in-process pages
        forked = render_html(example_report_data)
    assert forked == alone
