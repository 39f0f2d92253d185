"""Compiling the loss terms' fused passes before a run's clock starts.

A term's ``fused`` option swaps its torch form for a numba pass, which compiles on its first call
(or loads from numba's cache): that would land in the first training step. As with the
renderer's kernels (``lhgs.render.warmup``), it is a cost of the machine, not of the run.
"""

from __future__ import annotations

import time
from collections.abc import Iterable

from lhgs.regularizer.base import Regularizer
from lhgs.regularizer.photometric_fused import compile_photometric_fused
from lhgs.regularizer.pixel_terms_fused import compile_pixel_terms_fused


def compile_fused_terms(terms: Iterable[Regularizer]) -> float:
    """Seconds spent compiling the fused passes, where any of ``terms`` uses one (else 0)."""
    if not any(getattr(term, "fused", False) for term in terms):
        return 0.0
    start = time.perf_counter()
    compile_photometric_fused()
    compile_pixel_terms_fused()
    return time.perf_counter() - start
