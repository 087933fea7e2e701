"""Terrains in words and units, for the scorecard and the benchmark tables."""

from __future__ import annotations

from typing import Any

__all__ = ["describe"]


def _cm(x: float) -> str:
    return f"{100 * x:.3g} cm"


def describe(terrain: Any) -> str:
    """One phrase: ``"stairs, 5 steps of 12 cm x 30 cm up from x = 0.61 m, 1 m landing, 5
    down"``; the flat floor (``None`` too) is ``"flat floor"``."""
    if terrain is None or terrain.name == "flat":
        return "flat floor"
    c, name = terrain.config, terrain.name
    if name == "stairs":
        down = f", {c.steps} down" if c.descend else ""
        return (f"stairs, {c.steps} steps of {_cm(c.rise)} x {_cm(c.run)} up from x = "
                f"{c.start_x:.3g} m, {c.landing:g} m landing{down}")
    if name == "slope":
        top = f", {c.top:g} m plateau" if c.top > 0 else ""
        return f"{c.angle_deg:g} deg slope from x = {c.start_x:.3g} m, {c.length:g} m long{top}"
    if name == "rough":
        a, b = terrain.feature()
        return (f"rough ground, {_cm(c.amplitude)} peak to peak, x = {a:.3g}..{b:.3g} m, "
                f"seed {c.seed}")
    if name == "gaps":
        return (f"{c.count} gaps of {_cm(c.gap)} between {c.platform:g} m platforms "
                f"{_cm(c.depth)} high from x = {c.start_x:.3g} m")
    if name == "mix":
        a, b = terrain.feature()
        return (f"random course of {c.segments} features (steps up to {_cm(c.max_rise)}, "
                f"inclines up to {c.max_angle_deg:g} deg, gaps up to {_cm(c.max_gap)}, rough "
                f"{_cm(c.rough_amplitude)}), x = {a:.3g}..{b:.3g} m, seed {c.seed}")
    return name
