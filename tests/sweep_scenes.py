"""A tiny grid for sweep tests: two rows on one small room, a few steps each (a couple of
seconds a run), and helpers to read what a sweep left."""

from __future__ import annotations

import hashlib
import textwrap
from pathlib import Path

TINY = '''
    name = "tiny"
    profile = "smoke"
    [base]
    "steps" = 12
    "init.target_points" = 600
    "eval.ttr_steps" = 1
    "eval.curve_every" = 7500
    [grid]
    method = {methods}
    [[scene]]
    room = "playroom"
    priors = "good"
    synth = {{ width = 32, height = 24, frames = 8, spp = 1 }}
'''


def tiny_grid(folder: Path, methods: tuple[str, ...] = ("3dgs", "lighthousegs"), extra: str = "") -> Path:
    path = folder / "tiny.toml"
    listed = "[" + ", ".join(f'"{m}"' for m in methods) + "]"
    path.write_text(textwrap.dedent(TINY.format(methods=listed)) + textwrap.dedent(extra))
    return path


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def run_folders(out: Path) -> dict[str, Path]:
    """method -> run folder, from the results inside (never from the path)."""
    import json

    found = {}
    for results in out.rglob("results.json"):
        found[json.loads(results.read_text())["ids"]["method"]] = results.parent
    return found
