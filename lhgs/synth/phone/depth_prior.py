"""The synthetic monocular depth prior.

    depth space:    prior = a_t * smear(z' + noise) + b_t
    inverse space:  prior = a_t * smear(1 / z' + noise) + b_t,   z' = z (1 + wave(u, v)) + offset[object]

with a per-frame scale a_t > 0 and shift b_t (so only an affine map relates prior and depth,
or inverse depth, as for a relative-depth network), a smooth wave of at most ``lowfreq_rel``
relative amplitude, a per-object offset of at most ``object_offset_m``, Gaussian noise of
``noise_rel`` relative std and a Gaussian smear of depth edges. In the inverse space the noise
and the smear act on 1/z', where a network makes them.

Per-frame parameters are drawn up front (they go into ``scene_info``); the pixel noise is
drawn while the frame is made. Every draw happens whatever the magnitudes, so switching one
effect off leaves the others' random values unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter

from lhgs.synth.config import DepthPriorConfig

# Number of plane waves summed into the low-frequency distortion.
N_WAVES = 3


@dataclass(frozen=True)
class DepthPriorParams:
    scale: float  # a_t
    shift: float  # b_t
    waves: np.ndarray  # [N_WAVES, 3] frequency (cycles per image width) along u and v, phase (radians)
    offsets_m: np.ndarray  # [n_objects] per-object depth offset, metres


def draw_params(cfg: DepthPriorConfig, n_objects: int, rng: np.random.Generator) -> DepthPriorParams:
    lo, hi = cfg.scale_range
    scale = math.exp(rng.uniform(math.log(lo), math.log(hi)))
    # One draw in either space, so the other effects' random values do not depend on the space.
    shift = rng.uniform(*(cfg.shift_range if cfg.space == "depth" else cfg.inverse_shift_range))
    freqs = rng.uniform(-1.0, 1.0, size=(N_WAVES, 2))
    phases = rng.uniform(0.0, 2.0 * math.pi, size=(N_WAVES, 1))
    offsets = cfg.object_offset_m * rng.uniform(-1.0, 1.0, size=n_objects)
    return DepthPriorParams(float(scale), float(shift), np.concatenate([freqs, phases], axis=1), offsets)


def low_frequency_wave(params: DepthPriorParams, height: int, width: int, amplitude: float) -> np.ndarray:
    """[H, W] smooth relative distortion with |value| <= amplitude."""
    u = (np.arange(width) + 0.5) / width
    v = (np.arange(height) + 0.5) / width  # same unit along both axes: cycles per image width
    field = np.zeros((height, width))
    for fu, fv, phase in params.waves:
        field += np.cos(2.0 * math.pi * (fu * u[None, :] + fv * v[:, None]) + phase)
    return (amplitude / N_WAVES) * field


def make_depth_prior(depth_m: np.ndarray, object_id: np.ndarray, params: DepthPriorParams, cfg: DepthPriorConfig,
                     rng: np.random.Generator) -> np.ndarray:
    """True z-depth [H, W] (metres) and object ids [H, W] -> prior [H, W] float32 in ``cfg.space``."""
    H, W = depth_m.shape
    distorted = depth_m * (1.0 + low_frequency_wave(params, H, W, cfg.lowfreq_rel))
    distorted += np.where(object_id >= 0, params.offsets_m[np.maximum(object_id, 0)], 0.0)
    if cfg.space == "inverse":
        distorted = 1.0 / np.maximum(distorted, 1e-3)  # offsets never push a surface that near
        distorted += cfg.noise_rel * distorted * rng.standard_normal((H, W))
    else:
        distorted += cfg.noise_rel * depth_m * rng.standard_normal((H, W))
    sigma_px = cfg.edge_blur_sigma_frac * W
    if sigma_px > 0:
        distorted = gaussian_filter(distorted, sigma_px, mode="nearest")
    return (params.scale * distorted + params.shift).astype(np.float32)
