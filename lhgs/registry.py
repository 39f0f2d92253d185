"""The registry: one plain dict per slot, mapping an entry name to its config dataclass.

Each config dataclass sits beside the code it configures and is registered with
``@register(slot, name)``. A method or an ablation is then data: a slot name plus a
table of that entry's fields. Entry modules are imported lazily by ``get`` through
``_ENTRY_MODULES`` so that importing the registry costs nothing.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any, TypeVar

from lhgs.config import UNKNOWN_SOURCE, from_dict
from lhgs.errors import ConfigError

T = TypeVar("T")

SLOTS = ("init", "strategy", "pose", "tone", "regularizer", "model", "backend")

REGISTRY: dict[str, dict[str, type]] = {slot: {} for slot in SLOTS}

# Modules whose import registers a slot's entries.
_ENTRY_MODULES: dict[str, tuple[str, ...]] = {
    "init": ("lhgs.init",),
    "strategy": ("lhgs.strategy",),
    "pose": ("lhgs.pose",),
    "tone": ("lhgs.tone",),
    "regularizer": ("lhgs.regularizer",),
    "backend": ("lhgs.render.backend.config",),
    "model": ("lhgs.model.gaussians", "lhgs.model.scaffold"),
}


def register(slot: str, name: str) -> Callable[[type[T]], type[T]]:
    if slot not in REGISTRY:
        raise KeyError(f"unknown registry slot {slot!r} (known: {', '.join(SLOTS)})")

    def decorate(cls: type[T]) -> type[T]:
        if name in REGISTRY[slot] and REGISTRY[slot][name] is not cls:
            raise KeyError(f"{slot} entry {name!r} is registered twice")
        REGISTRY[slot][name] = cls
        cls.registry_name = name  # type: ignore[attr-defined]
        return cls

    return decorate


def entries(slot: str) -> dict[str, type]:
    for module in _ENTRY_MODULES.get(slot, ()):
        importlib.import_module(module)
    return REGISTRY[slot]


def get(slot: str, name: str) -> type:
    known = entries(slot)
    if name not in known:
        raise ConfigError("registry", f"{slot}.name", f"unknown entry {name!r} (known: {', '.join(sorted(known))})")
    return known[name]


def build_config(slot: str, table: dict[str, Any], source: str = UNKNOWN_SOURCE) -> Any:
    """Config of the entry named by ``table['name']``, from the rest of the table."""
    if "name" not in table:
        raise ConfigError(source, f"{slot}.name", "missing: every slot table names its entry")
    rest = {k: v for k, v in table.items() if k != "name"}
    return from_dict(get(slot, table["name"]), rest, source, prefix=f"{slot}.")


def describe_entries(slot: str) -> list[tuple[str, str, list[tuple[str, str]]]]:
    """(name, one-line description, [(field, default)]) of each entry of ``slot``, by name."""
    import dataclasses
    import inspect
    import sys

    out = []
    for name, cls in sorted(entries(slot).items()):
        doc = inspect.getdoc(cls) or ""
        if not doc or doc.startswith(cls.__name__ + "("):  # dataclass's generated signature: the module says
            doc = inspect.getdoc(sys.modules[cls.__module__]) or ""
        fields = []
        for f in dataclasses.fields(cls) if dataclasses.is_dataclass(cls) else ():
            if f.default is not dataclasses.MISSING:
                default = repr(f.default)
            elif f.default_factory is not dataclasses.MISSING:
                default = repr(f.default_factory())
            else:
                default = "(required)"
            fields.append((f.name, default))
        out.append((name, _first_sentence(doc), fields))
    return out


def _first_sentence(doc: str) -> str:
    paragraph = " ".join(doc.strip().split("\n\n")[0].split())
    end = paragraph.find(". ")
    return paragraph if end < 0 else paragraph[: end + 1]
