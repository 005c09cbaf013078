"""Diagnostics evaluated from the right-hand side."""

from __future__ import annotations

import numpy as np


def steady_criterion(model, dphi_dt, xp=np):
    """The paper's steady-state measure ``int int |dphi/dt| dz ds`` (section 4.3).

    ``dphi_dt`` has shape (..., nz, ns); the s-integral uses the class weights
    (``ds`` for bins, 1 for discrete sizes).  Written against ``xp`` (numpy
    or jax.numpy).
    """
    return (xp.abs(dphi_dt) @ model.sizes.w).sum(axis=-1) * model.grid.dz


def crossing_time(t, values, tol):
    """First time at which ``values`` falls to ``tol``, linear between samples.

    Returns nan when it never does.
    """
    t = np.asarray(t, dtype=float)
    values = np.asarray(values, dtype=float)
    below = np.nonzero(values <= tol)[0]
    if below.size == 0:
        return float("nan")
    k = below[0]
    if k == 0:
        return float(t[0])
    v0, v1 = values[k - 1], values[k]
    return float(t[k - 1] + (v0 - tol) / (v0 - v1) * (t[k] - t[k - 1]))
