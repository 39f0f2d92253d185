"""Pinhole cameras of a set of frames, in the renderer's convention."""

from __future__ import annotations

from dataclasses import dataclass

from torch import Tensor


@dataclass
class Cameras:
    viewmats: Tensor  # [F, 4, 4] OpenCV world-to-camera, metres
    Ks: Tensor  # [F, 3, 3] pixels
    width: int
    height: int

    def __len__(self) -> int:
        return int(self.viewmats.shape[0])
