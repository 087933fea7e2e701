"""Commented TOML of a controller config (``invopt config show NAME``).

Every key is preceded by a comment with its meaning, taken from the ``Attributes``
section of its config class's numpydoc docstring (the one place where it is written);
array entries whose components have names (the MPC's ``state_weights``, gains per leg
joint or per axis) get one entry per line with its name and unit (:data:`ELEMENTS`).
Keys without a value (``None``: the default applies) are shown commented out. The text
parses back (``tomllib``) to :func:`invopt.config.to_dict` of the config.
"""

from __future__ import annotations

import dataclasses
import re
import textwrap
from typing import Any

from invopt.config import FLAT

__all__ = ["ELEMENTS", "commented_toml", "field_docs"]

_XYZ = ("x", "y", "z")
_LEG = ("hip (ab/ad)", "thigh (hip)", "calf (knee)")


def _state_weights() -> tuple[tuple[str, str], ...]:
    from invopt.mpc_qp import STATE_NAMES

    units = ("rad",) * 3 + ("m",) * 3 + ("rad/s",) * 3 + ("m/s",) * 3
    return tuple((f"{n} (error in {u})", f"per {u}^2" if "/" not in u else f"per ({u})^2")
                 for n, u in
                 zip(STATE_NAMES, units, strict=True))


def _axes(unit: str) -> tuple[tuple[str, str], ...]:
    return tuple((a, unit) for a in _XYZ)


def _joints(unit: str) -> tuple[tuple[str, str], ...]:
    return tuple((j, unit) for j in _LEG)


#: (config class name, key) -> per-entry (name, unit), or a callable giving them.
ELEMENTS: dict[tuple[str, str], Any] = {
    ("MPCConfig", "state_weights"): _state_weights,
    ("SwingConfig", "kp"): _axes("N/m"),
    ("SwingConfig", "kd"): _axes("N s/m"),
    ("SwingConfig", "stance_kd"): _axes("N s/m"),
    ("JointPDConfig", "kp"): _joints("N m/rad"),
    ("JointPDConfig", "kd"): _joints("N m s/rad"),
    ("JointPDConfig", "stand_q"): _joints("rad"),
    ("ImpedanceConfig", "kp_cart"): _axes("N/m"),
    ("ImpedanceConfig", "kd_cart"): _axes("N s/m"),
    ("ImpedanceConfig", "kp_joint"): _joints("N m/rad"),
    ("ImpedanceConfig", "kd_joint"): _joints("N m s/rad"),
}
_ROWS = {("CommandConfig", "schedule"): "rows [t_start (s), vx (m/s), vy (m/s), yaw_rate (rad/s)]"}


def _plain(text: str) -> str:
    """Docstring text without reStructuredText markup."""
    text = re.sub(r":(?:math|data|class|func|meth|mod|attr):`~?([^`]*)`", r"\1", text)
    text = text.replace("``", "").replace("\\\\", "\\")
    text = re.sub(r"\\lVert\s*|\s*\\rVert", "|", text)
    text = re.sub(r"\\(alpha|beta|omega|tau|phi|mu|Delta|Sigma|cdot)\b\s?", r"\1 ", text)
    return " ".join(text.replace("{", "").replace("}", "").split())


def field_docs(cls: type) -> dict[str, str]:
    """Key -> meaning, from the ``Attributes`` section of ``cls``'s docstring and those of
    its bases (``kp, kd : type`` lines document several keys)."""
    out: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        doc = klass.__dict__.get("__doc__") or ""
        if "Attributes" not in doc:
            continue
        section = textwrap.dedent(doc.split("Attributes", 1)[1].split("\n", 2)[2])
        section = re.split(r"\n\S[^\n]*\n-{3,}", section)[0]  # up to the next section
        for head, body in re.findall(r"^(\S[^\n]*)\n((?:[ \t]+[^\n]*\n?|\n)*)", section, re.M):
            names = [n.strip() for n in head.split(":", 1)[0].split(",")]
            text = _plain(body)
            for name in names:
                if name.isidentifier():
                    out[name] = text
    return out


def _first_sentence(text: str) -> str:
    m = re.search(r"(?<=[a-z0-9)\]])\. (?=[A-Z(])", text)
    return text if m is None else text[: m.start() + 1]


def _value(value: Any) -> str:
    import tomli_w

    return tomli_w.dumps({"v": value}).split("=", 1)[1].strip()


def _comment(text: str, indent: str = "") -> list[str]:
    return [indent + "# " + line for line in textwrap.wrap(text, 86 - len(indent))] or []


def _labels(cls: type, key: str) -> Any:
    for klass in cls.__mro__:
        spec = ELEMENTS.get((klass.__name__, key))
        if spec is not None:
            return spec() if callable(spec) else spec
    return None


def _array(key: str, values: tuple, labels: Any) -> list[str]:
    if labels is None or len(labels) != len(values):
        return [f"{key} = {_value(list(values))}"]
    lines = [f"{key} = ["]
    for v, (name, unit) in zip(values, labels, strict=True):
        lines.append(f"    {_value(v)},  # {name}, {unit}")
    return [*lines, "]"]


def _keys(config: Any) -> tuple[list[str], list[tuple[str, Any]]]:
    """Lines of the plain keys of ``config`` and its sub-tables (name, config)."""
    cls = type(config)
    docs = field_docs(cls)
    lines: list[str] = []
    tables = []
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if f.metadata.get(FLAT):  # a section whose keys are its container's own
            sub_lines, sub_tables = _keys(value)
            lines += sub_lines
            tables += sub_tables
            continue
        if dataclasses.is_dataclass(value):
            tables.append((f.name, value))
            continue
        meaning = _first_sentence(docs.get(f.name, ""))
        rows = next((d for k, d in _ROWS.items() if k[1] == f.name and
                     k[0] in [c.__name__ for c in cls.__mro__]), None)
        lines += _comment(meaning + (f" ({rows})" if rows else ""))
        if value is None:
            lines.append(f"# {f.name} is not set (the default above applies); set it to "
                         "override")
        elif isinstance(value, tuple):
            lines += _array(f.name, value, _labels(cls, f.name))
        else:
            lines.append(f"{f.name} = {_value(value)}")
    return lines, tables


def commented_toml(config: Any, title: str = "") -> str:
    """TOML text of ``config`` with every key's meaning (module docstring)."""
    out = _comment(title) + ([""] if title else [])
    stack: list[tuple[str, Any]] = [("", config)]
    while stack:
        prefix, cfg = stack.pop(0)
        lines, tables = _keys(cfg)
        if prefix:
            doc = _first_sentence(_plain((type(cfg).__doc__ or "").split("\n\n")[0]))
            out += ["", *_comment(doc), f"[{prefix}]"]
        out += lines
        stack = [(f"{prefix}.{name}" if prefix else name, sub) for name, sub in tables] + stack
    return "\n".join(out) + "\n"
