"""numpy's summation of a float64 vector, compiled: its bits, inside a kernel.

``np.sum`` of a contiguous 1-D float64 array adds blocks of up to 128 elements in eight
interleaved partial sums and splits longer runs in halves (rounded to multiples of 8), so its
result is a fixed tree of additions. A kernel that sums in order gets other bits; one that
follows the same tree gets numpy's, which keeps compiled rewrites of numpy code bit-identical.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def pairwise_sum(a: np.ndarray) -> float:
    """``np.sum(a)`` of a [N] float64, to the bit."""
    # numpy's recursion (a block of <= 128, or the sum of two halves), walked with an explicit
    # stack: a recursive kernel does not load back from numba's cache.
    start, size = np.zeros(64, np.int64), np.zeros(64, np.int64)
    phase, left = np.zeros(64, np.int64), np.zeros(64)
    size[0] = a.size
    depth, value = 0, 0.0
    while depth >= 0:
        n = size[depth]
        half = n // 2 - (n // 2) % 8
        if phase[depth] == 0 and n <= 128:
            value = _block_sum(a, start[depth], n)
            depth -= 1
        elif phase[depth] == 0:  # descend into the first half
            phase[depth] = 1
            depth += 1
            start[depth], size[depth], phase[depth] = start[depth - 1], half, 0
        elif phase[depth] == 1:  # the first half's sum is back: descend into the second
            left[depth], phase[depth] = value, 2
            depth += 1
            start[depth], size[depth], phase[depth] = start[depth - 1] + half, n - half, 0
        else:
            value = left[depth] + value
            depth -= 1
    return value


@numba.njit(cache=True)
def _block_sum(a, start, n):
    """numpy's sum of a[start : start + n] for n <= 128: in order below 8, else 8 partial sums."""
    if n < 8:
        total = 0.0
        for i in range(start, start + n):
            total += a[i]
        return total
    r0, r1, r2, r3 = a[start], a[start + 1], a[start + 2], a[start + 3]
    r4, r5, r6, r7 = a[start + 4], a[start + 5], a[start + 6], a[start + 7]
    i = start + 8
    unrolled_end = start + n - n % 8
    while i < unrolled_end:
        r0, r1, r2, r3 = r0 + a[i], r1 + a[i + 1], r2 + a[i + 2], r3 + a[i + 3]
        r4, r5, r6, r7 = r4 + a[i + 4], r5 + a[i + 5], r6 + a[i + 6], r7 + a[i + 7]
        i += 8
    total = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    for j in range(i, start + n):
        total += a[j]
    return total
