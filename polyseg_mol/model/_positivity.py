"""A conservative positivity correction: negative volume fractions set to zero, both invariants kept.

The state ``phi`` (nz, ns) has two linear invariants on a uniform grid: each
class's volume ``sum_i phi_ij dz`` and each cell's partition
``sum_j phi_ij w_j``.  :func:`conservative_nonnegative` raises every
negative ``phi_ij`` to zero and pays for it with volume of the same class
from the nearest cells that hold some, returning the compensating volume of
the other classes of cell ``i`` to those cells in the same proportions.
Each transfer is a zero-sum change of both a row and a column of the
state, so the volume of every class and the partition of every cell stay
what they were, to round-off; the state changes by no more than the
negative part it removes, in the max norm, in each class.
"""

from __future__ import annotations

import numpy as np


def conservative_nonnegative(phi: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, float]:
    """``phi`` (nz, ns) with its negative entries raised to zero, class volumes and partitions kept.

    Parameters
    ----------
    phi : ndarray
        Volume fraction densities, ``(nz, ns)``; not modified.
    w : ndarray
        Class weights ``(ns,)`` of the partition ``sum_j phi_ij w_j``.

    Returns
    -------
    phi : ndarray
        The corrected copy.
    left : float
        The negative volume that could not be removed without making another
        entry negative (0.0 unless a cell holds almost nothing but the negative
        class, or a class holds almost no volume at all); that part is left
        in place.
    """
    phi = np.array(phi, dtype=float)
    nz, ns = phi.shape
    left = 0.0
    for i, j in zip(*np.nonzero(phi < 0.0), strict=True):
        deficit = -phi[i, j]
        if deficit <= 0.0:  # an earlier transfer already raised it
            continue
        others = np.arange(ns) != j
        volume = np.where(others, np.maximum(phi[i], 0.0) * w, 0.0)
        held = volume.sum()
        if held <= 0.0:
            left += deficit * w[j]
            continue
        share = volume / held / np.where(others, w, 1.0)  # phi of class k per unit volume of class j moved
        # the cell's other classes give at most what they hold
        deficit_paid = min(deficit, held / w[j])
        remaining = deficit_paid
        for cell in _nearest(i, nz):
            if remaining <= 0.0:
                break
            take = min(remaining, phi[cell, j]) if phi[cell, j] > 0.0 else 0.0
            if take <= 0.0:
                continue
            moved = take * w[j] * share
            phi[cell, j] -= take
            phi[cell] += moved
            phi[i, j] += take
            phi[i] -= moved
            remaining -= take
        if remaining > 0.0 or deficit_paid < deficit:
            left += (remaining + deficit - deficit_paid) * w[j]
        elif phi[i, j] != 0.0 and abs(phi[i, j]) <= 4 * np.finfo(float).eps * deficit:
            phi[i, j] = 0.0  # the transfers' round-off, not a negative part
    return phi, left


def _nearest(i: int, n: int):
    """Cell indices other than ``i``, nearest first (below before above at equal distance)."""
    for d in range(1, n):
        if i - d >= 0:
            yield i - d
        if i + d < n:
            yield i + d
