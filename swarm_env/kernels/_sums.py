"""numpy's pairwise summation, compiled: the sums of the potentials and the reward means equal
numpy's bit for bit (``np.sum`` adds a float64 run this way)."""

from __future__ import annotations

import numpy as np
from numba import njit

PAIRWISE_BLOCK = 128
"""numpy's pairwise-summation block (``PW_BLOCKSIZE``)."""
PAIRWISE_STACK = 64
"""Depth of the explicit stack of :func:`pairwise` (a run halves at each level)."""


@njit(inline="always")
def _block_sum(a, lo, n):
    """numpy's pairwise sum of a block of at most PAIRWISE_BLOCK values (eight accumulators)."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - (n % 8):
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit
def pairwise(a, lo, n):
    """numpy's pairwise sum of ``a[lo:lo + n]`` (``pairwise_sum`` in loops_utils), bit for bit.

    numpy halves a run longer than a block (at a multiple of 8) and adds the halves' sums; the
    recursion is unrolled on an explicit stack (numba cannot cache recursive functions).
    """
    if n <= PAIRWISE_BLOCK:
        return _block_sum(a, lo, n)
    depth = PAIRWISE_STACK
    los = np.empty(depth, np.int64)
    ns = np.empty(depth, np.int64)
    stage = np.zeros(depth, np.int64)  # 0 fresh, 1 left half pending, 2 right half pending
    left = np.empty(depth)
    top = 0
    los[0], ns[0] = lo, n
    while True:
        if ns[top] <= PAIRWISE_BLOCK:
            value = _block_sum(a, los[top], ns[top])
            top -= 1
            while top >= 0 and stage[top] == 2:
                value = left[top] + value
                top -= 1
            if top < 0:
                return value
            # stage 1: the left half is done, push the right half.
            left[top] = value
            stage[top] = 2
            half = ns[top] // 2
            half -= half % 8
            los[top + 1], ns[top + 1], stage[top + 1] = los[top] + half, ns[top] - half, 0
            top += 1
        else:
            stage[top] = 1
            half = ns[top] // 2
            half -= half % 8
            los[top + 1], ns[top + 1], stage[top + 1] = los[top], half, 0
            top += 1
