"""Strict loading of typed dataclass configs from plain data (dicts, TOML files).

Unknown keys and wrong types are errors that name the key and the source, so a typo in
a grid file fails before a run starts instead of being silently ignored.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

from lhgs.errors import ConfigError

T = TypeVar("T")

# Source of a config whose file is not known where it is checked (e.g. a slot table validated
# inside its parent's ``validate``); ``from_dict`` replaces it with the parent's source.
UNKNOWN_SOURCE = "<dict>"


def from_dict(cls: type[T], data: dict[str, Any], source: str = UNKNOWN_SOURCE, prefix: str = "") -> T:
    """Build dataclass ``cls`` from ``data``; nested dataclasses are built recursively.

    Each dataclass may define ``validate(self)`` raising ``ValueError``; its message is
    reported with the source and key prefix.
    """
    if not isinstance(data, dict):
        raise ConfigError(source, prefix.rstrip(".") or "<root>", f"expected a table, got {data!r}")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    for key in data:
        if key not in fields:
            known = ", ".join(sorted(fields))
            raise ConfigError(source, prefix + key, f"unknown key (known: {known})")
    hints = typing.get_type_hints(cls)
    kwargs = {k: _coerce(hints[k], v, source, prefix + k) for k, v in data.items()}
    obj = cls(**kwargs)
    check = getattr(obj, "validate", None)
    if check is not None:
        try:
            check()
        except ValueError as err:
            raise ConfigError(source, prefix.rstrip(".") or cls.__name__, str(err)) from None
        except ConfigError as err:
            if err.source != UNKNOWN_SOURCE or source == UNKNOWN_SOURCE:
                raise
            raise ConfigError(source, err.key, err.problem) from None
    return obj


def require_positive(cfg: Any, *names: str) -> None:
    """Raise ValueError naming the first of ``cfg``'s fields ``names`` that is not > 0 (None passes)."""
    _require(cfg, names, lambda v: v > 0, "must be positive")


def require_non_negative(cfg: Any, *names: str) -> None:
    """Raise ValueError naming the first of ``cfg``'s fields ``names`` that is < 0 (None passes)."""
    _require(cfg, names, lambda v: v >= 0, "must be >= 0")


def _require(cfg: Any, names: tuple[str, ...], ok: Any, problem: str) -> None:
    for name in names:
        value = getattr(cfg, name)
        if value is not None and not ok(value):
            raise ValueError(f"{name} = {value}: {problem}")


def load_toml(cls: type[T], path: str | Path) -> T:
    path = Path(path)
    with path.open("rb") as fh:
        return from_dict(cls, tomllib.load(fh), source=str(path))


# Field metadata of an option added after runs were stored, whose default computes exactly what
# the code computed before the option existed (``neutral_field``).
ID_NEUTRAL = "id_neutral"


def neutral_field(default: Any) -> Any:
    """A dataclass field whose ``default`` reproduces the code before the field existed, bit for bit.

    At that default it stays out of every id (run ids, cache keys: ``to_dict(..., identity=True)``),
    so stored runs and caches keep theirs; any other value enters the id as every field does."""
    return dataclasses.field(default=default, metadata={ID_NEUTRAL: True})


def to_dict(obj: Any, identity: bool = False) -> dict[str, Any]:
    """Plain-data form of a config (tuples become lists), the inverse of ``from_dict``.

    ``identity``: the form ids hash, without the neutral fields left at their default."""
    data = json.loads(json.dumps(dataclasses.asdict(obj)))
    if identity:
        _drop_neutral(obj, data)
    return data


def _drop_neutral(obj: Any, data: dict[str, Any]) -> None:
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if f.metadata.get(ID_NEUTRAL) and value == f.default:
            data.pop(f.name)
        elif dataclasses.is_dataclass(value):
            _drop_neutral(value, data[f.name])


def config_hash(obj: Any) -> str:
    """Stable short hash of a config's plain-data form: the key of on-disk caches."""
    text = json.dumps({"type": type(obj).__name__, **to_dict(obj, identity=True)}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _coerce(tp: Any, value: Any, source: str, key: str) -> Any:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(arg, value, source, key)
            except ConfigError as err:
                errors.append(err.problem)
        raise ConfigError(source, key, f"{value!r} matches none of {tp}")
    if origin is typing.Literal:
        if value not in typing.get_args(tp):
            raise ConfigError(source, key, f"{value!r} is not one of {typing.get_args(tp)}")
        return value
    if dataclasses.is_dataclass(tp):
        return from_dict(tp, value, source, key + ".")
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(source, key, f"expected a list, got {value!r}")
        args = typing.get_args(tp)
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(args) != len(value):
                raise ConfigError(source, key, f"expected {len(args)} items, got {len(value)}")
            return tuple(_coerce(a, v, source, key) for a, v in zip(args, value))
        item = args[0] if args else Any
        items = [_coerce(item, v, source, key) for v in value]
        return tuple(items) if origin is tuple else items
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(source, key, f"expected a number, got {value!r}")
        if not math.isfinite(value):  # inf and nan parse from TOML; no field means them
            raise ConfigError(source, key, f"{value!r} is not a finite number")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(source, key, f"expected an integer, got {value!r}")
        return value
    if tp in (str, bool) and not isinstance(value, tp):
        raise ConfigError(source, key, f"expected {tp.__name__}, got {value!r}")
    return value
