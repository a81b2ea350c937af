"""Compiled helpers for cell arrays padded to three axes (unused axes have length 1).

A continuous index ``p`` (cell centres on whole numbers) lies in the block of ``2^d``
cells whose lowest corner is ``base(p)`` on each axis; multilinear interpolation weighs
each corner of that block.
"""

import math

from numba import njit


@njit(cache=True)
def flat(i, j, k, shape3):
    return (i * shape3[1] + j) * shape3[2] + k


@njit(cache=True)
def base(p, n):
    b = int(math.floor(p))
    if b > n - 2:
        b = n - 2
    if b < 0:
        b = 0
    return b


@njit(cache=True)
def block_corner(p, shape3, corner, idx):
    """Cell ``idx`` and multilinear weight of one of the 2^d corners of the block round p.

    Returns a negative weight for corners that do not exist (unused axes)."""
    w = 1.0
    for a in range(3):
        off = (corner >> a) & 1
        if shape3[a] == 1:
            if off == 1:
                return -1.0
            idx[a] = 0
            continue
        low = base(p[a], shape3[a])
        idx[a] = low + off
        frac = min(max(p[a] - low, 0.0), 1.0)
        w *= frac if off == 1 else 1.0 - frac
    return w
