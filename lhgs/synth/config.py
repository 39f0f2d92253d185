"""Configuration of the synthetic capture generator.

Every camera effect has a magnitude here and is off at zero; ``SynthConfig.ideal()``
turns them all off, giving exact priors, device poses equal to the truth and a constant
unit exposure, for analytic tests of other components. Magnitudes that are sizes in the
image are fractions of the image width, so a 1024-pixel render has the same priors as a
160-pixel one.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from lhgs.config import require_non_negative, require_positive


@dataclass
class SweepConfig:
    """The lighthouse sweep: the phone turns on a circle, looking outward."""

    # A full turn, as in the paper's captures; smaller values give a partial sweep.
    sweep_deg: float = 360.0
    # Yaw of the first frame: 0 looks along -z (world y is up).
    start_yaw_deg: float = 0.0
    # Radius of the camera circle; None takes the scene's own (0.2 or 0.3 m by room size).
    radius_m: float | None = None
    # Std of the per-frame camera height noise: a hand holds the phone to about a centimetre.
    height_jitter_m: float = 0.015
    # Std of the per-frame pitch noise: a hand keeps the phone level to a few degrees.
    pitch_jitter_deg: float = 2.0
    # Horizontal field of view of a phone's main camera in landscape.
    hfov_deg: float = 65.0
    # Turning speed; 15 deg/s is a slow, careful panorama turn (a full turn in 24 s). It
    # sets the timestamps, hence the drift and auto-exposure time scales.
    yaw_rate_deg_per_s: float = 15.0

    def validate(self) -> None:
        if not 0.0 < self.sweep_deg <= 360.0:
            raise ValueError(f"sweep_deg = {self.sweep_deg}: must be in (0, 360]")
        if not 10.0 <= self.hfov_deg <= 150.0:
            raise ValueError(f"hfov_deg = {self.hfov_deg}: must be in [10, 150]")
        require_positive(self, "yaw_rate_deg_per_s")
        require_non_negative(self, "radius_m", "height_jitter_m", "pitch_jitter_deg")


@dataclass
class ExposureConfig:
    """Auto-exposure and white-balance drift, applied to linear radiance."""

    # Fraction (in log space) of a change in scene brightness that the AE compensates: 1
    # holds the metered luminance at the target, 0 keeps a fixed unit gain (off). Phones
    # compensate most but not all of it.
    strength: float = 0.8
    # Metered linear luminance the AE aims for: 18 % grey, the photographic convention.
    target_luminance: float = 0.18
    # Time constant of the AE's first-order lag towards its target gain: phones settle in
    # about half a second.
    lag_s: float = 0.5
    # Std of the random-walk increments of the log gains of red and blue (green is the
    # reference) per square-root second: a few per cent over a 24 s sweep.
    wb_walk_per_sqrt_s: float = 0.008

    def validate(self) -> None:
        if not 0.0 <= self.strength <= 1.0:
            raise ValueError(f"strength = {self.strength}: must be in [0, 1]")
        require_positive(self, "target_luminance")
        require_non_negative(self, "lag_s", "wb_walk_per_sqrt_s")


@dataclass
class DriftConfig:
    """ARKit-like device-pose drift: random walks in rotation and translation."""

    # RMS translation increment per second: the ~0.02 m/s ARKit relative-pose drift of
    # Kim et al. (Sensors 2022) that the paper builds its noise on.
    translation_m_per_s: float = 0.02
    # RMS rotation increment per second. Not given by the paper: 0.2 deg/s gives a few
    # degrees over a sweep, what visual-inertial odometry shows after a turn.
    rotation_deg_per_s: float = 0.2

    def validate(self) -> None:
        require_non_negative(self, "translation_m_per_s", "rotation_deg_per_s")


@dataclass
class DepthPriorConfig:
    """The monocular depth prior: ``a_t * f(distorted depth) + b_t`` with f(z) = z (``space``
    "depth", larger = farther) or 1/z ("inverse", larger = nearer, as relative-depth networks).

    The defaults are the ``typical`` level of ``lhgs.synth.phone.prior_levels``, where each value's
    source is given.
    """

    # What the prior is affine in: "depth" (z) or "inverse" (1/z); written to transforms.json
    # as ``prior_depth_space``.
    space: str = "depth"
    # Per-frame scale a_t, log-uniform in this range: relative-depth networks have no scale.
    scale_range: tuple[float, float] = (0.5, 2.0)
    # Per-frame shift b_t of a depth-space prior, uniform in this range (prior units).
    shift_range: tuple[float, float] = (-0.5, 0.5)
    # Per-frame shift b_t of an inverse-space prior, uniform in this range (prior units, 1/m
    # before the scale): non-negative, as a network's disparity, so the prior stays positive.
    inverse_shift_range: tuple[float, float] = (0.0, 0.2)
    # Largest relative error of the smooth low-frequency distortion (waves of at most one
    # cycle per image): monocular depth bends planes by several per cent.
    lowfreq_rel: float = 0.10
    # Largest per-object depth offset (metres, before scaling): objects float or sink a little.
    object_offset_m: float = 0.06
    # Std of the per-pixel noise relative to depth (to 1/z in the inverse space).
    noise_rel: float = 0.01
    # Gaussian sigma smearing depth edges, as a fraction of the image width (1.5 px at 160 px).
    edge_blur_sigma_frac: float = 1.5 / 160.0

    def validate(self) -> None:
        if self.space not in ("depth", "inverse"):
            raise ValueError(f"space = {self.space!r}: must be 'depth' or 'inverse'")
        lo, hi = self.scale_range
        if not 0 < lo <= hi:
            raise ValueError(f"scale_range = {self.scale_range}: need 0 < low <= high")
        if self.shift_range[0] > self.shift_range[1]:
            raise ValueError(f"shift_range = {self.shift_range}: need low <= high")
        if not 0 <= self.inverse_shift_range[0] <= self.inverse_shift_range[1]:
            raise ValueError(f"inverse_shift_range = {self.inverse_shift_range}: need 0 <= low <= high")
        if not 0 <= self.lowfreq_rel < 1:
            raise ValueError(f"lowfreq_rel = {self.lowfreq_rel}: must be in [0, 1)")
        require_non_negative(self, "object_offset_m", "noise_rel", "edge_blur_sigma_frac")


@dataclass
class NormalPriorConfig:
    """The monocular normal prior: blurred true normals plus angular noise (defaults: the
    ``typical`` level of ``lhgs.synth.phone.prior_levels``)."""

    # Mean angle between prior and true normals on flat surfaces (degrees): DSINE-like
    # networks are off by several degrees on walls.
    noise_deg: float = 8.0
    # Gaussian sigma of the blur, as a fraction of the image width (1.5 px at 160 px).
    blur_sigma_frac: float = 1.5 / 160.0
    # Correlation length (Gaussian sigma) of the noise, as a fraction of the image width:
    # network errors are smooth over a few pixels, not independent per pixel.
    noise_corr_sigma_frac: float = 3.0 / 160.0

    def validate(self) -> None:
        if not 0 <= self.noise_deg < 60:
            raise ValueError(f"noise_deg = {self.noise_deg}: must be in [0, 60)")
        require_non_negative(self, "blur_sigma_frac", "noise_corr_sigma_frac")


@dataclass
class SynthConfig:
    # Image size in pixels: small enough for tests on a CPU; the paper's is 1024 x 1024.
    width: int = 160
    height: int = 120
    # Frames in the sweep: 48 tests quickly; the paper uses 100.
    frames: int = 48
    seed: int = 0
    # Supersamples per pixel (a square number): 4 anti-aliases edges at test resolutions.
    spp: int = 4
    # Rays cast at once: bounds memory (about 100 bytes per ray) at any resolution.
    chunk_rays: int = 1 << 16
    sweep: SweepConfig = field(default_factory=SweepConfig)
    exposure: ExposureConfig = field(default_factory=ExposureConfig)
    drift: DriftConfig = field(default_factory=DriftConfig)
    depth_prior: DepthPriorConfig = field(default_factory=DepthPriorConfig)
    normal_prior: NormalPriorConfig = field(default_factory=NormalPriorConfig)

    def validate(self) -> None:
        if self.width < 8 or self.height < 8:
            raise ValueError(f"image size {self.width}x{self.height}: must be at least 8x8")
        if self.frames < 2:
            raise ValueError(f"frames = {self.frames}: a sweep needs at least 2")
        if self.spp < 1 or math.isqrt(self.spp) ** 2 != self.spp:
            raise ValueError(f"spp = {self.spp}: must be a square number (4, 9, 16, ...)")
        if self.chunk_rays < self.width:
            raise ValueError(f"chunk_rays = {self.chunk_rays}: must hold at least one image row ({self.width})")
        for part in (self.sweep, self.exposure, self.drift, self.depth_prior, self.normal_prior):
            part.validate()

    @classmethod
    def ideal(cls, **overrides) -> SynthConfig:
        """All camera effects off: exact priors, no drift, constant unit exposure."""
        cfg = cls(
            exposure=ExposureConfig(strength=0.0, wb_walk_per_sqrt_s=0.0),
            drift=DriftConfig(translation_m_per_s=0.0, rotation_deg_per_s=0.0),
            depth_prior=DepthPriorConfig(scale_range=(1.0, 1.0), shift_range=(0.0, 0.0), inverse_shift_range=(0.0, 0.0),
                                         lowfreq_rel=0.0, object_offset_m=0.0, noise_rel=0.0, edge_blur_sigma_frac=0.0),
            normal_prior=NormalPriorConfig(noise_deg=0.0, blur_sigma_frac=0.0, noise_corr_sigma_frac=0.0),
        )
        return dataclasses.replace(cfg, **overrides)

