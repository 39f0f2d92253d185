"""numpy's median of a float64 vector, compiled: the same value, without numpy's per-call cost.

A median is a selection (the middle element, or the mean of the two middle ones), so numba's
own compiled ``np.median`` returns numpy's value to the bit (tests/init/test_init_median.py); at the
few hundred to few thousand pixels of a plane segment numpy's wrapper costs more than the
selection itself.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def median(a: np.ndarray) -> float:
    """``np.median(a)`` of a [N] float64: NaN when empty or when any element is NaN."""
    if a.size == 0 or np.isnan(a).any():
        return np.nan
    return np.median(a)
