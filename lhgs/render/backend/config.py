"""The ``backend`` slot: which raster path the trainer renders through, with its settings.

Entries ``auto`` (gsplat on CUDA tensors, the compiled CPU kernel otherwise), ``cpu``, ``torch``
(the pure-PyTorch twin, the reference) and ``gsplat`` (CUDA). They share one config: the
settings are the renderer's, and the entry name is the backend. Tiles are 16 pixels on every
backend (``lhgs.render.tiles.TILE_SIZE``, fixed by the compiled kernel), so no tile field.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

from torch import Tensor

from lhgs.registry import register


@dataclass(frozen=True)
class RendererConfig:
    # Gaussians nearer than this camera z (metres) are culled: gsplat's default. A phone held
    # 20-30 cm from the sweep centre never has scene content closer than a few centimetres.
    near_plane: float = 0.01
    # Far culling plane (metres); gsplat's default, i.e. none in practice.
    far_plane: float = 1e10
    # Pixels^2 added to each 2D covariance: the 3DGS / gsplat low-pass filter.
    eps2d: float = 0.3
    # "antialiased" adds Mip-Splatting's opacity compensation; 3DGS and the paper use "classic".
    rasterize_mode: Literal["classic", "antialiased"] = "classic"

    def validate(self) -> None:
        if not 0 < self.near_plane < self.far_plane:
            raise ValueError(f"near_plane = {self.near_plane}, far_plane = {self.far_plane}: need 0 < near < far")
        if self.eps2d < 0:
            raise ValueError(f"eps2d = {self.eps2d}: must be >= 0")

    @property
    def backend(self) -> str:
        return type(self).registry_name  # type: ignore[attr-defined]

    def render(self, means: Tensor, quats: Tensor, scales: Tensor, opacities: Tensor, colors: Tensor,
               viewmats: Tensor, Ks: Tensor, width: int, height: int, **options: Any) -> tuple[Tensor, Tensor, dict]:
        """``lhgs.render.api.rasterize`` on this backend with these settings; ``options`` are the
        per-call ones (sh_degree, render_mode, absgrad, render_normals, backgrounds)."""
        from lhgs.render.api import rasterize

        return rasterize(means, quats, scales, opacities, colors, viewmats, Ks, width, height,
                         near_plane=self.near_plane, far_plane=self.far_plane, eps2d=self.eps2d,
                         rasterize_mode=self.rasterize_mode, backend=self.backend, **options)


# One entry per backend, all with RendererConfig's fields: the name selects the raster path.
for _name in ("auto", "cpu", "torch", "gsplat"):
    register("backend", _name)(type(f"{_name.capitalize()}Backend", (RendererConfig,), {"__module__": __name__}))
