"""Per-frame affine colour correction (LighthouseGS §3.3): Ĩ_t = w_t · Î_t + b_t per channel,
applied to the render before the loss, to absorb auto-exposure and white-balance changes.

It acts on display (sRGB-encoded) values, where the loss compares images. A phone's exposure
gain g acts on linear radiance; on sRGB values it is close to a power-law gain g^(1/2.2), which
an affine map per frame follows to within a few per cent over the mid-tones.

Gains are ``exp(log_gain)``, positive by construction; identity at start (w = 1, b = 0). Gauge:
a global gain on every frame can be traded against the Gaussians' colours, so the first training
frame is held at identity and the scene's colours are those of its exposure.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor, nn

from lhgs.config import require_positive
from lhgs.context.decaying_adam import DecayingAdam
from lhgs.registry import register


@register("tone", "affine")
@dataclass(frozen=True)
class AffineTone:
    # Adam lr of the log gains: the paper gives none; 5e-3 per step moves a gain by 0.5 %,
    # enough to follow exposure changes of tens of per cent within a few hundred steps.
    gain_lr: float = 5e-3
    # Adam lr of the biases (display units in [0, 1]).
    bias_lr: float = 1e-3
    # Both lrs decay exponentially to this fraction of their start over the run.
    lr_final_ratio: float = 0.1
    # Hold the first frame at identity (the gauge, see the module docstring).
    hold_first: bool = True

    def validate(self) -> None:
        require_positive(self, "gain_lr", "bias_lr", "lr_final_ratio")

    def has_effect(self, facts) -> bool:
        """Whether correcting tones can change anything on a scene (``lhgs.sweep.facts.SceneFacts``)."""
        return facts.exposure_varies

    def build(self, n_frames: int) -> ToneAffine:
        return ToneAffine(n_frames, self.hold_first)

    def optimizer(self, module: ToneAffine, total_steps: int) -> DecayingAdam:
        return DecayingAdam([
            {"params": [module.log_gains], "lr": self.gain_lr, "name": "tone_log_gains"},
            {"params": [module.biases], "lr": self.bias_lr, "name": "tone_biases"},
        ], total_steps, self.lr_final_ratio)


class ToneAffine(nn.Module):
    """Per-frame ``log_gains`` [F, 3] and ``biases`` [F, 3] (display units)."""

    def __init__(self, n_frames: int, hold_first: bool = True):
        super().__init__()
        self.log_gains = nn.Parameter(torch.zeros(n_frames, 3))
        self.biases = nn.Parameter(torch.zeros(n_frames, 3))
        free = torch.ones(n_frames, 1)
        if hold_first and n_frames > 0:
            free[0] = 0.0
        self.register_buffer("free", free)

    def gain_bias(self, frame_ids: Tensor) -> tuple[Tensor, Tensor]:
        """Effective gains [C, 3] (positive) and biases [C, 3] (display units) of frames ``frame_ids`` [C]."""
        free = self.free[frame_ids]
        return torch.exp(self.log_gains[frame_ids] * free), self.biases[frame_ids] * free

    def rows(self) -> dict[str, Tensor]:
        """Effective per-frame values (held frames at identity), for interpolation to other frames."""
        return {"log_gains": self.log_gains.detach() * self.free, "biases": self.biases.detach() * self.free}

    def set_rows(self, rows: dict[str, Tensor]) -> None:
        with torch.no_grad():
            for name, value in rows.items():
                getattr(self, name).copy_(value)

    def forward(self, image: Tensor, frame_ids: Tensor) -> Tensor:
        """Corrected [C, H, W, 3] of renders ``image`` [C, H, W, 3] of frames ``frame_ids`` [C]."""
        gain, bias = self.gain_bias(frame_ids)
        return image * gain[:, None, None, :] + bias[:, None, None, :]
