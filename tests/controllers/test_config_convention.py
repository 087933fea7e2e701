"""One config convention: every config dataclass validates with ``check()`` (called by
``invopt.config.from_dict``), and the locomotion config *has* its MPC section while its
files keep the MPC's keys at the top level."""

from __future__ import annotations

import ast
import dataclasses
import inspect
import tomllib
from pathlib import Path

import pytest

from controllers.convex_mpc import MPCConfig
from controllers.experiments.registry import CONTROLLERS, default_config
from controllers.stack import LegUtilityLocomotionConfig, LocomotionConfig
from invopt.config import from_dict, key_names, to_dict, to_toml
from invopt.errors import ConfigError

ROOT = Path(__file__).resolve().parents[2]
#: The TOML keys of the locomotion config, as they were when it inherited from MPCConfig.
LOCOMOTION_KEYS = [
    "horizon", "iterations_between_mpc", "state_weights", "force_weight", "mu", "f_max",
    "solver", "tol", "max_solve_time", "control_hz", "stepping", "body_height",
    "max_position_error", "max_yaw_error", "angular_velocity", "gait", "footstep", "swing",
    "leg_utility", "command", "ground", "perception", "contact_detection"]


def _config_classes() -> list[type]:
    """Every config dataclass class defined in the project's packages (by reading them)."""
    import importlib

    out = []
    for package in ("invopt", "controllers", "reports"):
        for path in sorted((ROOT / package).rglob("*.py")):
            tree = ast.parse(path.read_text())
            names = [n.name for n in tree.body if isinstance(n, ast.ClassDef)
                     and n.name.endswith("Config")]
            if names:
                module = ".".join(path.relative_to(ROOT).with_suffix("").parts)
                mod = importlib.import_module(module)
                out += [getattr(mod, n) for n in names if dataclasses.is_dataclass(getattr(mod, n))]
    return out


def test_every_config_dataclass_validates_with_one_method_named_check():
    classes = _config_classes()
    assert {c.__name__ for c in classes} >= {"LocomotionConfig", "MPCConfig", "SimConfig",
                                             "PerceptionConfig", "EvaluationConfig",
                                             "JointPDConfig", "GroundConfig"}
    for cls in classes:
        assert not hasattr(cls, "validate"), f"{cls.__name__}.validate: name it check()"
        fn = getattr(cls, "check", None)
        if fn is None:
            continue
        params = list(inspect.signature(fn).parameters)
        assert params == ["self"], (f"{cls.__name__}.check{tuple(params)}: a check takes no "
                                    "arguments (a value of another section: the containing "
                                    "config's check)")


def test_the_locomotion_config_has_an_mpc_section_and_flat_keys():
    cfg = default_config("mpc", "go1")
    assert isinstance(cfg.mpc, MPCConfig) and not isinstance(cfg, MPCConfig)
    assert list(to_dict(cfg)) == LOCOMOTION_KEYS == key_names(LocomotionConfig)
    assert list(to_dict(LegUtilityLocomotionConfig())) == LOCOMOTION_KEYS
    text = to_toml(cfg)
    assert "[mpc]" not in text and tomllib.loads(text)["f_max"] == cfg.mpc.f_max
    assert from_dict(tomllib.loads(text), LocomotionConfig) == cfg
    changed = from_dict({"horizon": 8, "control_hz": 250.0, "gait": {"name": "walk"}},
                        LocomotionConfig, base=cfg)
    assert (changed.mpc.horizon, changed.control_hz, changed.gait.name) == (8, 250.0, "walk")
    assert changed.mpc == dataclasses.replace(cfg.mpc, horizon=8)
    assert cfg.with_mpc(horizon=8).mpc.horizon == 8 and cfg.with_mpc().mpc == cfg.mpc


@pytest.mark.parametrize(("data", "match"), [
    ({"mpc": {"horizon": 8}}, r"unknown config key 'mpc' for LocomotionConfig; valid keys: "
                              r"horizon, iterations_between_mpc, state_weights"),
    ({"horizon": 0}, r"horizon: expected a positive number, found 0"),
    ({"state_weights": [1.0, 2.0]}, r"state_weights: expected 12 non-negative numbers"),
    ({"horizon": 2.5}, r"config key 'horizon': expected an integer, found 2\.5"),
    ({"ground": {"filter": 2.0}}, r"ground.filter: expected a fraction in \(0, 1\]"),
])
def test_locomotion_config_errors_name_the_flat_key(data, match):
    with pytest.raises(ConfigError, match=match):
        from_dict(data, LocomotionConfig)


def test_every_registered_default_passes_its_checks():
    from invopt.config import check

    for name in CONTROLLERS:
        cfg = default_config(name, "go2")
        assert check(cfg) is cfg
