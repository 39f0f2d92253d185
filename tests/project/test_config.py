"""Strict config loading and the registry."""

from dataclasses import dataclass, field
from typing import Literal

import pytest

from lhgs.config import config_hash, from_dict, load_toml, require_non_negative, require_positive, to_dict
from lhgs.errors import ConfigError
from lhgs.registry import REGISTRY, build_config, register


@dataclass
class Inner:
    radius_m: float = 0.25


@dataclass
class Outer:
    steps: int = 10
    mode: Literal["a", "b"] = "a"
    size: tuple[int, int] = (160, 120)
    inner: Inner = field(default_factory=Inner)
    label: str | None = None

    def validate(self):
        if self.steps <= 0:
            raise ValueError(f"steps must be positive, got {self.steps}")


def test_round_trip_and_hash():
    cfg = from_dict(Outer, {"steps": 3, "size": [64, 48], "inner": {"radius_m": 1}})
    assert cfg == Outer(steps=3, size=(64, 48), inner=Inner(1.0))
    assert from_dict(Outer, to_dict(cfg)) == cfg
    assert config_hash(cfg) == config_hash(from_dict(Outer, to_dict(cfg)))
    assert config_hash(cfg) != config_hash(Outer())


@pytest.mark.parametrize(
    "data,key,problem",
    [
        ({"stpes": 3}, "stpes", "unknown key"),
        ({"inner": {"radius": 1.0}}, "inner.radius", "unknown key"),
        ({"steps": 2.5}, "steps", "expected an integer"),
        ({"steps": True}, "steps", "expected an integer"),
        ({"mode": "c"}, "mode", "not one of"),
        ({"size": [1, 2, 3]}, "size", "expected 2 items"),
        ({"inner": {"radius_m": "far"}}, "inner.radius_m", "expected a number"),
        ({"steps": -1}, "Outer", "steps must be positive"),
    ],
)
def test_bad_values_name_the_key(data, key, problem):
    with pytest.raises(ConfigError) as info:
        from_dict(Outer, data, source="grid.toml")
    assert info.value.source == "grid.toml" and info.value.key == key and problem in info.value.problem


def test_toml_errors_name_the_file(tmp_path):
    path = tmp_path / "method.toml"
    path.write_text("steps = 4\n[inner]\nradius_m = 0.3\nextra = 1\n")
    with pytest.raises(ConfigError, match=r"method\.toml: inner\.extra: unknown key"):
        load_toml(Outer, path)


def test_registry_builds_entries_by_name():
    @register("tone", "test_affine")
    @dataclass
    class AffineTone:
        lr: float = 1e-3

    try:
        assert build_config("tone", {"name": "test_affine", "lr": 0.1}) == AffineTone(lr=0.1)
        with pytest.raises(ConfigError, match="unknown entry 'nope'"):
            build_config("tone", {"name": "nope"})
        with pytest.raises(ConfigError, match=r"tone\.lrr: unknown key"):
            build_config("tone", {"name": "test_affine", "lrr": 1})
    finally:
        REGISTRY["tone"].pop("test_affine")


def test_range_checks_name_the_first_bad_field():
    cfg = Outer(steps=0, label=None)
    with pytest.raises(ValueError, match=r"^steps = 0: must be positive$"):
        require_positive(cfg, "label", "steps")  # None passes: an optional field left unset
    require_non_negative(cfg, "steps")
    with pytest.raises(ValueError, match=r"^radius_m = -0.5: must be >= 0$"):
        require_non_negative(Inner(radius_m=-0.5), "radius_m")


def test_a_table_checked_inside_its_parents_validate_reports_the_parents_source():
    """A slot table is built (and can fail) inside its parent's validate, where the file is not
    known: the error must still name the file the parent was read from, and the key."""
    from lhgs.train.config import TrainConfig

    with pytest.raises(ConfigError) as err:
        from_dict(TrainConfig, {"strategy": {"name": "adc", "grow_grad": 1.0}}, source="method.toml")
    assert err.value.source == "method.toml" and err.value.key == "strategy.grow_grad"
