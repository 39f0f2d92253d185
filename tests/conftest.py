"""The test session computes in the reproducible numerics mode: ``import lhgs`` pins torch, MKL,
oneDNN, numba, NumPy and OpenCV to one instruction set before any test module imports them."""

import lhgs  # noqa: F401
from lhgs import numerics_mkl


def pytest_configure(config):
    # MKL's code path is fixed when the process starts: the session starts again with it, before
    # any test imports torch.
    numerics_mkl.restart_pytest(config)
