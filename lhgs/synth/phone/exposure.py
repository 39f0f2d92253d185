"""Auto-exposure and white-balance drift of a phone camera, and the image it then writes.

Per frame the camera meters the scene's mean luminance, moves its gain a fraction of the
way (a first-order lag) towards the gain that would bring that luminance to its target,
and multiplies red and blue by slowly wandering white-balance factors. The observed value
``gain * radiance`` (linear, per channel; the bias is zero) is then clipped, sRGB-encoded
and quantised to 8 bits.
"""

from __future__ import annotations

import math

import numpy as np

from lhgs.data.writer import quantize_8bit
from lhgs.synth.config import ExposureConfig
from lhgs.synth.srgb import linear_to_srgb, luminance


def metered_luminance(radiance: np.ndarray) -> float:
    """Linear radiance [H, W, 3] -> the AE's meter reading: mean luminance with every pixel
    clipped at 1, so a blown-out window weighs like white, not like the sun."""
    return float(np.minimum(luminance(radiance), 1.0).mean())


class AutoExposure:
    """Per-frame gains of one capture, fed the frames' meter readings in capture order.

    The white-balance walk is drawn up front, so the random stream does not depend on the
    rendered images.
    """

    def __init__(self, cfg: ExposureConfig, frames: int, dt_s: float, rng: np.random.Generator):
        self.cfg = cfg
        # Fraction of the remaining gap the AE closes per frame, from its time constant.
        self.step = 1.0 if cfg.lag_s == 0 else 1.0 - math.exp(-dt_s / cfg.lag_s)
        walk = cfg.wb_walk_per_sqrt_s * math.sqrt(dt_s) * rng.standard_normal((frames, 2))
        walk[0] = 0.0
        log_rb = np.cumsum(walk, axis=0)
        self.log_wb = np.stack([log_rb[:, 0], np.zeros(frames), log_rb[:, 1]], axis=-1)  # [N, 3]
        self.log_gain: float | None = None
        self.frame = 0

    def next_gain(self, metered: float) -> np.ndarray:
        """Meter reading of the next frame -> its per-channel gain [3]."""
        target = self.cfg.strength * math.log(self.cfg.target_luminance / max(metered, 1e-6))
        if self.log_gain is None:
            self.log_gain = target  # the AE has settled before recording starts
        else:
            self.log_gain += self.step * (target - self.log_gain)
        gain = np.exp(self.log_gain + self.log_wb[self.frame])
        self.frame += 1
        return gain


def expose(radiance: np.ndarray, gain: np.ndarray) -> np.ndarray:
    """Linear radiance [H, W, 3] and per-channel gain [3] -> uint8 sRGB image [H, W, 3]."""
    return quantize_8bit(linear_to_srgb(radiance * gain.astype(np.float32)))
