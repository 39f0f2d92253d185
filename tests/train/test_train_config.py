"""A run's config: method file + profile file + ``--set`` overrides, loaded strictly; unknown
keys name themselves; the resolved form loads back into the same config."""

from __future__ import annotations

import dataclasses
import json

import pytest

from lhgs.config import from_dict
from lhgs.errors import ConfigError
from lhgs.train.config import TrainConfig, build_modules, load_train_config, parse_override, resolved

METHODS = ("3dgs", "lighthousegs")
PROFILES = ("smoke", "cpu", "paper")


@pytest.mark.parametrize("profile", PROFILES)
@pytest.mark.parametrize("method", METHODS)
def test_every_method_and_profile_loads(method, profile):
    cfg = load_train_config(method, profile)
    assert cfg.method == method and cfg.profile == profile
    mods = build_modules(cfg)
    assert "photometric" in mods.regularizers
    assert type(mods.strategy).registry_name == {"3dgs": "adc", "lighthousegs": "stable"}[method]
    assert type(mods.pose).registry_name == {"3dgs": "off", "lighthousegs": "residual"}[method]


def test_profiles_set_their_lengths():
    assert load_train_config("3dgs", "paper").steps == 30000
    assert load_train_config("3dgs", "smoke").steps < load_train_config("3dgs", "cpu").steps < 30000


def test_overrides_apply_in_order():
    cfg = load_train_config("lighthousegs", "smoke",
                            ["steps=7", "steps=9", "backend.name=torch", "optim.means_lr=1e-3"])
    assert cfg.steps == 9 and cfg.backend["name"] == "torch" and cfg.optim.means_lr == 1e-3
    assert type(build_modules(cfg).backend).registry_name == "torch"
    # Untouched entries of an overridden table survive the merge.
    assert cfg.strategy["grow_grad2d"] == 0.0008


def test_unknown_override_key_names_the_key():
    with pytest.raises(ConfigError) as err:
        load_train_config("3dgs", "smoke", ["strategy.grow_grad=1"])
    assert err.value.key == "strategy.grow_grad"
    assert "strategy.grow_grad" in str(err.value) and "--set" in str(err.value)


@pytest.mark.parametrize("item,key", [("stepz=3", "stepz"), ("optim.means=1", "optim.means"),
                                      ("regularizer.normal_cos.wieght=0", "regularizer.normal_cos.wieght")])
def test_unknown_keys_anywhere_are_errors(item, key):
    with pytest.raises(ConfigError) as err:
        load_train_config("lighthousegs", "smoke", [item])
    assert key in str(err.value)


def test_wrong_types_and_bad_values_are_errors():
    with pytest.raises(ConfigError, match="steps"):
        load_train_config("3dgs", "smoke", ["steps=many"])
    with pytest.raises(ConfigError, match="steps"):
        load_train_config("3dgs", "smoke", ["steps=0"])
    with pytest.raises(ConfigError, match="expected dotted.key=value"):
        load_train_config("3dgs", "smoke", ["steps"])
    with pytest.raises(ConfigError, match="unknown"):
        load_train_config("3dgs", "nosuchprofile")
    with pytest.raises(ConfigError, match="unknown entry"):
        load_train_config("3dgs", "smoke", ["pose.name=nosuchpose"])


def test_a_term_weight_of_zero_parses():
    cfg = load_train_config("lighthousegs", "smoke", ["regularizer.normal_cos.weight=0"])
    assert build_modules(cfg).regularizers["normal_cos"].weight == 0


def test_override_values_are_read_as_toml():
    assert parse_override("a.b=3") == {"a": {"b": 3}}
    assert parse_override("a=1e-3") == {"a": 1e-3}
    assert parse_override("a=true") == {"a": True}
    assert parse_override("name=torch") == {"name": "torch"}  # not TOML: kept as the string


def test_method_and_profile_from_toml_paths(tmp_path):
    method = tmp_path / "mine.toml"
    method.write_text('method = "mine"\nsteps = 11\n[strategy]\nname = "off"\n[regularizer.photometric]\n')
    profile = tmp_path / "tiny.toml"
    profile.write_text("log_every = 3\n[data]\nmax_width = 32\n")
    cfg = load_train_config(str(method), str(profile))
    assert (cfg.method, cfg.profile, cfg.steps, cfg.log_every, cfg.data.max_width) == ("mine", "tiny", 11, 3, 32)
    assert type(build_modules(cfg).strategy).registry_name == "off"
    method.write_text('method = "mine"\nstepz = 11\n')
    with pytest.raises(ConfigError) as err:
        load_train_config(str(method))
    assert str(method) in str(err.value) and "stepz" in str(err.value)
    with pytest.raises(ConfigError, match="not found"):
        load_train_config(str(tmp_path / "absent.toml"))


@pytest.mark.parametrize("method", METHODS)
def test_resolved_config_loads_back_equal(method):
    cfg = load_train_config(method, "smoke",
                            ["regularizer.normal_cos.weight=0", "seed=3"] if method == "lighthousegs" else ["seed=3"])
    data = json.loads(json.dumps(resolved(cfg)))
    back = from_dict(TrainConfig, data, source="config.json")
    # The slot tables come back completed with their entries' defaults: equal as typed configs.
    assert build_modules(back) == build_modules(cfg)
    assert resolved(back) == data
    plain = {s: {} for s in ("init", "strategy", "pose", "tone", "backend")}
    assert dataclasses.replace(back, **plain, regularizer={}) == dataclasses.replace(cfg, **plain, regularizer={})
    assert back.seed == 3


def test_profile_fields_of_another_entry_give_way_but_overrides_stay_strict():
    from lhgs.errors import ConfigError
    from lhgs.train.config import build_modules, load_train_config

    # The cpu profile sets the plane scaffold's target_points; a run on the random init takes the
    # rest of the profile (its image width, steps, growth cap).
    cfg = load_train_config("3dgs", "cpu", ["init.name=random", "init.num_points=5000"])
    assert cfg.init == {"name": "random", "num_points": 5000} and cfg.data.max_width == 160
    assert build_modules(cfg).strategy.max_gaussians == 75000
    with pytest.raises(ConfigError, match="init.target_points"):
        load_train_config("3dgs", "cpu", ["init.name=random", "init.target_points=5"])
