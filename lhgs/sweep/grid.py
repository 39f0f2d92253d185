"""Grid files: a base config, a crossed ``grid`` of dotted keys, named ``variant`` rows, the
scenes and the seeds (docs/decisions.md, "Grid files"). Rows keep file order: variants in file order,
each crossed with the grid in key order, each on every scene and seed.

    name = "paper_modules"            # the study's name (default: the file's stem)
    profile = "cpu"                    # the profile every run uses
    seeds = [0]
    [base]                             # dotted keys (or nested tables) of every run; `method` too
    method = "3dgs"
    [grid]                             # each key a list of values; every combination is a row
    "tone.name" = ["off", "affine"]
    [[variant]]                        # a named row: its keys on top of the base
    name = "+ residual pose"
    "pose.name" = "residual"
    [[scene]]                          # a built-in room with generator options, or a capture
    room = "playroom"                  # built-in room name
    priors = "typical"                 # optional prior level; `synth` a SynthConfig table
    [[scene]]
    capture = "path/to/capture"        # relative to the grid file

Every key is checked: an unknown top-level or scene key, a wrong type, or a dotted key that no
config field has is a ``ConfigError`` naming the file and the key.
"""

from __future__ import annotations

import itertools
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lhgs.errors import ConfigError

TOP_KEYS = ("name", "profile", "seeds", "base", "grid", "variant", "scene", "description", "paper")
SCENE_KEYS = ("room", "capture", "priors", "ideal", "synth", "name")


@dataclass(frozen=True)
class SceneSpec:
    """One scene of a sweep: a built-in room with generator options, or a capture folder."""

    label: str  # the scene's name in tables (its capture folder's name)
    room: str | None = None
    synth: dict[str, Any] = field(default_factory=dict)  # flat dotted SynthConfig overrides
    priors: str | None = None  # a prior-quality level of the generator
    ideal: bool = False
    capture: Path | None = None

    def key(self) -> dict[str, Any]:
        """Plain data that identifies the scene's content (for run ids): a capture's path, a room's
        name and resolved generator config, so specs that generate the same capture share runs."""
        if self.capture is not None:
            return {"capture": str(self.capture)}
        from lhgs.config import to_dict
        from lhgs.sweep.scenes import synth_config

        return {"room": self.room, "synth": to_dict(synth_config(self))}


@dataclass(frozen=True)
class RunSpec:
    """One row of the grid on one scene and seed, before planning."""

    row: int  # position of the row in file order (tables keep it)
    label: str  # the row's name: the variant's, or its grid values
    method: str
    overrides: tuple[str, ...]  # "dotted.key=value" as lhgs train --set takes them (TOML values)
    scene: SceneSpec
    seed: int
    # The row's values of the grid's axes, as its label shows them ("method" among them); a
    # variant's name under "variant". The report's effect of an axis pairs rows by these.
    axes: tuple[tuple[str, str], ...] = ()


@dataclass(frozen=True)
class Grid:
    name: str
    profile: str
    path: Path
    runs: list[RunSpec]
    paper: str | None = None  # the paper table the study reproduces (lhgs.report.paper)


def load_grid(path: str | Path) -> Grid:
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as err:
        raise ConfigError(str(path), "<file>", f"unreadable TOML ({err})") from None
    src = str(path)
    for key in data:
        if key not in TOP_KEYS:
            raise ConfigError(src, key, f"unknown key (known: {', '.join(TOP_KEYS)})")
    name = _typed(src, "name", data.get("name", path.stem), str)
    profile = _typed(src, "profile", data.get("profile", "smoke"), str)
    seeds = _typed(src, "seeds", data.get("seeds", [0]), list)
    if not seeds or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds):
        raise ConfigError(src, "seeds", f"expected a non-empty list of integers, got {seeds!r}")
    base = flatten(_typed(src, "base", data.get("base", {}), dict))
    rows = _rows(src, base, _typed(src, "grid", data.get("grid", {}), dict),
                 _typed(src, "variant", data.get("variant", []), list))
    scenes = [_scene(src, path.parent, i, s) for i, s in enumerate(_typed(src, "scene", data.get("scene", []), list))]
    if not scenes:
        raise ConfigError(src, "scene", "no scenes: add [[scene]] tables (room = NAME or capture = PATH)")
    labels = [s.label for s in scenes]
    if len(set(labels)) != len(labels):
        raise ConfigError(src, "scene", f"two scenes share a name ({labels}); give each a distinct `name`")
    runs = [RunSpec(i, label, method, overrides, scene, seed, axes)
            for scene in scenes for seed in seeds for i, (label, method, overrides, axes) in enumerate(rows)]
    return Grid(name, profile, path, runs, data.get("paper"))


