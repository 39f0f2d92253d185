"""The test session computes in the reproducible numerics mode: ``import lhgs`` pins torch, MKL,
oneDNN, numba, NumPy and OpenCV to one instruction set before any test module imports them."""

import lhgs  # noqa: F401
