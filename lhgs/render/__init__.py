"""The shared differentiable renderer: ``rasterize`` (gsplat's ``rasterization`` conventions).

A render flows through the subpackages in this order:
  ``validation``  the inputs' shapes, finiteness and options, each error naming its tensor;
  ``colour/``     view-dependent colours from SH, and camera-frame normals when asked for;
  ``camera/``     each Gaussian's covariance and its projection (pinhole or equirect) to a
                  screen-space footprint;
  ``features``    colour, normal and depth packed into one feature tensor;
  ``tiles``       binning of footprints into 16x16 tiles in depth order;
  ``backend/``    the raster pass on the chosen path: ``raster_torch`` (the pure-PyTorch twin
                  and test oracle), ``cpu/`` (the compiled kernels) or gsplat's CUDA kernels;
  ``api``         the entry point that calls them and splits the image, depth and normals.
"""

from lhgs.render.api import rasterize

__all__ = ["rasterize"]
