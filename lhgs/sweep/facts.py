"""What a scene has, read from its metadata alone (no image is read, nothing is computed), so
that a planner can tell which modules have any effect there:

- ``exposure_varies``: the per-frame tone changes (false only when every frame records the same
  exposure, or the generator's auto-exposure and white-balance walk are off);
- ``poses_exact``: the device poses are the true ones (every frame's equals its ground truth,
  or the generator's drift is off);
- ``prior_depth`` / ``prior_normal``: every frame has that monocular prior.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lhgs.sweep.grid import SceneSpec


@dataclass(frozen=True)
class SceneFacts:
    exposure_varies: bool = True
    poses_exact: bool = False
    prior_depth: bool = True
    prior_normal: bool = True


def facts_of(spec: SceneSpec) -> SceneFacts:
    """The facts of a spec: from the generator config of a built-in room (before any
    synthesis), from ``transforms.json`` of a capture."""
    if spec.capture is None:
        from lhgs.sweep.scenes import synth_config

        cfg = synth_config(spec)
        return SceneFacts(
            exposure_varies=cfg.exposure.strength > 0 or cfg.exposure.wb_walk_per_sqrt_s > 0,
            poses_exact=cfg.drift.translation_m_per_s == 0 and cfg.drift.rotation_deg_per_s == 0,
        )
    from lhgs.data.capture import Capture
    from lhgs.data.validate import validate_capture

    validate_capture(spec.capture)  # before the sweep writes anything
    return capture_facts(Capture.load(spec.capture))


def capture_facts(capture) -> SceneFacts:
    frames = capture.frames
    exposures = [f.exposure for f in frames]
    if frames and all(e is not None for e in exposures):
        first = exposures[0]
        varies = any(not (np.allclose(e.gain, first.gain, atol=1e-6) and np.allclose(e.bias, first.bias, atol=1e-6))
                     for e in exposures)
    else:
        varies = True  # unrecorded: a phone's auto-exposure may have changed it
    exact = bool(frames) and all(f.gt_c2w_gl is not None and np.allclose(f.c2w_gl, f.gt_c2w_gl, atol=1e-9)
                                 for f in frames)
    return SceneFacts(exposure_varies=varies, poses_exact=exact,
                      prior_depth=capture.has("prior_depth_file_path"),
                      prior_normal=capture.has("prior_normal_file_path"))
