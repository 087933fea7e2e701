"""The types of a log's metadata, checked when a log is read.

:class:`invopt.log.LogMeta` is stored as JSON in the Parquet schema; a file edited by
hand or written by another tool can hold anything there. :func:`parse_meta` parses that
JSON and checks every key against :data:`KEYS` (type, and range where one matters), so
that a wrong value is one :class:`~invopt.errors.LogSchemaError` naming the key, not a
``TypeError`` deep inside a fit.
"""

from __future__ import annotations

import json
import math
from typing import Any

from invopt.errors import LogSchemaError

__all__ = ["KEYS", "MAX_DEPTH", "parse_meta"]

#: Deepest nesting of lists and objects accepted in the metadata.
MAX_DEPTH = 64


def _number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _strings(v: Any) -> bool:
    return isinstance(v, list) and all(isinstance(x, str) and x for x in v)


def _numbers(n: int):
    return lambda v: isinstance(v, list) and len(v) == n and all(map(_number, v))


def _optional(test):
    return lambda v: v is None or test(v)


#: key -> (check, what is expected)
KEYS: dict[str, tuple[Any, str]] = {
    "robot": (lambda v: isinstance(v, str) and bool(v), "a robot name (a non-empty string)"),
    "joint_names": (lambda v: _strings(v) and bool(v), "a non-empty list of joint names"),
    "feet": (lambda v: _strings(v) and bool(v), "a non-empty list of foot names"),
    "controller": (lambda v: isinstance(v, str), "a controller name (a string)"),
    "controller_config": (lambda v: isinstance(v, dict), "an object of config keys"),
    "control_hz": (_optional(lambda v: _number(v) and v > 0), "a rate > 0 Hz or null"),
    "physics_hz": (_optional(lambda v: _number(v) and v > 0), "a rate > 0 Hz or null"),
    "seed": (_optional(lambda v: isinstance(v, int) and not isinstance(v, bool)),
             "an integer or null"),
    "source_format": (lambda v: isinstance(v, str), "a format name (a string)"),
    "mass": (_optional(lambda v: _number(v) and v > 0), "a mass > 0 kg or null"),
    "inertia_body": (_optional(_numbers(9)), "a list of 9 numbers (kg m^2) or null"),
    "com_offset_body": (_optional(_numbers(3)), "a list of 3 numbers (m) or null"),
    "commands_grf": (lambda v: isinstance(v, bool), "true or false"),
    "fall": (_optional(lambda v: isinstance(v, dict) and _number(v.get("t"))),
             "null or an object with a time 't' in s"),
    "invopt_version": (lambda v: isinstance(v, str), "a version string"),
    "extra": (lambda v: isinstance(v, dict), "an object"),
}


#: keys a system log (``state_names`` given: no floating base) may leave empty
SYSTEM_KEYS = ("joint_names", "feet")


def _depth(obj: Any, limit: int) -> int:
    """Nesting depth of lists and objects, counted up to ``limit + 1`` (iteratively)."""
    deepest, stack = 0, [(obj, 0)]
    while stack:
        item, d = stack.pop()
        if isinstance(item, dict | list):
            d += 1
            deepest = max(deepest, d)
            if d > limit:
                return d
            stack.extend((v, d) for v in (item.values() if isinstance(item, dict) else item))
    return deepest


def parse_meta(text: str | bytes, version: int) -> dict[str, Any]:
    """The metadata object of ``text``, every known key checked.

    Parameters
    ----------
    text : str or bytes
        The JSON stored in the log.
    version : int
        The schema version this toolkit reads.

    Raises
    ------
    LogSchemaError
        On invalid JSON, nesting deeper than :data:`MAX_DEPTH`, a missing ``robot`` or
        ``joint_names``, a value of the wrong type, or another schema version; the
        message names the key and what was expected.
    """
    try:
        data = json.loads(text)
    except RecursionError:
        raise LogSchemaError(f"log metadata nest lists or objects deeper than {MAX_DEPTH} "
                             "levels; rewrite the file with Log.write", column="invopt") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise LogSchemaError(f"log metadata is not valid JSON ({exc}); rewrite the file with "
                             "Log.write", column="invopt") from None
    if not isinstance(data, dict):
        raise LogSchemaError("log metadata must be a JSON object", column="invopt")
    for key in ("robot", "joint_names"):
        if key not in data:
            raise LogSchemaError(f"log metadata lacks {key!r}; add it (see datasets/README.md)",
                                 column=key)
    _check_version(data.get("schema_version", version), version)
    system = _strings(data.get("state_names")) and bool(data.get("state_names"))
    for key, value in data.items():
        if _depth(value, MAX_DEPTH) > MAX_DEPTH:
            raise LogSchemaError(f"log metadata {key!r} nests lists or objects deeper than "
                                 f"{MAX_DEPTH} levels; store it flatter", column=key)
        if key in SYSTEM_KEYS and system and _strings(value):
            continue  # a plain linear system's log has no joints and no feet
        if key in KEYS and not KEYS[key][0](value):
            shown = json.dumps(value)
            shown = shown if len(shown) <= 60 else shown[:57] + "..."
            raise LogSchemaError(f"log metadata {key!r}: expected {KEYS[key][1]}, found "
                                 f"{shown}; fix the key (see datasets/README.md)", column=key)
    return data


def _check_version(found: Any, version: int) -> None:
    if isinstance(found, int) and not isinstance(found, bool):
        if found != version:
            raise LogSchemaError(
                f"log schema version {found} is not supported (this invopt reads version "
                f"{version}); re-import or re-simulate the log with this version",
                column="schema_version")
        return
    raise LogSchemaError(
        f"log metadata 'schema_version': expected the integer {version}, found "
        f"{json.dumps(found)} ({type(found).__name__}); write it as a number",
        column="schema_version")
