"""Generation of one synthetic capture folder from a scene and a SynthConfig.

Random streams: one seed sequence per (seed, scene name), split into independent
generators for the sweep jitter, the drift, the white balance, the per-frame prior
parameters and, per frame, the prior noise. Switching one effect off therefore leaves
every other random draw unchanged, and nothing depends on dict order, threads or
the process (scene names are hashed with CRC-32, not Python's salted ``hash``).
"""

from __future__ import annotations

import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from lhgs.config import to_dict
from lhgs.data.capture import Exposure, Intrinsics
from lhgs.data.writer import FrameRecord, write_capture
from lhgs.errors import ConfigError
from lhgs.synth.config import SynthConfig
from lhgs.synth.phone.depth_prior import DepthPriorParams, draw_params, make_depth_prior
from lhgs.synth.phone.drift import apply_drift, drift_walk
from lhgs.synth.phone.exposure import AutoExposure, expose, metered_luminance
from lhgs.synth.phone.normal_prior import make_normal_prior
from lhgs.synth.phone.sweep import frame_interval_s, phone_intrinsics, sweep_poses
from lhgs.synth.render import render_view
from lhgs.synth.room.scene import Scene
from lhgs.synth.room.scenes import SCENES

# Every TEST_EVERY-th frame (index % 8 == 0) is a test view, as in gsplat and CF-3DGS.
TEST_EVERY = 8


def resolve_scene(scene: str | Scene) -> Scene:
    if isinstance(scene, Scene):
        return scene
    if scene not in SCENES:
        raise ConfigError("synth", "scene", f"unknown scene {scene!r} (known: {', '.join(SCENES)})")
    return SCENES[scene]()


def split_of(index: int) -> str:
    return "test" if index % TEST_EVERY == 0 else "train"


def generate(scene: str | Scene, out_dir: str | Path, config: SynthConfig | None = None) -> Path:
    """Write the capture of ``scene`` (a name in SCENES, or a Scene) to ``out_dir/<name>``;
    returns that folder."""
    cfg = config or SynthConfig()
    try:
        cfg.validate()
    except ValueError as err:
        raise ConfigError("synth config", "SynthConfig", str(err)) from None
    scene = resolve_scene(scene)
    root = Path(out_dir) / scene.name
    streams = np.random.SeedSequence([cfg.seed, zlib.crc32(scene.name.encode())]).spawn(5)
    sweep_rng, drift_rng, wb_rng, prior_rng, noise_seq = streams
    intrinsics = phone_intrinsics(cfg.width, cfg.height, cfg.sweep.hfov_deg)
    radius = scene.sweep_radius_m if cfg.sweep.radius_m is None else cfg.sweep.radius_m
    dt = frame_interval_s(cfg.sweep, cfg.frames)
    true_c2w = sweep_poses(scene.sweep_centre_m, radius, cfg.frames, cfg.sweep, np.random.default_rng(sweep_rng))
    device_c2w = apply_drift(true_c2w, *drift_walk(cfg.frames, dt, cfg.drift, np.random.default_rng(drift_rng)))
    rng = np.random.default_rng(prior_rng)
    priors = [draw_params(cfg.depth_prior, len(scene.primitives), rng) for _ in range(cfg.frames)]
    ae = AutoExposure(cfg.exposure, cfg.frames, dt, np.random.default_rng(wb_rng))
    frames = _frames(scene, cfg, intrinsics, true_c2w, device_c2w, dt, priors, ae, noise_seq.spawn(cfg.frames))
    write_capture(root, intrinsics, frames, _scene_info(scene, cfg, radius, dt, priors), cfg.depth_prior.space)
    return root


def _frames(
    scene: Scene,
    cfg: SynthConfig,
    intrinsics: Intrinsics,
    true_c2w: np.ndarray,
    device_c2w: np.ndarray,
    dt: float,
    priors: list[DepthPriorParams],
    ae: AutoExposure,
    noise_seqs: list[np.random.SeedSequence],
) -> Iterator[FrameRecord]:
    """One frame at a time, so that memory stays bounded however many frames there are."""
    for i in range(cfg.frames):
        view = render_view(scene, true_c2w[i], intrinsics, cfg.spp, cfg.chunk_rays)
        gain = ae.next_gain(metered_luminance(view.radiance))
        noise = np.random.default_rng(noise_seqs[i])
        maps = {
            "depth_file_path": view.depth_z_m,
            "normal_file_path": view.normal_gl,
            "prior_depth_file_path": make_depth_prior(view.depth_z_m, view.object_id, priors[i], cfg.depth_prior,
                                                      noise),
            "prior_normal_file_path": make_normal_prior(view.normal_gl, intrinsics, cfg.normal_prior, noise),
        }
        yield FrameRecord(
            image=expose(view.radiance, gain),
            c2w_gl=device_c2w[i],
            split=split_of(i),
            gt_c2w_gl=true_c2w[i],
            maps=maps,
            exposure=Exposure(tuple(float(g) for g in gain), (0.0, 0.0, 0.0)),
            timestamp=i * dt,
        )


def _scene_info(scene: Scene, cfg: SynthConfig, radius_m: float, dt: float,
                priors: list[DepthPriorParams]) -> dict[str, Any]:
    return {
        "generator": "lhgs.synth",
        "scene": scene.name,
        "seed": cfg.seed,
        "config": to_dict(cfg),
        "room_size_m": list(scene.room_size_m),
        "sweep_centre_m": list(scene.sweep_centre_m),
        "sweep_radius_m": radius_m,
        "frame_interval_s": dt,
        # Object ids of the renders index this list (shell first: floor, ceiling, walls).
        "objects": scene.object_names(),
        "depth_prior": {
            "space": cfg.depth_prior.space,
            "scale": [p.scale for p in priors],
            "shift": [p.shift for p in priors],
            "lowfreq_rel": cfg.depth_prior.lowfreq_rel,
            "object_offset_m": cfg.depth_prior.object_offset_m,
            "noise_rel": cfg.depth_prior.noise_rel,
            "edge_blur_sigma_px": cfg.depth_prior.edge_blur_sigma_frac * cfg.width,
        },
        "normal_prior": {
            "noise_deg": cfg.normal_prior.noise_deg,
            "blur_sigma_px": cfg.normal_prior.blur_sigma_frac * cfg.width,
        },
    }
