"""Initial mixtures: phi(z, s) at t = 0 for a scene."""

from __future__ import annotations

import numpy as np

from ..errors import SceneError
from ._grid import Grid, SizeClasses

PARTITION_TOL = 1e-12


def size_classes(scene) -> SizeClasses:
    """The size classes of a scene: continuous bins or discrete sizes."""
    if scene.sizes is not None:
        return SizeClasses.values(scene.sizes)
    return SizeClasses.bins(scene.s_min, scene.s_max, scene.ns)


def _from_fractions(fractions, classes):
    fr = np.asarray(fractions, dtype=float)
    return fr / classes.w


def _uniform_over(classes, mask, field):
    if not mask.any():
        raise SceneError(f"{field}: s_range selects no size class")
    vol = np.where(mask, classes.w, 0.0)
    return np.where(mask, 1.0 / vol.sum(), 0.0)


def initial_phi(scene) -> np.ndarray:
    """Initial ``phi`` of shape ``(nz, ns)`` for ``scene``, validated.

    Raises
    ------
    SceneError
        If ``phi`` is negative or not finite anywhere, or a cell misses the
        partition of unity ``sum_j phi_j w_j = 1`` by more than 1e-12 (unless
        the scene asks to normalise).
    """
    grid = Grid(scene.nz)
    classes = size_classes(scene)
    if scene.manufactured is not None:
        from ._forcing import solution_averages

        return solution_averages(scene.manufactured, scene.nz, classes.sizes, classes.weights, 0.0)
    ns = classes.ns
    kind = scene.mixture
    field = {"fractions": "mixture.fractions", "layered": "mixture.layers",
             "array": "mixture.phi"}.get(kind, "mixture.kind")
    if kind == "uniform":
        row = np.full(ns, 1.0 / classes.w.sum())
        phi = np.tile(row, (grid.nz, 1))
    elif kind == "fractions":
        phi = np.tile(_from_fractions(scene.fractions, classes), (grid.nz, 1))
    elif kind == "layered":
        phi = np.empty((grid.nz, ns))
        bottom = 0.0
        for layer in scene.layers:
            if layer.fractions is not None:
                row = _from_fractions(layer.fractions, classes)
            else:
                lo, hi = layer.s_range
                row = _uniform_over(classes, (classes.s >= lo) & (classes.s <= hi), field)
            inside = (grid.centres >= bottom) & (grid.centres < layer.top)
            phi[inside] = row
            bottom = layer.top
        phi[grid.centres >= bottom] = row
    else:
        phi = np.asarray(scene.phi, dtype=float)
    if not np.all(np.isfinite(phi)):
        raise SceneError(f"{field}: initial phi must be finite")
    if np.any(phi < 0):
        raise SceneError(f"{field}: initial phi must be non-negative")
    total = phi @ classes.w
    if np.any(total <= 0):
        raise SceneError(f"{field}: every cell needs a positive amount of material")
    err = np.max(np.abs(total - 1.0))
    if err > PARTITION_TOL:
        if not scene.normalise:
            raise SceneError(
                f"{field}: volume fractions must sum to 1 in every cell (off by {err:.3g}); "
                "fix them or set mixture.normalise = true"
            )
        phi = phi / total[:, None]
    return phi
