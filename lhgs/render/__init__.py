"""The shared differentiable renderer: ``rasterize`` (gsplat's ``rasterization`` conventions)."""

from lhgs.render.api import rasterize

__all__ = ["rasterize"]
