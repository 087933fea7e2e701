"""Frozen configuration dataclasses <-> TOML, with typed validation.

Controllers and estimators take frozen dataclasses. This module turns them into
TOML (``invopt config show NAME``) and reads TOML back into a dataclass
(``--config FILE.toml``), checking every key and value against the dataclass's
field types, so that a typo or a wrong value is reported with the key, what was
expected and what was found.

Supported field types: ``bool``, ``int``, ``float``, ``str``, ``tuple[float, ...]``
(and of ``int``/``str``), fixed-length tuples such as ``tuple[float, float, float]``,
``Literal[...]`` choices, ``X | None`` and nested frozen dataclasses (TOML tables). A
nested dataclass field whose metadata has :data:`FLAT` has its keys at its container's
level instead of in a table of its own.

Every config dataclass validates the same way: a method ``check(self) -> None`` that
raises :class:`~invopt.errors.ConfigError` naming the key, on its own fields and on any
value that depends on another of its sections (a rate against the control rate). A
section does not check its container's values, and a container does not call its
sections' checks: :func:`check` walks the tree and runs each one, and :func:`from_dict`
runs :func:`check` on what it builds.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, Literal, TypeVar, get_args, get_origin, get_type_hints

from invopt.errors import ConfigError

__all__ = ["FLAT", "MAX_TOML_BYTES", "check", "from_dict", "key_names", "load_toml",
           "read_toml", "to_dict", "to_toml", "value_at"]

T = TypeVar("T")
#: Largest TOML file read (config and mapping files are a few kilobytes).
MAX_TOML_BYTES = 1 << 20
#: Field metadata key of a section whose keys sit at its container's level in TOML,
#: :func:`to_dict` and :func:`from_dict` (and in error messages): the container *has* the
#: section, its files read as if it *were* it
#: (``dataclasses.field(default_factory=MPCConfig, metadata={FLAT: True})``).
FLAT = "invopt.config.flat"


def _is_flat(f: dataclasses.Field) -> bool:
    return bool(f.metadata.get(FLAT))


def key_names(cls: type) -> list[str]:
    """The keys of ``cls`` at its own level, in field order (a :data:`FLAT` section's
    keys in its place)."""
    out: list[str] = []
    hints = get_type_hints(cls)
    for f in dataclasses.fields(cls):
        out.extend(key_names(hints[f.name]) if _is_flat(f) else [f.name])
    return out


def value_at(config: Any, key: str) -> Any:
    """The value of the dotted TOML ``key`` (``"gait.period"``, ``"horizon"``) in
    ``config``, through :data:`FLAT` sections.

    Raises
    ------
    ConfigError
        If no such key exists.
    """
    obj = config
    for part in key.split("."):
        owner = _owner_of(obj, part) if dataclasses.is_dataclass(obj) else None
        if owner is None:
            raise ConfigError(f"unknown config key {key!r} for {type(config).__name__}",
                              key=key)
        obj = getattr(owner, part)
    return obj


def _owner_of(config: Any, name: str) -> Any:
    """The object holding the key ``name`` of ``config``: itself or a flat section."""
    for f in dataclasses.fields(config):
        if f.name == name and not _is_flat(f):
            return config
        if _is_flat(f):
            owner = _owner_of(getattr(config, f.name), name)
            if owner is not None:
                return owner
    return None


def check(config: Any) -> Any:
    """Run every check of ``config``: its own ``check()`` method, then each section's,
    depth first (module docstring); return ``config``.

    Raises
    ------
    ConfigError
        The first check that fails, naming the key.
    """
    own = getattr(type(config), "check", None)
    if callable(own):
        own(config)
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            check(value)
        elif isinstance(value, tuple):
            for item in value:
                if dataclasses.is_dataclass(item) and not isinstance(item, type):
                    check(item)
    return config


def to_dict(config: Any) -> dict[str, Any]:
    """Return a plain, TOML-ready dictionary of a (nested) config dataclass.

    ``None`` values are left out (TOML has no null); tuples become lists.
    """
    out: dict[str, Any] = {}
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if value is None:
            continue
        if _is_flat(f):
            out.update(to_dict(value))
        elif dataclasses.is_dataclass(value):
            out[f.name] = to_dict(value)
        elif isinstance(value, tuple):
            out[f.name] = [to_dict(v) if dataclasses.is_dataclass(v) else v for v in value]
        else:
            out[f.name] = value
    return out


def to_toml(config: Any) -> str:
    """TOML text of a config dataclass (the keys ``--config`` accepts)."""
    import tomli_w

    return tomli_w.dumps(to_dict(config))


def load_toml(path: str | Path, cls: type[T], base: T | None = None) -> T:
    """Read ``path`` into ``cls``; keys absent from the file keep ``base``'s values.

    Raises
    ------
    ConfigError
        If the file is missing or not TOML, or a key or value is invalid.
    """
    return from_dict(read_toml(path), cls, base=base)


def read_toml(path: str | Path, what: str = "config file") -> dict[str, Any]:
    """Parse a TOML file of at most :data:`MAX_TOML_BYTES` bytes.

    Raises
    ------
    ConfigError
        If the file is missing, too large, not UTF-8 text (a binary file), not TOML, or
        nested too deeply for the parser.
    """
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_TOML_BYTES:
            raise ConfigError(f"{what} {path} has {size} bytes; a TOML {what} is a few "
                              f"kilobytes (at most {MAX_TOML_BYTES} bytes): pass the right file")
        raw = path.read_bytes()
    except OSError as exc:
        raise ConfigError(
            f"cannot read {what} {path}: {exc.strerror}; pass an existing TOML file"
        ) from exc
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{what} {path} is not text (byte {exc.start} is not UTF-8: a "
                          "binary file?); pass a TOML file") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{what} {path} is not valid TOML: {exc}") from exc
    except RecursionError:
        raise ConfigError(f"{what} {path} nests arrays or tables too deeply for a config; "
                          "flatten it") from None


def from_dict(data: dict[str, Any], cls: type[T], base: T | None = None, prefix: str = "",
              validate: bool = True) -> T:
    """Build ``cls`` from ``data``, validating keys and values, then run :func:`check`.

    Parameters
    ----------
    data : dict
        Parsed TOML.
    cls : type
        A dataclass type.
    base : cls, optional
        Values for keys absent from ``data`` (default: ``cls()``).
    prefix : str
        Dotted key prefix used in error messages.
    validate : bool
        Run :func:`check` on the result (``False``: the caller checks it later, e.g. to
        name the sweep point it belongs to).
    """
    out = _build(data, cls, base, prefix)
    return check(out) if validate else out


def _build(data: dict[str, Any], cls: type[T], base: T | None, prefix: str) -> T:
    """:func:`from_dict` without the checks (of a whole tree: they run once, at the top)."""
    if not isinstance(data, dict):
        raise ConfigError(
            f"{prefix or 'config'}: expected a table, found {type(data).__name__}", key=prefix
        )
    base = cls() if base is None else base
    hints = get_type_hints(cls)
    names = key_names(cls)
    unknown = [k for k in data if k not in names]
    if unknown:
        key = prefix + unknown[0]
        raise ConfigError(
            f"unknown config key {key!r} for {cls.__name__}; valid keys: {', '.join(names)}",
            key=key,
        )
    section = {k: f.name for f in dataclasses.fields(cls) if _is_flat(f)
               for k in key_names(hints[f.name])}  # key of a flat section -> its field
    changes: dict[str, Any] = {}
    for name, value in data.items():  # in the file's order (the first bad key is named)
        owner = section.get(name)
        if owner is None:
            changes[name] = _coerce(value, hints[name], prefix + name, getattr(base, name))
        else:
            current = changes.get(owner, getattr(base, owner))
            changes[owner] = _build({name: value}, hints[owner], current, prefix)
    return dataclasses.replace(base, **changes)


_PLURAL = {float: "numbers", int: "integers", bool: "booleans", str: "strings"}


def _describe(tp: Any) -> str:
    if tp is float:
        return "a number"
    if tp is int:
        return "an integer"
    if tp is bool:
        return "true or false"
    if tp is str:
        return "a string"
    origin = get_origin(tp)
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in get_args(tp))
    if origin is tuple:
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return "a list of " + _PLURAL.get(args[0], _describe(args[0]))
        return f"a list of {len(args)} values ({', '.join(_describe(a) for a in args)})"
    if dataclasses.is_dataclass(tp):
        return f"a table of {tp.__name__} keys"
    return str(tp)


def _fail(key: str, tp: Any, value: Any) -> ConfigError:
    return ConfigError(f"config key {key!r}: expected {_describe(tp)}, found {value!r}", key=key)


def _coerce(value: Any, tp: Any, key: str, current: Any) -> Any:
    origin = get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in get_args(tp) if a is not type(None)]
        if len(args) == 1:
            return _coerce(value, args[0], key, current)
        for a in args:
            try:
                return _coerce(value, a, key, current)
            except ConfigError:
                continue
        raise _fail(key, tp, value)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise _fail(key, tp, value)
        return _build(value, tp, current if dataclasses.is_dataclass(current) else None,
                      key + ".")
    if origin is Literal:
        if value not in get_args(tp):
            raise _fail(key, tp, value)
        return value
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise _fail(key, tp, value)
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], f"{key}[{i}]", None) for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(
                f"config key {key!r}: expected {len(args)} values, found {len(value)}", key=key
            )
        return tuple(
            _coerce(v, a, f"{key}[{i}]", None)
            for i, (v, a) in enumerate(zip(value, args, strict=True))
        )
    if tp is bool:
        if not isinstance(value, bool):
            raise _fail(key, tp, value)
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise _fail(key, tp, value)
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise _fail(key, tp, value)
        if not math.isfinite(value):
            raise ConfigError(
                f"config key {key!r}: expected a finite number, found {value!r}", key=key
            )
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise _fail(key, tp, value)
        return value
    raise ConfigError(f"config key {key!r}: unsupported field type {tp}", key=key)
