"""The resolved configuration of one training run, and how it is composed.

A run's config is the deep merge, in order, of a method file (``configs/methods/NAME.toml``), a
profile file (``configs/profiles/NAME.toml``) and ``--set dotted.key=value`` overrides, loaded
strictly into ``TrainConfig``. Slot tables (init, strategy, pose, tone, backend) name their
registry entry with ``name``; ``regularizer`` is a table of terms keyed by entry name. Every
table is validated against its entry's dataclass on load, so a typo fails before a run starts,
and so is the composition: a strategy or term that reads per-Gaussian parameters names the
models it works on (its ``models`` class attribute; absent: every model).
"""

from __future__ import annotations

import copy
import dataclasses
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from lhgs.config import UNKNOWN_SOURCE, from_dict, neutral_field, require_positive, to_dict
from lhgs.errors import ConfigError
from lhgs.eval.config import EvalConfig
from lhgs.init.gaussians import GaussianInitConfig
from lhgs.model.gaussians import OptimConfig
from lhgs.registry import build_config
from lhgs.registry import get as get_entry
from lhgs.train.limits import LimitsConfig

SLOT_TABLES = ("model", "init", "strategy", "pose", "tone", "backend")
# The project's data folders sit beside the package (an editable checkout).
CONFIG_ROOT = Path(__file__).resolve().parents[2] / "configs"


@dataclass(frozen=True)
class DataConfig:
    # Images wider than this are downscaled (area filter) with their intrinsics; None keeps the
    # capture's size. Profiles set it: the CPU cannot train full phone resolution.
    max_width: int | None = None

    def validate(self) -> None:
        require_positive(self, "max_width")


