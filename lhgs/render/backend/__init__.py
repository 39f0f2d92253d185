"""Where a render runs: the ``backend`` slot's config, the choice of raster path per device, and
the pass-through to gsplat's CUDA kernels."""
