"""Named quality levels of the synthetic monocular priors: ``ideal``, ``good``, ``typical``
(the default) and ``poor``, each a preset over the depth and normal prior configs.

The per-frame scale and shift (and the prior's space) are not part of a level: a relative
network has them whatever its quality. Each level documents the error its priors measure
(``PriorLevel.abs_rel`` and ``normal_deg``, tested on generated frames):

- depth: the mean over pixels of |z_fit - z| / z, after the least-squares affine map of each
  frame in the prior's own space (``lhgs.data.prior_depth.fit_affine``), the number
  relative-depth papers report as AbsRel; the median over frames (at ``poor`` a frame of
  narrow depth range can fit a flipped map, whose AbsRel says nothing of the level);
- normals: the mean angle between prior and true normals, degrees, averaged over frames.

Where the values come from (``docs/decisions.md``, "Prior-quality levels"): zero-shot
relative depth on indoor benchmarks after the per-image affine fit, Depth Anything
(Yang et al. 2024) NYUv2 AbsRel 4.3 % (ViT-L) to 5.3 % (ViT-S), Marigold (Ke et al. 2024)
NYUv2 5.5 %, ScanNet 6.4 %, with the largest errors on blank walls; DSINE (Bae and Davison
2024) normals 16 degrees mean and 8 median on NYUv2 and ScanNet, smaller on large planes.
Those benchmark figures also hold the ground truth's own error (Kinect depth, ~1-3 %) and
every depth boundary; a network's smooth bend of a blank wall is what the scaffold meets. So
``typical`` is a smooth distortion of up to 10 % (about 2.5 % AbsRel with the noise, offsets
and blur), the level we met on path-traced rooms of an independent renderer (up to 8 %, 1 %
noise, 5 degree normals) and the order of the published errors; ``good`` is the generator's
earlier default (milder than published models), ``poor`` twice ``typical`` (an older or
smaller network).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from lhgs.synth.config import SynthConfig


@dataclass(frozen=True)
class PriorLevel:
    depth: dict  # DepthPriorConfig fields
    normal: dict  # NormalPriorConfig fields
    # The documented ranges of a capture's measured errors over its frames (see above; single
    # frames spread wider: a frame facing a near object under a large wave).
    abs_rel: tuple[float, float]
    normal_deg: tuple[float, float]


PRIOR_LEVELS: dict[str, PriorLevel] = {
    "ideal": PriorLevel(
        depth=dict(lowfreq_rel=0.0, object_offset_m=0.0, noise_rel=0.0, edge_blur_sigma_frac=0.0),
        normal=dict(noise_deg=0.0, blur_sigma_frac=0.0, noise_corr_sigma_frac=0.0),
        abs_rel=(0.0, 1e-4), normal_deg=(0.0, 0.1),
    ),
    "good": PriorLevel(
        depth=dict(lowfreq_rel=0.03, object_offset_m=0.03, noise_rel=0.005, edge_blur_sigma_frac=1.0 / 160.0),
        normal=dict(noise_deg=6.0, blur_sigma_frac=1.0 / 160.0, noise_corr_sigma_frac=2.0 / 160.0),
        abs_rel=(0.005, 0.011), normal_deg=(5.5, 7.0),
    ),
    "typical": PriorLevel(
        depth=dict(lowfreq_rel=0.10, object_offset_m=0.06, noise_rel=0.01, edge_blur_sigma_frac=1.5 / 160.0),
        normal=dict(noise_deg=8.0, blur_sigma_frac=1.5 / 160.0, noise_corr_sigma_frac=3.0 / 160.0),
        abs_rel=(0.018, 0.032), normal_deg=(8.0, 10.0),
    ),
    "poor": PriorLevel(
        depth=dict(lowfreq_rel=0.20, object_offset_m=0.12, noise_rel=0.02, edge_blur_sigma_frac=2.5 / 160.0),
        normal=dict(noise_deg=12.0, blur_sigma_frac=2.5 / 160.0, noise_corr_sigma_frac=4.0 / 160.0),
        abs_rel=(0.035, 0.065), normal_deg=(12.0, 15.0),
    ),
}
DEFAULT_LEVEL = "typical"


def with_prior_level(cfg: SynthConfig, level: str) -> SynthConfig:
    """``cfg`` with the depth and normal priors of ``level`` (scale, shift and space kept)."""
    if level not in PRIOR_LEVELS:
        raise ValueError(f"prior level {level!r}: known levels are {', '.join(PRIOR_LEVELS)}")
    preset = PRIOR_LEVELS[level]
    return dataclasses.replace(
        cfg,
        depth_prior=dataclasses.replace(cfg.depth_prior, **preset.depth),
        normal_prior=dataclasses.replace(cfg.normal_prior, **preset.normal),
    )

