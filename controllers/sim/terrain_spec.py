"""Terrain specs: ``NAME`` or ``NAME:key=value, key=value``, presets, and seeded draws.

``NAME`` is a terrain of :data:`controllers.sim.terrain.TERRAINS` (its default config) or a
preset of :data:`PRESETS`; the text after ``:`` is the body of a TOML inline table of config
keys (``stairs:rise=0.12, steps=5, descend=true``; arrays as ``size=[3.0, 2.0]``), applied
over the preset's.

===========  ==============================================================
``stairs8``  5 steps up, a 1 m landing, 5 steps down; rise 8 cm, run 0.3 m
``stairs12`` the same with a 12 cm rise
``stairs15`` the same with a 15 cm rise
``slope20``  a 20 degree incline 2 m long from the floor to a 4 m plateau
``rough5``   a 5 cm rough patch from 0.5 to 4.1 m
``gaps10``   four 10 cm gaps between 0.5 m platforms 0.2 m high, a 4 m landing
``mix``      a random course of 4 segments (steps, inclines, gaps, rough patches)
===========  ==============================================================

The level ground after each feature (the stairs' floor, the plateau, the landing) is long
enough for a run that walks 1.3 times the way across at its speed
(:func:`controllers.experiments.evaluation_terrain.trial_duration`). A preset drawn with a seed
(:func:`parse_terrain` with ``seed``) moves its feature by a uniform offset (stairs: up to
one run ahead, gaps: one platform, slope: 0.3 m), so that the feet meet the edges at a
different gait phase for every seed, and seeds its random terrains (``rough``, ``mix``)
with it; keys given in the spec are kept as given.
"""

from __future__ import annotations

import dataclasses
import tomllib
from collections.abc import Mapping
from typing import Any

import numpy as np

from controllers.sim.terrain import TERRAINS, Terrain, make_terrain
from invopt.errors import ConfigError, UnknownNameError

__all__ = ["PRESETS", "parse_terrain", "split_specs", "terrain_names"]

_STAIRS = {"run": 0.30, "steps": 5, "landing": 1.0, "descend": True, "start_x": 0.5}
#: Preset name -> (terrain name, config keys).
PRESETS: Mapping[str, tuple[str, Mapping[str, Any]]] = {
    "stairs8": ("stairs", {**_STAIRS, "rise": 0.08}),
    "stairs12": ("stairs", {**_STAIRS, "rise": 0.12}),
    "stairs15": ("stairs", {**_STAIRS, "rise": 0.15}),
    "slope20": ("slope", {"angle_deg": 20.0, "start_x": 0.5, "length": 2.0, "top": 4.0}),
    "rough5": ("rough", {"amplitude": 0.05, "size": (3.6, 3.0), "center_x": 2.3}),
    "gaps10": ("gaps", {"gap": 0.10, "landing": 4.0}),
    "mix": ("mix", {"segments": 4}),
}
# Preset seeds draw the start of the feature within [start, start + jitter).
_JITTER = {"stairs": ("start_x", "run"), "gaps": ("start_x", "platform"),
           "slope": ("start_x", 0.3)}


def terrain_names() -> list[str]:
    """Every name a spec may start with: the terrains, then the presets."""
    return [*TERRAINS, *(p for p in PRESETS if p not in TERRAINS)]


def split_specs(text: str) -> list[str]:
    """A comma-separated list of specs: ``"flat,stairs:rise=0.1, steps=4,gaps10"`` ->
    ``["flat", "stairs:rise=0.1, steps=4", "gaps10"]`` (an item with ``=`` and no ``:``
    continues the spec before it)."""
    out: list[str] = []
    for item in str(text).split(","):
        if out and "=" in item and ":" not in item:
            out[-1] += "," + item
        else:
            out.append(item.strip())
    return out


def _params(spec: str, text: str) -> dict[str, Any]:
    try:
        table = tomllib.loads(f"t = {{{text}}}")["t"]
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"terrain spec {spec!r}: expected NAME:key=value, key=value (a TOML "
                          f"inline table body, e.g. stairs:rise=0.12, steps=5), found {text!r} "
                          f"({exc})", key="terrain") from None
    return {k: tuple(v) if isinstance(v, list) else v for k, v in table.items()}


def parse_terrain(spec: str, seed: int | None = None) -> Terrain:
    """The terrain of ``spec`` (module docstring); ``seed``: a seeded draw of a preset.

    Raises
    ------
    UnknownNameError
        On a name that is neither a terrain nor a preset.
    ConfigError
        On a malformed key list, an unknown key or a bad value (a negative rise...).
    """
    if not isinstance(spec, str) or not spec.strip():
        raise ConfigError(f"terrain spec: expected NAME or NAME:key=value, found {spec!r}",
                          key="terrain")
    name, _, text = spec.strip().partition(":")
    name = name.strip()
    given = _params(spec, text) if text.strip() else {}
    if name in PRESETS:
        base, preset = PRESETS[name]
        params = {**preset, **_drawn(base, preset, given, seed), **given}
    elif name in TERRAINS:
        base, params = name, given
    else:
        raise UnknownNameError("terrain", name, terrain_names())
    try:
        return make_terrain(base, **params)
    except TypeError as exc:  # a value of the wrong type reaching the config's checks
        raise ConfigError(f"terrain spec {spec!r}: {exc}", key="terrain") from None


def _drawn(base: str, preset: Mapping[str, Any], given: Mapping[str, Any],
           seed: int | None) -> dict[str, Any]:
    """Seeded changes of a preset: the feature's start offset and the terrain's seed."""
    if seed is None:
        return {}
    rng = np.random.default_rng([int(seed), 16])
    out: dict[str, Any] = {}
    if base in _JITTER and "start_x" not in given:
        key, span = _JITTER[base]
        defaults = dataclasses.asdict(TERRAINS[base].config_class())
        width = span if isinstance(span, float) else {**defaults, **preset, **given}[span]
        start = {**defaults, **preset}[key]
        out[key] = round(float(start + rng.uniform(0.0, width)), 4)
    if base in ("rough", "mix") and "seed" not in given:
        out["seed"] = int(seed)
    return out
