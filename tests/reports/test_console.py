"""The console table: the verdict, weights and scorecard as plain text."""

from __future__ import annotations

import dataclasses

from reports.console import render_console
from reports.data import ScoreEntry, Weight


def test_table_lists_verdict_weights_and_scorecard(example_report_data):
    text = render_console(example_report_data, width=100)
    assert "controller: mpc" in text
    assert "commanded: forward velocity 0.5 m/s, height 0.3 m" in text  # the tracking's
    assert "relative to: single rigid body model; reward class diagonal H_X, H_F" in text
    assert "Regulates height and yaw" in text
    assert "tau = 0.42 s; r2 = 0.91; 4 of 5 weights identified" in text
    rows = {line.split()[0]: line.split() for line in text.splitlines() if line.strip()}
    assert rows["height"][1:4] == ["H_X", "1", "[0.8,"]
    assert rows["roll"][-1] == "no" and "inf]" in rows["roll"]
    assert rows["force"][1] == "H_F"
    optimality = next(line for line in text.splitlines() if line.startswith("optimality"))
    assert "FAIL" in optimality
    adaptability = next(line for line in text.splitlines() if line.startswith("adaptability"))
    assert adaptability.split()[1:3] == ["-", "-"]
    assert "0.12 ms" in text


def test_lines_fit_the_width_and_long_methods_wrap(example_report_data):
    long = ScoreEntry("efficiency", 0.5, "ms", "word " * 40, True)
    data = dataclasses.replace(example_report_data, scorecard=(long,))
    for width in (60, 80, 120):
        text = render_console(data, width=width)
        assert max(len(line) for line in text.splitlines()) <= width
    lines = render_console(data, width=60).splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("efficiency"))
    assert lines[start].split() == ["efficiency", "0.5", "ms", "pass"]
    # how it was measured: below its entry, indented, over the full width
    assert lines[start + 1].startswith("    word") and lines[start + 2].startswith("    word")
    assert len(lines[start + 1]) > 50
    assert sum(line.count("word") for line in lines) == 40


def test_control_characters_in_user_text_are_shown_escaped(example_report_data):
    data = dataclasses.replace(
        example_report_data, controller="mpc\x1b[2J", title="x\x07",
        weights=(Weight("h\teight", 1.0),), verdict=("ok\x1b]0;pwned\x07",))
    text = render_console(data)
    assert "\x1b" not in text and "\x07" not in text and "\t" not in text
    assert "controller: mpc\\x1b[2J" in text and "ok\\x1b]0;pwned\\x07" in text


def test_missing_numbers_say_so(example_report_data):
    data = dataclasses.replace(example_report_data, tau=None, r2=None, weights=(),
                               scorecard=(), verdict=())
    text = render_console(data)
    assert "tau: not fitted; r2: not computed; 0 of 0 weights identified" in text
    assert "no verdict was given" in text
    assert "Scorecard" not in text and "Weights" not in text


def test_long_weight_terms_wrap_in_their_own_column(example_report_data):
    term = "angular velocity about the yaw axis " * 2
    data = dataclasses.replace(example_report_data, weights=(Weight(term, 1.0),))
    lines = render_console(data, width=60).splitlines()
    assert max(len(line) for line in lines) <= 60
    first = next(i for i, line in enumerate(lines) if line.startswith("angular"))
    assert lines[first].endswith("H_X     1       not computed  yes")
    end = lines.index("", first)
    head = lines[first].split("H_X")[0]
    assert " ".join([head, *lines[first + 1 : end]]).split() == term.split()
