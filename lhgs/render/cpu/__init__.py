"""The compiled CPU backend: C++/OpenMP kernels (``csrc/``) for projection, tile binning and
rasterization, built on first use, and their autograd wrappers."""
