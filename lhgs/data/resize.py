"""Images and maps brought to a run's resolution: the one resize that training and scoring share."""

from __future__ import annotations

import cv2
import numpy as np


def resize(arr: np.ndarray, size: tuple[int, int], interpolation: int = cv2.INTER_AREA) -> np.ndarray:
    """``arr`` [H, W, ...] at ``size`` (W, H); the area filter by default, as training reads images."""
    if (arr.shape[1], arr.shape[0]) == size:
        return arr
    return cv2.resize(arr, size, interpolation=interpolation)
