"""sRGB transfer function and luminance, the link between linear radiance and 8-bit images."""

from __future__ import annotations

import numpy as np

# Rec. 709 / sRGB primaries: weights of linear R, G, B in relative luminance Y.
LUMA_WEIGHTS = np.array([0.2126, 0.7152, 0.0722], dtype=np.float32)


def linear_to_srgb(linear: np.ndarray) -> np.ndarray:
    """Linear values in [0, 1] (any shape) -> sRGB-encoded values in [0, 1] (IEC 61966-2-1)."""
    x = np.clip(linear, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055).astype(np.float32)


def srgb_to_linear(srgb: np.ndarray) -> np.ndarray:
    """sRGB-encoded values in [0, 1] (any shape) -> linear values in [0, 1]."""
    x = np.clip(srgb, 0.0, 1.0)
    return np.where(x <= 0.04045, x / 12.92, np.power((x + 0.055) / 1.055, 2.4)).astype(np.float32)


def luminance(linear_rgb: np.ndarray) -> np.ndarray:
    """Linear RGB [..., 3] -> relative luminance [...]."""
    return linear_rgb @ LUMA_WEIGHTS
