"""Residual pose refinement (LighthouseGS §3.3, after PoRF): a learned per-frame correction
left-multiplied onto the device pose, Π̃_t = ΔΠ_t · Π_t.

Π_t is the OpenCV world-to-camera matrix, so ΔΠ_t acts in the camera frame: its rotation turns
the camera about its own centre and its translation moves it along the camera axes, which is
how ARKit drift looks from the phone. ΔΠ_t = [R(q_t) | τ_t] with q_t a quaternion (identity at
start) and τ_t a translation in metres (zero at start); both learn from the photometric loss
through the renderer's viewmat gradients.

Gauge: the scene and all poses can move together without changing any image. The first
training frame's residual is held at identity, which pins the world's rotation and translation
to that frame's device pose; the scale is pinned by the initial points (the scaffold's metric
scale), which the residuals cannot rescale.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor, nn

from lhgs.config import require_positive
from lhgs.context.decaying_adam import DecayingAdam
from lhgs.registry import register
from lhgs.render.camera.covariance import quat_to_rotmat


@register("pose", "residual")
@dataclass(frozen=True)
class ResidualPose:
    # Adam lr of the quaternion (w, x, y, z; a step of 1e-3 in x, y or z turns about 0.11 deg).
    # The paper gives none. gsplat's camera optimiser uses 1e-5, tuned for COLMAP poses that
    # are already right; ARKit drifts by degrees and centimetres over a sweep, which 1e-5 would
    # need ~10^5 steps to undo, while 1e-3 covers it within the cpu profile and still settles
    # through the decay below.
    rot_lr: float = 1e-3
    # Adam lr of the translation (metres per step at most): 1 mm, for drift of a few centimetres.
    trans_lr: float = 1e-3
    # Both lrs decay exponentially to this fraction of their start over the run, as the means'.
    lr_final_ratio: float = 0.01
    # Hold the first frame's residual at identity (the gauge, see the module docstring).
    hold_first: bool = True

    def validate(self) -> None:
        require_positive(self, "rot_lr", "trans_lr", "lr_final_ratio")

    def has_effect(self, facts) -> bool:
        """Whether refining poses can change anything on a scene (``lhgs.sweep.facts.SceneFacts``):
        not where the device poses are the true ones."""
        return not facts.poses_exact

    def build(self, n_frames: int) -> PoseResidual:
        return PoseResidual(n_frames, self.hold_first)

    def optimizer(self, module: PoseResidual, total_steps: int) -> DecayingAdam:
        return DecayingAdam([
            {"params": [module.quats], "lr": self.rot_lr, "name": "pose_quats"},
            {"params": [module.trans], "lr": self.trans_lr, "name": "pose_trans"},
        ], total_steps, self.lr_final_ratio)


class PoseResidual(nn.Module):
    """Per-frame residuals ``quats`` [F, 4] (w, x, y, z) and ``trans`` [F, 3] (metres)."""

    def __init__(self, n_frames: int, hold_first: bool = True):
        super().__init__()
        self.quats = nn.Parameter(torch.tensor([1.0, 0.0, 0.0, 0.0]).repeat(n_frames, 1))
        self.trans = nn.Parameter(torch.zeros(n_frames, 3))
        held = torch.zeros(n_frames, dtype=torch.bool)
        if n_frames > 0:  # a capture without test views builds its test poses empty
            held[0] = hold_first
        self.register_buffer("held", held)

    def deltas(self, frame_ids: Tensor) -> Tensor:
        """[C, 4, 4] camera-frame corrections ΔΠ of frames ``frame_ids`` [C]."""
        held = self.held[frame_ids][:, None]
        quats = torch.where(held, torch.tensor([1.0, 0.0, 0.0, 0.0]), self.quats[frame_ids])
        trans = torch.where(held, 0.0, self.trans[frame_ids])
        top = torch.cat([quat_to_rotmat(quats), trans[:, :, None]], dim=2)  # [C, 3, 4]
        bottom = torch.tensor([0.0, 0.0, 0.0, 1.0]).expand(len(frame_ids), 1, 4)
        return torch.cat([top, bottom], dim=1)

    def rows(self) -> dict[str, Tensor]:
        """Effective per-frame values (held frames at identity), for interpolation to other frames."""
        held = self.held[:, None]
        quats = torch.where(held, torch.tensor([1.0, 0.0, 0.0, 0.0]), self.quats.detach())
        return {"quats": torch.nn.functional.normalize(quats, dim=-1),
                "trans": torch.where(held, 0.0, self.trans.detach())}

    def set_rows(self, rows: dict[str, Tensor]) -> None:
        with torch.no_grad():
            for name, value in rows.items():
                getattr(self, name).copy_(value)

    def forward(self, viewmats: Tensor, frame_ids: Tensor) -> Tensor:
        """Corrected world-to-camera [C, 4, 4] of device ``viewmats`` [C, 4, 4] of frames ``frame_ids`` [C]."""
        return self.deltas(frame_ids) @ viewmats
