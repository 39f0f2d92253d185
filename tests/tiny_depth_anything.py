"""A Depth Anything V2 of random weights, small enough to run in a test, saved as a local
folder the way `save_pretrained` leaves a real checkpoint (config, weights, image processor)."""

from __future__ import annotations

from pathlib import Path

import torch


def save_tiny_depth_anything(folder: Path, metric: bool = False) -> Path:
    from transformers import DepthAnythingConfig, DepthAnythingForDepthEstimation, Dinov2Config, DPTImageProcessor

    torch.manual_seed(0)
    backbone = Dinov2Config(hidden_size=32, num_hidden_layers=4, num_attention_heads=2, intermediate_size=64,
                            patch_size=14, image_size=56, out_features=["stage1", "stage2", "stage3", "stage4"],
                            reshape_hidden_states=False)
    config = DepthAnythingConfig(backbone_config=backbone, reassemble_hidden_size=32, neck_hidden_sizes=[16] * 4,
                                 fusion_hidden_size=16, head_hidden_size=16, patch_size=14,
                                 depth_estimation_type="metric" if metric else "relative")
    DepthAnythingForDepthEstimation(config).save_pretrained(folder)
    # The published checkpoints' processor: aspect kept, sides multiples of the patch, ImageNet statistics.
    DPTImageProcessor(size={"height": 56, "width": 56}, keep_aspect_ratio=True, ensure_multiple_of=14, do_pad=False,
                      image_mean=[0.485, 0.456, 0.406], image_std=[0.229, 0.224, 0.225]).save_pretrained(folder)
    return folder