@dataclass(frozen=True)
class TrainConfig:
    # The method's name as it appears in tables (the method file sets it).
    method: str = "custom"
    # The profile it ran under (smoke, cpu, paper).
    profile: str = "custom"
    # Training steps, one training view per step (3DGS). Milestones scale with it (lhgs.context.clock).
    steps: int = 30000
    seed: int = 0
    # Numerics mode (lhgs.numerics): "reproducible" gives the same bits on every x86-64-v3 CPU at
    # any core count; "native" builds for this CPU and dispatches by it, for speed on one machine.
    numerics: Literal["reproducible", "native"] = "reproducible"
    # Scene scale (metres) for the position lr and the strategies' size thresholds; None: the rule
    # below decides it (lhgs.data.scene_scale).
    scene_scale: float | None = None
    # "cameras": gsplat's rule, 1.1 x the largest distance of a training camera from their
    # centroid (what the paper's gsplat code does; on a lighthouse sweep, the arm's swing);
    # "points": 1.1 x the 90th percentile radius of the init's points (the room). decisions.md.
    scene_scale_rule: Literal["cameras", "points"] = "cameras"
    # Every loss term with a compiled pass uses it (sets each such term's ``fused``; the terms'
    # own fields pick one at a time). Faster, ~1e-7 from the torch forms a step, so not the
    # default: docs/decisions.md, "Fused loss terms".
    fused_losses: bool = neutral_field(False)
    # Steps between two plain log lines (and step-log rows).
    log_every: int = 100
    data: DataConfig = field(default_factory=DataConfig)
    gaussians: GaussianInitConfig = field(default_factory=GaussianInitConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    limits: LimitsConfig = field(default_factory=LimitsConfig)
    # What is optimised: explicit Gaussians, or Scaffold-GS's anchors and decoders.
    model: dict[str, Any] = field(default_factory=lambda: {"name": "gaussians"})
    init: dict[str, Any] = field(default_factory=lambda: {"name": "plane_scaffold"})
    strategy: dict[str, Any] = field(default_factory=lambda: {"name": "adc"})
    pose: dict[str, Any] = field(default_factory=lambda: {"name": "off"})
    tone: dict[str, Any] = field(default_factory=lambda: {"name": "off"})
    backend: dict[str, Any] = field(default_factory=lambda: {"name": "auto"})
    regularizer: dict[str, Any] = field(default_factory=lambda: {"photometric": {}})

    def validate(self) -> None:
        require_positive(self, "steps", "scene_scale", "log_every")
        build_modules(self)  # every slot table against its entry's dataclass


@dataclass(frozen=True)
class Modules:
    """The typed registry configs of a TrainConfig's slot tables."""

    model: Any
    init: Any
    strategy: Any
    pose: Any
    tone: Any
    backend: Any
    regularizers: dict[str, Any]


def build_modules(cfg: TrainConfig, source: str = UNKNOWN_SOURCE) -> Modules:
    slots = {slot: build_config(slot, _table(getattr(cfg, slot), slot, source), source) for slot in SLOT_TABLES}
    terms = {}
    for name, table in _table(cfg.regularizer, "regularizer", source).items():
        if "name" in _table(table, f"regularizer.{name}", source):
            raise ConfigError(source, f"regularizer.{name}.name", "terms are named by their key")
        terms[name] = from_dict(get_entry("regularizer", name), table, source, prefix=f"regularizer.{name}.")
        if cfg.fused_losses and hasattr(terms[name], "fused"):
            terms[name] = dataclasses.replace(terms[name], fused=True)
    model = cfg.model["name"]
    if cfg.optim.visible_adam and model != "gaussians":
        raise ConfigError(source, "optim.visible_adam", f"works on model 'gaussians', not on model {model!r}")
    for key, entry in [("strategy", slots["strategy"])] + [(f"regularizer.{n}", t) for n, t in terms.items()]:
        works_on = getattr(entry, "models", None)
        if works_on is not None and model not in works_on:
            raise ConfigError(source, key, f"{entry.registry_name} works on model {' or '.join(works_on)}, "
                                           f"not on model {model!r}")
    return Modules(regularizers=terms, **slots)


def resolved(cfg: TrainConfig, identity: bool = False) -> dict[str, Any]:
    """Plain data of ``cfg`` with every slot table completed with its entry's defaults.

    ``identity``: the form run ids hash (``lhgs.config.to_dict``'s), written nowhere."""
    mods = build_modules(cfg)
    out = to_dict(dataclasses.replace(cfg, **{s: {} for s in SLOT_TABLES}, regularizer={}), identity)
    for slot in SLOT_TABLES:
        out[slot] = {"name": getattr(cfg, slot)["name"], **to_dict(getattr(mods, slot), identity)}
    out["regularizer"] = {name: to_dict(term, identity) for name, term in mods.regularizers.items()}
    return out


def load_train_config(method: str, profile: str | None = None, overrides: list[str] = ()) -> TrainConfig:
    """Method file + profile file + ``dotted.key=value`` overrides, merged and loaded strictly."""
    method_path = _find(method, "methods")
    data = _read_toml(method_path)
    sources = [str(method_path)]
    extra = {}
    for item in overrides:
        extra = deep_merge(extra, parse_override(item))
    if profile is not None:
        profile_path = _find(profile, "profiles")
        data = deep_merge(data, _applicable(_read_toml(profile_path), deep_merge(data, extra)))
        data.setdefault("profile", profile_path.stem)
        sources.append(str(profile_path))
    data = deep_merge(data, extra)
    if overrides:
        sources.append("--set")
    return from_dict(TrainConfig, data, source=" + ".join(sources))


def _applicable(profile: dict[str, Any], chosen: dict[str, Any]) -> dict[str, Any]:
    """The profile without the fields of slot tables whose chosen entry lacks them: a profile
    serves every method (the cpu profile's ``init.target_points`` is the plane scaffold's), so a
    run that picks another entry takes the rest of the profile. The method file and ``--set``
    stay strict."""
    out = dict(profile)
    for slot in SLOT_TABLES:
        table, entry = profile.get(slot), chosen.get(slot, {})
        if not isinstance(table, dict) or not isinstance(entry, dict) or "name" not in entry:
            continue
        try:
            names = {f.name for f in dataclasses.fields(get_entry(slot, entry["name"]))}
        except ConfigError:
            continue  # an unknown entry: strict loading reports it
        out[slot] = {k: v for k, v in table.items() if k == "name" or k in names}
    return out


def parse_override(item: str) -> dict[str, Any]:
    """``a.b.c=value`` -> {"a": {"b": {"c": value}}}; the value is read as TOML, else as a string."""
    key, sep, text = item.partition("=")
    if not sep or not key.strip():
        raise ConfigError("--set", item, "expected dotted.key=value")
    try:
        value = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        value = text
    return nest(key.strip(), value)


def nest(dotted: str, value: Any) -> dict[str, Any]:
    """``a.b.c``, value -> {"a": {"b": {"c": value}}}."""
    out: dict[str, Any] = {}
    node = out
    parts = dotted.split(".")
    for part in parts[:-1]:
        node = node.setdefault(part, {})
    node[parts[-1]] = value
    return out


def deep_merge(base: dict[str, Any], extra: dict[str, Any]) -> dict[str, Any]:
    """``base`` updated by ``extra``, tables merged key by key (a field that the new entry of a
    renamed slot lacks is then a strict-loading error, never silently dropped)."""
    out = copy.deepcopy(base)
    for key, value in extra.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def _find(name: str, kind: str) -> Path:
    path = Path(name)
    if path.suffix == ".toml":
        if not path.is_file():
            raise ConfigError(name, "<file>", "not found")
        return path
    path = CONFIG_ROOT / kind / f"{name}.toml"
    if not path.is_file():
        known = sorted(p.stem for p in (CONFIG_ROOT / kind).glob("*.toml"))
        raise ConfigError(f"--{kind[:-1]}", name, f"unknown (known: {', '.join(known)}, or a .toml path)")
    return path


def _read_toml(path: Path) -> dict[str, Any]:
    try:
        return tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ConfigError(str(path), "<file>", f"unreadable TOML ({err})") from None


def _table(value: Any, key: str, source: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ConfigError(source, key, f"expected a table, got {value!r}")
    return value
