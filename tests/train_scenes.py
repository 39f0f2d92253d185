"""Tiny synthetic captures for training tests, written once per session by the real generator."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from lhgs.synth import SynthConfig, generate


def smoke_capture(root: Path, scene: str = "playroom", frames: int = 16, width: int = 64, height: int = 48,
                  ideal: bool = False) -> Path:
    cfg = SynthConfig.ideal() if ideal else SynthConfig()
    cfg = dataclasses.replace(cfg, width=width, height=height, frames=frames, spp=1)
    return generate(scene, root, cfg)
