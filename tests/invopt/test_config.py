"""Frozen config dataclasses <-> TOML, with validation that names the key."""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path
from typing import Literal

import pytest

from invopt.config import FLAT, check, from_dict, key_names, load_toml, to_dict, to_toml, value_at
from invopt.errors import ConfigError


@dataclasses.dataclass(frozen=True)
class Inner:
    period: float = 0.26
    name: Literal["trot", "bound"] = "trot"


@dataclasses.dataclass(frozen=True)
class Outer:
    weights: tuple[float, ...] = (0.25, 0.25, 10.0)
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.3)
    horizon: int = 10
    verbose: bool = False
    limit: float | None = None
    inner: Inner = Inner()


def test_toml_round_trip_gives_the_same_config():
    cfg = Outer(weights=(1.0, 2.0), limit=3.5, inner=Inner(period=0.3, name="bound"))
    text = to_toml(cfg)
    assert from_dict(tomllib.loads(text), Outer) == cfg
    assert "limit" not in to_dict(Outer())  # None has no TOML form and is left out


def test_partial_file_keeps_base_values(tmp_path: Path):
    path = tmp_path / "c.toml"
    path.write_text("horizon = 12\n[inner]\nperiod = 0.5\n")
    base = Outer(verbose=True)
    cfg = load_toml(path, Outer, base=base)
    assert cfg == dataclasses.replace(base, horizon=12, inner=Inner(period=0.5))


def test_ints_are_accepted_where_floats_are_expected():
    cfg = from_dict({"weights": [1, 2, 3], "inner": {"period": 1}}, Outer)
    assert cfg.weights == (1.0, 2.0, 3.0) and isinstance(cfg.inner.period, float)


@pytest.mark.parametrize(
    ("data", "pattern"),
    [
        ({"horizn": 3}, r"unknown config key 'horizn' for Outer; valid keys: weights, xyz"),
        ({"horizon": 2.5}, r"'horizon': expected an integer, found 2\.5"),
        ({"horizon": True}, r"'horizon': expected an integer, found True"),
        ({"verbose": 1}, r"'verbose': expected true or false, found 1"),
        ({"weights": "big"}, r"'weights': expected a list of numbers, found 'big'"),
        ({"weights": [1.0, "x"]}, r"'weights\[1\]': expected a number, found 'x'"),
        ({"xyz": [1.0, 2.0]}, r"'xyz': expected 3 values, found 2"),
        ({"inner": {"name": "gallop"}}, r"'inner\.name': expected one of 'trot', 'bound'"),
        ({"inner": {"bogus": 1}}, r"unknown config key 'inner\.bogus' for Inner"),
        ({"inner": 3}, r"'inner': expected a table of Inner keys, found 3"),
        ({"limit": "none"}, r"'limit': expected a number, found 'none'"),
        ({"weights": [float("nan")]}, r"expected a finite number, found nan"),
    ],
)
def test_bad_keys_and_values_name_key_expected_and_found(data, pattern):
    with pytest.raises(ConfigError, match=pattern):
        from_dict(data, Outer)


def test_unreadable_and_invalid_files(tmp_path: Path):
    with pytest.raises(ConfigError, match="cannot read config file"):
        load_toml(tmp_path / "missing.toml", Outer)
    bad = tmp_path / "bad.toml"
    bad.write_text("horizon = = 3\n")
    with pytest.raises(ConfigError, match="is not valid TOML"):
        load_toml(bad, Outer)


@dataclasses.dataclass(frozen=True)
class Section:
    rate: float = 2.0
    steps: int = 3

    def check(self) -> None:
        if not self.rate > 0:
            raise ConfigError(f"rate: expected a positive number, found {self.rate}", key="rate")


@dataclasses.dataclass(frozen=True)
class Container:
    section: Section = dataclasses.field(default_factory=Section, metadata={FLAT: True})
    limit: float = 10.0
    inner: Inner = Inner()

    def check(self) -> None:
        if self.section.rate > self.limit:
            raise ConfigError(f"rate: expected at most limit {self.limit:g}, found "
                              f"{self.section.rate:g}", key="rate")


def test_a_flat_section_keeps_its_keys_at_the_containers_level():
    cfg = Container(section=Section(rate=4.0), limit=5.0)
    d = to_dict(cfg)
    assert list(d) == ["rate", "steps", "limit", "inner"] and "section" not in d
    assert key_names(Container) == ["rate", "steps", "limit", "inner"]
    assert from_dict(tomllib.loads(to_toml(cfg)), Container) == cfg
    assert from_dict({"steps": 7, "limit": 20.0}, Container, base=cfg) == Container(
        Section(4.0, 7), 20.0)
    assert value_at(cfg, "rate") == 4.0 and value_at(cfg, "inner.period") == 0.26
    with pytest.raises(ConfigError, match=r"unknown config key 'section' for Container; "
                                          r"valid keys: rate, steps, limit, inner"):
        from_dict({"section": {"rate": 1.0}}, Container)
    with pytest.raises(ConfigError, match=r"unknown config key 'inner.bogus' for Container"):
        value_at(cfg, "inner.bogus")
    with pytest.raises(ConfigError, match=r"config key 'steps': expected an integer, found 'x'"):
        from_dict({"steps": "x"}, Container)


def test_from_dict_runs_every_check_of_the_tree_unless_told_not_to():
    with pytest.raises(ConfigError, match="rate: expected a positive number, found -1.0"):
        from_dict({"rate": -1.0}, Container)  # the section's own check
    with pytest.raises(ConfigError, match="rate: expected at most limit 1, found 2"):
        from_dict({"limit": 1.0}, Container)  # the container's check across sections
    unchecked = from_dict({"limit": 1.0}, Container, validate=False)
    assert unchecked.limit == 1.0
    with pytest.raises(ConfigError, match="expected at most limit 1"):
        check(unchecked)
    assert check(Container()) == Container()
