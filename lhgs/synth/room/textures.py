"""Surface textures: functions from surface coordinates (metres) to linear RGB reflectance.

Strong texture is what gives feature matchers and photometric losses something to hold
on to, so the rooms mix large untextured painted surfaces with a few textured items:
procedural wood, checker and book-spine patterns, and photographs shipped inside
scikit-image (nothing is downloaded).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from typing import Protocol

import numpy as np

from lhgs.synth.srgb import srgb_to_linear

RGB = tuple[float, float, float]


class Texture(Protocol):
    def sample(self, uv: np.ndarray) -> np.ndarray:
        """Surface coordinates [2, M] in metres -> linear reflectance multipliers [M, 3]."""
        ...


def _hash01(i: np.ndarray, salt: int) -> np.ndarray:
    """Integer cell indices [M] -> reproducible pseudo-random values in [0, 1) [M]: each
    plank or book gets its own tone without any global random state."""
    x = (i.astype(np.int64) * 2654435761 + salt * 40503) % 4294967296
    x = (x ^ (x >> 13)) * 1274126177 % 4294967296
    return ((x ^ (x >> 16)) % 65536 / 65536.0).astype(np.float32)


@cache
def _skimage_linear(name: str) -> np.ndarray:
    """A scikit-image sample image by name -> [H, W, 3] float32 linear RGB."""
    from skimage import data

    img = getattr(data, name)()
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=-1)
    return srgb_to_linear(img[..., :3].astype(np.float32) / 255.0)


@dataclass(frozen=True)
class ImageTexture:
    """A ``skimage.data`` image spanning ``size_m`` (u, v) from the surface's uv origin; tiled
    when ``repeat``, else clamped at its border (a picture covering its frame)."""

    image: str
    size_m: tuple[float, float]
    repeat: bool = False

    def sample(self, uv: np.ndarray) -> np.ndarray:
        img = _skimage_linear(self.image)
        h, w = img.shape[:2]
        s = uv[0] / self.size_m[0]
        # Image rows run downwards while v (height on walls) runs upwards.
        t = 1.0 - uv[1] / self.size_m[1]
        if self.repeat:
            s, t = s % 1.0, t % 1.0
        col = np.clip((s * w).astype(np.int64), 0, w - 1)
        row = np.clip((t * h).astype(np.int64), 0, h - 1)
        return img[row, col]


@dataclass(frozen=True)
class Checker:
    cell_m: float
    colour_a: RGB
    colour_b: RGB

    def sample(self, uv: np.ndarray) -> np.ndarray:
        parity = (np.floor(uv[0] / self.cell_m) + np.floor(uv[1] / self.cell_m)) % 2
        return np.where(parity[:, None] == 0, np.float32(self.colour_a), np.float32(self.colour_b)).astype(np.float32)


@dataclass(frozen=True)
class Planks:
    """Wooden floor boards along u: per-board tone and a fine grain."""

    width_m: float
    length_m: float
    salt: int = 0

    def sample(self, uv: np.ndarray) -> np.ndarray:
        row = np.floor(uv[1] / self.width_m)
        # Boards in neighbouring rows are staggered by half a length, as laid in practice.
        col = np.floor(uv[0] / self.length_m + 0.5 * (row % 2))
        board = row.astype(np.int64) * 7919 + col.astype(np.int64)
        tone = 0.75 + 0.5 * _hash01(board, self.salt)
        grain = 1.0 + 0.12 * np.sin(uv[1] * 180.0 + 6.0 * np.sin(uv[0] * 3.1 + board))
        seam = np.minimum(uv[1] / self.width_m - row, 1.0 - (uv[1] / self.width_m - row)) < 0.04
        value = np.where(seam, 0.35, tone * grain).astype(np.float32)
        return value[:, None] * np.float32([0.55, 0.36, 0.2])


@dataclass(frozen=True)
class BookSpines:
    """Vertical bands of random width-class and colour along u: a row of books."""

    spine_m: float
    salt: int = 0

    def sample(self, uv: np.ndarray) -> np.ndarray:
        idx = np.floor(uv[0] / self.spine_m).astype(np.int64)
        palette = np.float32([[0.6, 0.1, 0.08], [0.08, 0.2, 0.5], [0.1, 0.4, 0.15], [0.7, 0.6, 0.2], [0.5, 0.5, 0.5],
                              [0.05, 0.05, 0.05]])
        colour = palette[(_hash01(idx, self.salt) * len(palette)).astype(np.int64)]
        # A light band near the top of each spine: the title label.
        band = (np.abs(np.sin(uv[1] * 40.0)) > 0.95)[:, None]
        return np.where(band, np.float32(0.8), colour).astype(np.float32)
