"""Depth Anything V2 (Yang et al. 2024) through the `transformers` implementation, loaded from a
local folder only: the folder a `save_pretrained` (or a Hugging Face snapshot) leaves, with
`config.json`, the weights and `preprocessor_config.json`. Offline mode is forced before
`transformers` is imported, so nothing is ever fetched.

The relative checkpoints predict an affine-invariant inverse depth (larger = nearer), written
with ``prior_depth_space = "inverse"``; the metric ones (``depth_estimation_type = "metric"`` in
their config) predict metres, written as ``"depth"``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lhgs.data.writer import quantize_8bit
from lhgs.errors import LhgsError

CONFIG = "config.json"
PROCESSOR = "preprocessor_config.json"
WEIGHTS = ("model.safetensors", "pytorch_model.bin")


class WeightsError(LhgsError):
    """A weights folder that does not hold what a model needs: one line naming the folder and files."""


@dataclass
class DepthAnything:
    model: object  # transformers' DepthAnythingForDepthEstimation
    processor: object  # its image processor
    space: str  # "inverse" (relative checkpoints) or "depth" (metric ones)
    device: str
    source: str  # what the capture records as the prior's source

    @classmethod
    def from_folder(cls, folder: str | Path, device: str = "cpu") -> DepthAnything:
        folder = Path(folder)
        check_folder(folder)
        os.environ["HF_HUB_OFFLINE"] = "1"  # before transformers reads its settings
        os.environ["TRANSFORMERS_OFFLINE"] = "1"
        try:
            from transformers import AutoImageProcessor, AutoModelForDepthEstimation
        except ImportError as err:
            raise WeightsError(f"depth_anything_v2 needs the 'transformers' package ({err}); "
                               "install lhgs with its 'priors' extra") from None
        model = AutoModelForDepthEstimation.from_pretrained(folder, local_files_only=True).to(device).eval()
        # the processor its folder names, as saved (no switch to a "fast" one between versions)
        processor = AutoImageProcessor.from_pretrained(folder, local_files_only=True, use_fast=False)
        metric = getattr(model.config, "depth_estimation_type", "relative") == "metric"
        return cls(model, processor, "depth" if metric else "inverse", device,
                   f"depth_anything_v2 ({'metric' if metric else 'relative'}, {folder.name})")

    def predict(self, images: Iterable[np.ndarray], batch_size: int = 4) -> Iterator[np.ndarray]:
        """[H, W] float32 predictions, one per image [H, W, 3] (float sRGB in [0, 1]), at each
        image's size (inverse ones >= 0, 0 = no value); computed ``batch_size`` images at a time."""
        import torch

        batch: list[np.ndarray] = []
        for image in images:
            batch.append(image)
            if len(batch) == batch_size:
                yield from self._batch(batch, torch)
                batch = []
        if batch:
            yield from self._batch(batch, torch)

    def _batch(self, images: list[np.ndarray], torch) -> list[np.ndarray]:
        inputs = self.processor(images=[quantize_8bit(im) for im in images], return_tensors="pt").to(self.device)
        with torch.inference_mode():
            outputs = self.model(**inputs)
        sizes = [im.shape[:2] for im in images]
        found = self.processor.post_process_depth_estimation(outputs, target_sizes=sizes)
        maps = [f["predicted_depth"].float().cpu().numpy().astype(np.float32) for f in found]
        # The resize to the image's size overshoots a little next to 0 (the far end of an inverse
        # prior): a value below 0 means no depth there, 0 in the capture format.
        return [np.maximum(m, 0.0) for m in maps] if self.space == "inverse" else maps


def check_folder(folder: Path) -> None:
    """Raises WeightsError unless ``folder`` holds a transformers depth model's files."""
    expected = f"{CONFIG}, {PROCESSOR} and one of {' / '.join(WEIGHTS)}"
    if not folder.is_dir():
        raise WeightsError(f"{folder}: no such folder; --weights must be a local folder holding {expected} "
                           "(nothing is downloaded)")
    missing = [name for name in (CONFIG, PROCESSOR) if not (folder / name).is_file()]
    if not any((folder / w).is_file() for w in WEIGHTS):
        missing.append(" / ".join(WEIGHTS))
    if missing:
        raise WeightsError(f"{folder}: missing {', '.join(missing)}; a Depth Anything V2 folder holds {expected}")
    try:
        model_type = json.loads((folder / CONFIG).read_text()).get("model_type")
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise WeightsError(f"{folder / CONFIG}: not valid JSON ({err})") from None
    if model_type != "depth_anything":
        raise WeightsError(f"{folder / CONFIG}: model_type = {model_type!r}; expected 'depth_anything' "
                           "(a Depth Anything V2 checkpoint)")