def flatten(table: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested tables -> one level of dotted keys (``{"a": {"b": 1}}`` -> ``{"a.b": 1}``)."""
    out: dict[str, Any] = {}
    for key, value in table.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(flatten(value, dotted + "."))
        else:
            out[dotted] = value
    return out


def _rows(src: str, base: dict[str, Any], grid: dict[str, Any],
          variants: list[Any]) -> list[tuple[str, str, tuple[str, ...], tuple[tuple[str, str], ...]]]:
    axes = []
    for key, values in flatten(grid).items():
        if not isinstance(values, list) or not values:
            raise ConfigError(src, f"grid.{key}", f"expected a non-empty list of values, got {values!r}")
        axes.append([(key, v) for v in values])
    named = []
    for i, variant in enumerate(variants or [{}]):
        if not isinstance(variant, dict):
            raise ConfigError(src, f"variant[{i}]", f"expected a table, got {variant!r}")
        keys = flatten(variant)
        vname = keys.pop("name", None) if variants else None
        if variants and not isinstance(vname, str):
            raise ConfigError(src, f"variant[{i}].name", "every variant needs a name (a string)")
        named.append((vname, keys))
    rows = []
    for vname, keys in named:
        for combo in itertools.product(*axes):
            merged = {**base, **keys, **dict(combo)}
            method = merged.pop("method", None)
            if not isinstance(method, str):
                raise ConfigError(src, "method", "no method: set `method` in [base], [grid] or a variant")
            parts = [vname] if vname else []
            parts += [_show(v) if k == "method" else f"{k}={_show(v)}" for k, v in combo]
            label = ", ".join(parts) or method
            shown = ((("variant", vname),) if vname else ()) + tuple((k, _show(v)) for k, v in combo)
            rows.append((label, method, tuple(f"{k}={_toml(v)}" for k, v in merged.items()), shown))
    return rows


def _scene(src: str, root: Path, i: int, table: Any) -> SceneSpec:
    where = f"scene[{i}]"
    if not isinstance(table, dict):
        raise ConfigError(src, where, f"expected a table, got {table!r}")
    for key in table:
        if key not in SCENE_KEYS:
            raise ConfigError(src, f"{where}.{key}", f"unknown key (known: {', '.join(SCENE_KEYS)})")
    if ("room" in table) == ("capture" in table):
        raise ConfigError(src, where, "give exactly one of `room` (a built-in room) or `capture` (a folder)")
    if "capture" in table:
        capture = (root / _typed(src, f"{where}.capture", table["capture"], str)).resolve()
        extra = [k for k in ("priors", "ideal", "synth") if k in table]
        if extra:
            raise ConfigError(src, f"{where}.{extra[0]}", "generator options apply to built-in rooms only")
        return SceneSpec(label=table.get("name", capture.name), capture=capture)
    from lhgs.synth import SCENES

    room = _typed(src, f"{where}.room", table["room"], str)
    if room not in SCENES:
        raise ConfigError(src, f"{where}.room", f"unknown room {room!r} (known: {', '.join(SCENES)})")
    synth = flatten(_typed(src, f"{where}.synth", table.get("synth", {}), dict))
    priors = table.get("priors")
    if priors is not None:
        from lhgs.synth.phone.prior_levels import PRIOR_LEVELS

        if priors not in PRIOR_LEVELS:
            raise ConfigError(src, f"{where}.priors", f"unknown level {priors!r} (known: {', '.join(PRIOR_LEVELS)})")
    ideal = _typed(src, f"{where}.ideal", table.get("ideal", False), bool)
    label = table.get("name") or room
    return SceneSpec(label=_typed(src, f"{where}.name", label, str), room=room, synth=synth, priors=priors, ideal=ideal)


def _typed(src: str, key: str, value: Any, kind: type) -> Any:
    if not isinstance(value, kind) or (kind is not bool and isinstance(value, bool)):
        raise ConfigError(src, key, f"expected {kind.__name__}, got {value!r}")
    return value


def _show(value: Any) -> str:
    return value if isinstance(value, str) else _toml(value)


def _toml(value: Any) -> str:
    """``value`` as a TOML literal (what ``--set`` parses back)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return repr(value)
