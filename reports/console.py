"""The verdict as a plain-text console table (what ``invopt score`` prints last).

Plain text, no dependency: the verdict sentences wrapped to the terminal
width, the weights with their intervals, and the scorecard. Control characters
in user text (a controller name carrying a terminal escape sequence) are shown
escaped, never sent to the terminal.
"""

from __future__ import annotations

import math
import shutil
import textwrap
from collections.abc import Sequence

from reports.data import ClassRow, ConfiguredRow, ReportData, ScoreEntry, Weight

__all__ = ["render_console"]


def _clean(text: str) -> str:
    """Printable text: control characters become ``\\x..`` escapes."""
    return "".join(
        ch if ch.isprintable() else ch.encode("unicode_escape").decode("ascii")
        for ch in str(text)
    )


def _fmt(value: float | int | str | None, digits: int = 3) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool) or isinstance(value, str):
        return _clean(str(value))
    if isinstance(value, int):
        return str(value)
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return f"{value:.{digits}g}"


def _table(
    header: Sequence[str], rows: Sequence[Sequence[str]], width: int, wrap: int = -1
) -> list[str]:
    """Columns padded to their widest cell; column ``wrap`` wraps so lines fit ``width``."""
    ncol = len(header)
    wrap %= ncol
    widths = [max([len(h)] + [len(r[i]) for r in rows]) for i, h in enumerate(header)]
    fixed = sum(w for i, w in enumerate(widths) if i != wrap) + 2 * (ncol - 1)
    widths[wrap] = max(8, min(widths[wrap], width - fixed))

    def line(cells: Sequence[str]) -> str:
        return "  ".join(c.ljust(w) for c, w in zip(cells, widths, strict=True)).rstrip()

    out = [line(header), "  ".join("-" * w for w in widths)]
    for row in rows:
        parts = textwrap.wrap(row[wrap], widths[wrap]) or [""]
        for k, part in enumerate(parts):
            cells = [c if k == 0 else "" for c in row]
            cells[wrap] = part
            out.append(line(cells))
    return out


def _weight_rows(weights: Sequence[Weight]) -> list[list[str]]:
    rows = []
    for w in weights:
        interval = (
            "not computed" if w.low is None else f"[{_fmt(w.low)}, {_fmt(w.high)}]"
        )
        rows.append([_clean(w.term), "H_X" if w.group == "state" else "H_F", _fmt(w.value),
                     interval, "yes" if w.identified else "no"])
    return rows


def _class_rows(classes: Sequence[ClassRow]) -> list[list[str]]:
    return [[_clean(c.name) + (" (leads)" if i == 0 else ""), _fmt(c.r2_heldout, 4),
             _clean(c.closed_loop), c.identified] for i, c in enumerate(classes)]


def _configured_rows(rows: Sequence[ConfiguredRow]) -> list[list[str]]:
    out = []
    for r in rows:
        interval = "not computed" if r.low is None else f"[{_fmt(r.low)}, {_fmt(r.high)}]"
        err = "-" if r.error is None else f"{100 * r.error:+.2f} %"
        out.append([_clean(r.term), _fmt(r.configured), _fmt(r.recovered), interval, err,
                    "yes" if r.identified else "no"])
    return out


def _score_rows(entries: Sequence[ScoreEntry]) -> list[list[str]]:
    rows = []
    for s in entries:
        value = _fmt(s.value, 4)
        if s.value is not None and s.unit:
            value = f"{value} {_clean(s.unit)}"
        result = {True: "pass", False: "FAIL", None: "-"}[s.passed]
        rows.append([_clean(s.criterion), value, result, _clean(s.method)])
    return rows


#: Provenance keys the console shows (the HTML report shows all), in this order.
PROVENANCE_KEYS = (
    ("file", "file"), ("robot", "robot"), ("controller", "controller"),
    ("source_format", "log format"), ("seed", "seed"), ("control_hz", "control rate (Hz)"),
    ("samples", "samples"), ("duration_s", "duration (s)"), ("invopt_version", "invopt"),
    ("method", "method"), ("n_solves", "solves"), ("source", "inputs"),
    ("horizon", "horizon (steps)"), ("horizon_s", "horizon (s)"),
    ("force_source", "forces from"), ("command_source", "commands from"),
)


