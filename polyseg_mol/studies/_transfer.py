"""Conservative transfer of cell averages between nested grids.

A coarse cell's average is the mean of the finer cells' averages it covers
(``z`` refined by an integer factor), and a coarse bin's density the
volume-weighted mean of the merged finer bins (``ns`` refined by an integer
factor): volumes are kept exactly and nothing is interpolated.
"""

from __future__ import annotations

import numpy as np


def _factor(fine: int, coarse: int, what: str) -> int:
    if fine % coarse:
        raise ValueError(f"{what}: levels must refine by integer factors, got {coarse} and {fine}")
    return fine // coarse


def coarsen(phi, nz: int, ns: int, weights) -> np.ndarray:
    """``phi`` (..., nz_f, ns_f) with bin weights ``weights`` (ns_f,) averaged onto (..., nz, ns)."""
    phi = np.asarray(phi, dtype=float)
    *lead, nz_f, ns_f = phi.shape
    fz = _factor(nz_f, nz, "grid.nz")
    fs = _factor(ns_f, ns, "sizes.ns")
    w = np.asarray(weights, dtype=float)
    out = phi.reshape(*lead, nz, fz, ns_f).mean(axis=-2)
    volume = (out * w).reshape(*lead, nz, ns, fs).sum(axis=-1)
    return volume / w.reshape(ns, fs).sum(axis=-1)
