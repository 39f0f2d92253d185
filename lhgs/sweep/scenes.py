"""A sweep's scenes as capture folders: a capture path as it is, a built-in room synthesized
once into ``OUT/scenes/<label>-<hash>/`` (written under a temporary name, then renamed, so an
interrupted synthesis never leaves a half capture that a later sweep would trust)."""

from __future__ import annotations

import shutil
from pathlib import Path

from lhgs.config import config_hash, from_dict, to_dict
from lhgs.errors import ConfigError
from lhgs.sweep.grid import SceneSpec
from lhgs.train.config import deep_merge, nest


def synth_config(spec: SceneSpec, source: str = "grid"):
    """The generator config of a built-in room's spec: ideal or default, the prior level, then
    the ``synth`` overrides (strict: an unknown key names the scene and the key)."""
    from lhgs.synth import SynthConfig
    from lhgs.synth.phone.prior_levels import with_prior_level

    cfg = SynthConfig.ideal() if spec.ideal else SynthConfig()
    if spec.priors is not None:
        cfg = with_prior_level(cfg, spec.priors)
    data = to_dict(cfg)
    for key, value in spec.synth.items():
        data = deep_merge(data, nest(key, value))
    return from_dict(SynthConfig, data, source=source, prefix=f"scene[{spec.label}].synth.")


def scene_folder(spec: SceneSpec, scenes_dir: Path) -> Path:
    """Where the spec's capture is (a built-in room's, once synthesized)."""
    if spec.capture is not None:
        return spec.capture
    return scenes_dir / f"{spec.label}-{config_hash(synth_config(spec))[:8]}" / spec.room


def materialize(spec: SceneSpec, scenes_dir: Path) -> Path:
    """The capture folder of ``spec``, synthesizing a built-in room if it is not there yet."""
    folder = scene_folder(spec, scenes_dir)
    if spec.capture is not None:
        if not (folder / "transforms.json").is_file():
            raise ConfigError(str(folder), "transforms.json", "no capture here (the grid's scene.capture)")
        return folder
    if (folder / "transforms.json").is_file():
        return folder
    from lhgs.synth import generate

    staging = folder.parent.with_name(folder.parent.name + ".partial")
    shutil.rmtree(staging, ignore_errors=True)
    generate(spec.room, staging, synth_config(spec))
    folder.parent.mkdir(parents=True, exist_ok=True)
    (staging / spec.room).rename(folder)
    shutil.rmtree(staging, ignore_errors=True)
    return folder