def _score_cards(rows: Sequence[Sequence[str]], width: int) -> list[str]:
    """Each entry as a line of criterion, value and result (columns aligned), then how it
    was measured, wrapped to the full width below it (a column beside the others left
    17 characters for the text)."""
    header = ("criterion", "value", "result")
    widths = [max([len(h)] + [len(r[i]) for r in rows]) for i, h in enumerate(header)]

    def line(cells: Sequence[str]) -> str:
        return "  ".join(c.ljust(w) for c, w in zip(cells, widths, strict=True)).rstrip()

    out = [line(header), "-" * min(width, sum(widths) + 4)]
    for row in rows:
        out.append(line(row[:3]))
        out.extend(textwrap.wrap(row[3], width, initial_indent="    ",
                                 subsequent_indent="    "))
    return out


def _provenance_lines(data: ReportData, width: int) -> list[str]:
    if data.provenance is None:
        return []
    meta = data.provenance.metadata
    parts = [f"{label} {_fmt(meta[key]) if isinstance(meta[key], float) else _clean(meta[key])}"
             for key, label in PROVENANCE_KEYS
             if key in meta and meta[key] is not None and not isinstance(meta[key], dict | list)]
    machine = meta.get("extra", {}).get("machine") if isinstance(meta.get("extra"), dict) else None
    if isinstance(machine, dict) and machine.get("cpu"):
        parts.append(f"machine {_clean(machine['cpu'])} ({_clean(machine.get('cpus'))} CPUs)")
    if data.provenance.generated:
        parts.append(f"report generated {_clean(data.provenance.generated)}")
    if not parts:
        return []
    return ["", "Provenance", *textwrap.wrap("; ".join(parts), width, initial_indent="  ",
                                             subsequent_indent="  ")]


def render_console(data: ReportData, width: int | None = None) -> str:
    """The verdict, weights and scorecard of ``data`` as plain text.

    Parameters
    ----------
    data : ReportData
        What to show.
    width : int, optional
        Line width (default: the terminal's, at least 60 columns).

    Returns
    -------
    str
        Lines joined by newlines, ending with a newline.
    """
    if width is None:
        width = shutil.get_terminal_size((100, 24)).columns
    width = max(60, width)
    lines = [_clean(data.title), "=" * min(width, max(len(_clean(data.title)), 20))]
    lines.append(f"controller: {_clean(data.controller)}")
    from reports.html import command_text

    command = command_text(data.tracking)
    if command:
        lines.extend(textwrap.wrap(f"commanded: {_clean(command)}", width))
    described = f"{data.model} model; reward class {_clean(data.reward_class)}"
    if data.classes:  # the verdict leads with the best-supported class, maybe another one
        lines.extend(textwrap.wrap(f"leading class: {_clean(data.classes[0].name)}", width))
        lines.extend(textwrap.wrap(f"weights table, tau and r2 below: {described}", width))
    else:
        lines.extend(textwrap.wrap(f"relative to: {described}", width))
    lines.append("")
    lines.append("Verdict")
    for sentence in data.verdict or ("no verdict was given",):
        lines.extend(textwrap.wrap(_clean(sentence), width, initial_indent="  ",
                                   subsequent_indent="  "))
    facts = [f"tau = {_fmt(data.tau)} s" if data.tau is not None else "tau: not fitted",
             f"r2 = {_fmt(data.r2)}" if data.r2 is not None else "r2: not computed",
             f"{sum(w.identified for w in data.weights)} of {len(data.weights)} "
             "weights identified"]
    lines.extend(textwrap.wrap(("weights table's class: " if data.classes else "")
                               + "; ".join(facts), width, initial_indent="  ",
                               subsequent_indent="  "))
    if data.classes:
        lines.append("")
        lines.append("Classes (ranked by held-out force prediction and closed-loop reproduction)")
        lines.extend(_table(["class", "held-out r2", "closed loop", "identified"],
                            _class_rows(data.classes), width, wrap=0))
    if data.configured:
        lines.append("")
        lines.extend(textwrap.wrap("Configured vs recovered: "
                                   + _clean(data.configured_note), width))
        lines.extend(_table(["term", "configured", "recovered", "interval", "error",
                             "identified"], _configured_rows(data.configured), width, wrap=0))
    if data.weights:
        lines.append("")
        of = f" of the {described}" if data.classes else ""
        lines.extend(textwrap.wrap(f"Weights{of} (normalisation: {_clean(data.normalisation)})",
                                   width))
        lines.extend(_table(["term", "matrix", "weight", "interval", "identified"],
                            _weight_rows(data.weights), width, wrap=0))
    if data.scorecard:
        lines.append("")
        lines.append("Scorecard")
        lines.extend(_score_cards(_score_rows(data.scorecard), width))
    lines.extend(_provenance_lines(data, width))
    return "\n".join(lines) + "\n"
