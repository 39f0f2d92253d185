"""What the evaluation of a run does: its curve points, test-time refinement and LPIPS weights."""

from __future__ import annotations

from dataclasses import dataclass, field

from lhgs.config import require_positive
from lhgs.eval.metrics.lpips import LPIPSConfig
from lhgs.pose.residual import ResidualPose
from lhgs.tone.affine import AffineTone


@dataclass(frozen=True)
class EvalConfig:
    # Paper steps between two points of curve.csv (test PSNR/SSIM against training time).
    curve_every: int = 1000
    # Test-time refinement steps, every test view at once (the paper: 20k, after CF-3DGS).
    ttr_steps: int = 20000
    # Test-time refinement of test views' poses and tones; no view is held (no gauge: the
    # Gaussians are frozen). Same learning rates as training's corrections.
    ttr_pose: ResidualPose = field(default_factory=lambda: ResidualPose(hold_first=False))
    ttr_tone: AffineTone = field(default_factory=lambda: AffineTone(hold_first=False))
    # LPIPS weights (local files); unset: LPIPS is recorded as unavailable, with the reason.
    lpips: LPIPSConfig = field(default_factory=LPIPSConfig)

    def validate(self) -> None:
        require_positive(self, "curve_every")
        if self.ttr_steps < 0:
            raise ValueError(f"ttr_steps = {self.ttr_steps}: must be >= 0")
