"""The search space and objective of ``invopt tune``: parsed and validated before anything runs.

A *parameter* is a key of ``invopt config show NAME`` (nested keys with dots, as
``invopt sweep --grid``) and a range:

=====================  =====================================================
``KEY=LOW:HIGH``       uniform in [LOW, HIGH] (integers for an integer key)
``KEY=log:LOW:HIGH``   log-uniform (LOW > 0)
``KEY=A|B|C``          one of the TOML values A, B, C (``true|false``, ``trot|walk``)
``KEY=xLOW:HIGH``      an array key (``state_weights``, ``swing.kp``): each element times
                       its own log-uniform factor in [LOW, HIGH] (zeros stay zero)
=====================  =====================================================

The *objective* (minimised, averaged over the runs of a trial) puts survival first:

.. math::

    J = w_s\\, (1 - \\tfrac12 p)\\,[\\text{fell or not crossed}] + w_t\\, e_v + w_c\\,
        \\min(\\mathrm{CoT}, 5) + w_\\tau\\, \\hat\\tau ,

with :math:`p` the share of the way across the feature the run got, :math:`e_v` the mean
velocity error (m/s), :math:`\\mathrm{CoT} = \\int \\sum_j |\\tau_j \\dot q_j|\\,dt / (m g
\\Delta x)` the cost of transport and :math:`\\hat\\tau` the peak torque over the limit; the
weights are the user's (``survival=10, tracking=1, cot=0.1, torque=0.1`` by default).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping, Sequence
from typing import Any, Literal

from invopt.errors import ConfigError

__all__ = ["DEFAULT_OBJECTIVE", "DEFAULT_SPACES", "Objective", "Param", "apply_params",
           "parse_objective", "parse_params", "suggest"]

Kind = Literal["float", "int", "log", "choice", "scale"]


@dataclasses.dataclass(frozen=True)
class Param:
    """One tuned key: ``kind``, bounds (``low``, ``high``), ``choices`` (a choice) and
    ``size`` (the elements of an array key, for ``scale``)."""

    key: str
    kind: Kind
    low: float = 0.0
    high: float = 0.0
    choices: tuple[Any, ...] = ()
    size: int = 0

    def text(self) -> str:
        """The parameter as given on the command line."""
        if self.kind == "choice":
            words = [str(c).lower() if isinstance(c, bool) else str(c) for c in self.choices]
            return f"{self.key}={'|'.join(words)}"
        prefix = {"log": "log:", "scale": "x"}.get(self.kind, "")
        return f"{self.key}={prefix}{self.low:g}:{self.high:g}"


@dataclasses.dataclass(frozen=True)
class Objective:
    """Weights of the objective (module docstring)."""

    survival: float = 10.0
    tracking: float = 1.0
    cot: float = 0.1
    torque: float = 0.1


DEFAULT_OBJECTIVE = Objective()
_LOCOMOTION = ("perception.enabled=true|false", "swing.feedforward=true|false",
               "swing.height=0.06:0.2", "swing.lift=0:0.4", "swing.kp=x0.5:8",
               "state_weights=x0.2:5", "force_weight=x0.2:5")
#: The space tuned when no ``--param`` is given, per controller.
DEFAULT_SPACES: Mapping[str, tuple[str, ...]] = {
    "mpc": (*_LOCOMOTION, "gait.period=0.26:0.5", "iterations_between_mpc=10:25"),
    "leg-utility": (*_LOCOMOTION, "leg_utility.swing_time=0.1:0.25",
                    "leg_utility.threshold=0.1:0.5"),
}


def _value(config: Any, key: str) -> Any:
    """The current value of dotted ``key`` in ``config`` (its TOML key: the MPC's keys of a
    locomotion config are top-level), or :class:`ConfigError`."""
    from invopt.config import key_names, value_at

    obj: Any = config
    for i, part in enumerate(key.split(".")):
        names = key_names(type(obj)) if dataclasses.is_dataclass(obj) else []
        if part not in names:
            where = ".".join(key.split(".")[:i]) or "the config"
            raise ConfigError(f"tune key {key!r} is not in the controller's config (see `invopt "
                              f"config show`); valid keys of {where}: {', '.join(names)}", key=key)
        obj = value_at(obj, part)
    return obj


def _number(text: str, key: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise ConfigError(f"--param {key}: expected finite numbers in LOW:HIGH, found {text!r}",
                          key=key)
    return value


def _param(item: str, config: Any) -> Param:
    key, sep, rng = item.partition("=")
    key, rng = key.strip(), rng.strip()
    if not sep or not key or not rng:
        raise ConfigError(f"--param: expected KEY=LOW:HIGH, KEY=log:LOW:HIGH, KEY=A|B or "
                          f"KEY=xLOW:HIGH, found {item!r}", key="param")
    current = _value(config, key)
    if "|" in rng:
        choices = tuple(_toml_value(c.strip(), key) for c in rng.split("|"))
        return Param(key, "choice", choices=choices)
    kind: Kind = "float"
    if rng.startswith("log:"):
        kind, rng = "log", rng[4:]
    elif rng.startswith("x"):
        kind, rng = "scale", rng[1:]
    lo_text, colon, hi_text = rng.partition(":")
    if not colon:
        raise ConfigError(f"--param {key}: expected LOW:HIGH, found {rng!r}", key=key)
    lo, hi = _number(lo_text, key), _number(hi_text, key)
    if not lo < hi:
        raise ConfigError(f"--param {key}: expected LOW < HIGH, found {lo:g}:{hi:g}", key=key)
    if isinstance(current, tuple | list):
        if kind != "scale":
            raise ConfigError(f"--param {key}: an array key takes factors, xLOW:HIGH (e.g. "
                              f"{key}=x0.2:5), found {item!r}", key=key)
        if lo <= 0:
            raise ConfigError(f"--param {key}: expected factors > 0, found {lo:g}", key=key)
        return Param(key, "scale", lo, hi, size=len(current))
    if kind == "scale":
        if not (isinstance(current, int | float) and not isinstance(current, bool)):
            raise ConfigError(f"--param {key}: x factors need a numeric key, found "
                              f"{current!r}", key=key)
        if lo <= 0:
            raise ConfigError(f"--param {key}: expected factors > 0, found {lo:g}", key=key)
        return Param(key, "scale", lo, hi, size=0)
    if isinstance(current, bool) or not isinstance(current, int | float):
        raise ConfigError(f"--param {key}: a range needs a numeric key, found {current!r}; "
                          "give choices A|B instead", key=key)
    if kind == "log" and lo <= 0:
        raise ConfigError(f"--param {key}: log:LOW:HIGH needs LOW > 0, found {lo:g}", key=key)
    if isinstance(current, int) and kind == "float":
        kind = "int"
    return Param(key, kind, lo, hi)


def _toml_value(text: str, key: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        if text.replace("_", "").replace("-", "").isalnum():
            return text  # a bare word: a string (gait names)
        raise ConfigError(f"--param {key}: cannot read the choice {text!r}; give TOML values "
                          "such as true|false or trot|walk", key=key) from None


def parse_params(items: Sequence[str], config: Any, controller: str) -> tuple[Param, ...]:
    """The tuned parameters (the controller's default space when ``items`` is empty), each
    checked against ``config`` and tried at its bounds (so a bad value fails now).

    Raises
    ------
    ConfigError
        On a malformed item, a key not in the config, a repeated key, a bad range or a
        bound the config refuses.
    """
    if not items:
        if controller not in DEFAULT_SPACES:
            raise ConfigError(f"controller {controller!r} has no default tune space; give the "
                              "keys to tune with --param KEY=LOW:HIGH", key="param")
        items = DEFAULT_SPACES[controller]
    params, seen = [], set()
    for item in items:
        p = _param(item, config)
        if p.key in seen:
            raise ConfigError(f"--param: key {p.key!r} given twice", key=p.key)
        seen.add(p.key)
        params.append(p)
    for p in params:  # every bound builds a valid config
        for values in _corners(p):
            apply_params(config, {p.key: values}, (p,))
    return tuple(params)


def _corners(p: Param) -> list[Any]:
    if p.kind == "choice":
        return list(p.choices)
    if p.kind == "scale":
        return [[p.low] * p.size, [p.high] * p.size] if p.size else [p.low, p.high]
    return [int(p.low), int(p.high)] if p.kind == "int" else [p.low, p.high]


def suggest(trial: Any, params: Sequence[Param]) -> dict[str, Any]:
    """The values of an Optuna trial: ``{key: value}`` (factors for ``scale``)."""
    out: dict[str, Any] = {}
    for p in params:
        if p.kind == "choice":
            out[p.key] = p.choices[trial.suggest_categorical(p.key, list(range(len(p.choices))))]
        elif p.kind == "int":
            out[p.key] = trial.suggest_int(p.key, int(p.low), int(p.high))
        elif p.kind == "scale" and p.size:
            out[p.key] = [trial.suggest_float(f"{p.key}[{i}]", p.low, p.high, log=True)
                          for i in range(p.size)]
        else:
            out[p.key] = trial.suggest_float(p.key, p.low, p.high,
                                             log=p.kind in ("log", "scale"))
    return out


def apply_params(config: Any, values: Mapping[str, Any],
                 params: Sequence[Param] | None = None) -> Any:
    """``config`` with the values (factors multiply the config's own values for ``scale``
    parameters: by default any list value is a list of factors).

    Raises
    ------
    ConfigError
        On a value the config refuses.
    """
    from invopt.config import from_dict

    kinds = {p.key: p.kind for p in params or ()}
    for key, value in values.items():
        current = _value(config, key)
        if kinds.get(key, "scale" if isinstance(value, list) else "") == "scale":
            if isinstance(current, tuple | list):
                value = [float(c) * float(f) for c, f in zip(current, value, strict=True)]
            else:
                value = float(current) * float(value[0] if isinstance(value, list) else value)
        nested: Any = value
        for part in reversed(key.split(".")):
            nested = {part: nested}
        config = from_dict(nested, type(config), base=config, validate=False)
    _validate(config)
    return config


def _validate(config: Any) -> None:
    """Every check a run of ``config`` makes (:func:`controllers.experiments.limits.
    check_config`: each section's ``check()``, the limits, the gait name)."""
    from controllers.experiments.limits import check_config

    check_config(config)


def parse_objective(text: str | None) -> Objective:
    """``"survival=10, tracking=1, cot=0.1, torque=0.1"`` (any subset) -> :class:`Objective`.

    Raises
    ------
    ConfigError
        On an unknown term or a weight that is not a finite number >= 0 (NaN included).
    """
    if text is None or not text.strip():
        return DEFAULT_OBJECTIVE
    names = [f.name for f in dataclasses.fields(Objective)]
    out = {}
    for part in text.split(","):
        name, sep, value = part.partition("=")
        name = name.strip()
        if not sep or name not in names:
            raise ConfigError(f"--objective: expected terms {', '.join(names)} as NAME=WEIGHT, "
                              f"found {part.strip()!r}", key="objective")
        try:
            weight = float(value)
        except ValueError:
            weight = math.nan
        if not (math.isfinite(weight) and weight >= 0):
            raise ConfigError(f"--objective {name}: expected a finite weight >= 0, found "
                              f"{value.strip()!r}", key=f"objective.{name}")
        out[name] = weight
    objective = dataclasses.replace(DEFAULT_OBJECTIVE, **out)
    if not any(dataclasses.astuple(objective)):
        raise ConfigError("--objective: every weight is 0; give at least one positive weight",
                          key="objective")
    return objective
