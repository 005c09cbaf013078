"""The space part of an error estimate: the semi-discrete solution on the run's grid against the PDE's.

Runs on coarser grids (``nz // 2`` and ``nz // 4`` cells) with a
time-accurate method (:data:`SPACE_METHODS` at :data:`SPACE_RTOL`, so that
their time error does not pollute the differences) are compared with the
finer solution averaged onto their cells (conservative averaging by
overlap: cell averages of the finer grid's piecewise-constant state).  With
``d1`` the difference of the run and the ``nz // 2`` grid and ``d2`` that of
the ``nz // 2`` and ``nz // 4`` grids, the observed order is
``log(d2 / d1) / log(ratio)`` and the run's space error
``d1 / (ratio^p - 1)``, ``p`` the smaller of the observed and the nominal
order (2 for the limited schemes on smooth solutions, 1 for ``upwind`` and
for ``D = 0``, whose solutions carry fronts).

Where the assumptions fail -- the coarse grids too small, the observed
order outside :data:`ORDER_RANGE` or far from the nominal (not in the
asymptotic range), a coarse run that fails -- the part has no number and
says why.  Coarse grids that agree to their runs' own time accuracy (a
state that every grid represents exactly) give that difference, near zero.
"""

from __future__ import annotations

import math

import numpy as np

from ..model._norms import largest_norm
from ._time import extra_run, run_record

#: the time-accurate methods of the coarse runs, tried in order (the second where the first fails)
SPACE_METHODS = ("cvode", "cvode-gmres")
SPACE_RTOL, SPACE_ATOL = 1e-8, 1e-11
#: the coarsest grid (nz // 4) must have at least this many cells
MIN_COARSE = 4
#: observed orders outside this range, or farther than ORDER_SPREAD from the nominal, give no number
ORDER_RANGE = (0.5, 3.5)
ORDER_SPREAD = 1.0
#: differences below this (relative to the largest |phi|) are the coarse runs' time error: grids agree
AGREE = 1e-6


def restrict(phi, nz_coarse) -> np.ndarray:
    """Cell averages of the piecewise-constant ``phi`` (..., nz, ns) over ``nz_coarse`` equal cells of [0, 1]
    (exact overlap averaging: the integral's values at the coarse edges, differenced)."""
    phi = np.asarray(phi, dtype=float)
    nz = phi.shape[-2]
    integral = np.concatenate([np.zeros_like(phi[..., :1, :]), np.cumsum(phi, axis=-2) / nz], axis=-2)
    fine_edges = np.linspace(0.0, 1.0, nz + 1)
    coarse_edges = np.linspace(0.0, 1.0, nz_coarse + 1)
    moved = np.moveaxis(integral, -2, -1)
    at = np.apply_along_axis(lambda f: np.interp(coarse_edges, fine_edges, f), -1, moved)
    return np.moveaxis(np.diff(at, axis=-1) * nz_coarse, -1, -2)


def nominal_order(scene) -> int:
    """2 for the limited schemes on smooth solutions; 1 for ``upwind`` and for ``D = 0`` (fronts)."""
    return 1 if scene.limiter == "upwind" or scene.D == 0 else 2


def _coarse_run(result, nz, progress):
    """``(Result or None, options, messages)``: the scene on ``nz`` cells by the first of SPACE_METHODS
    that succeeds."""
    scene = result.scene.replace(nz=nz)
    options = {"rtol": SPACE_RTOL, "atol": SPACE_ATOL}
    failures = []
    for method in SPACE_METHODS:
        r, failure = extra_run(scene, method, result.t, options, progress)
        if r is not None:
            return r, options, failures
        failures.append(failure)
    return None, options, failures


def _grid_difference(fine_phi, coarse, norm) -> float:
    e = restrict(fine_phi, coarse.model.nz) - np.asarray(coarse.phi)
    return largest_norm(e, coarse.weights, coarse.model.grid.dz, norm)


def space_part(result, norm, progress, time_error=None):
    """``(value, how, order, observed_order, note, runs)`` of the space part (see the module docstring).

    ``time_error``, the time part's estimate of the run's time error at its outputs, is taken away from
    the run before it is compared with the coarse grids, so that the difference is the grids'; without it
    the run's own time error enters the difference, and the note says so.
    """
    nz = int(result.model.nz)
    n1, n2 = nz // 2, nz // 4
    nominal = nominal_order(result.scene)
    how = (f"runs on nz = {n1} and {n2} by {SPACE_METHODS[0]} at rtol {SPACE_RTOL:g}, compared with the finer "
           f"grid averaged onto their cells; the difference with nz = {n1} over (2^p - 1), p the smaller of "
           f"the observed and the nominal order {nominal}")
    if n2 < MIN_COARSE:
        return None, how, None, None, (f"the coarse grids are too small: nz = {nz} gives nz // 4 = {n2} "
                                       f"< {MIN_COARSE} cells"), []
    runs = []
    c1, options, failures = _coarse_run(result, n1, progress)
    if c1 is None:
        return None, how, None, None, "the coarse run failed: " + "; ".join(failures), runs
    runs.append(run_record(c1, options))
    c2, options, failures = _coarse_run(result, n2, progress)
    if c2 is None:
        return None, how, None, None, "the coarsest run failed: " + "; ".join(failures), runs
    runs.append(run_record(c2, options))
    fine = np.asarray(result.phi, dtype=float)
    if time_error is not None:
        fine = fine - time_error
        how += "; the run less its estimated time error"
    d1, d2 = _grid_difference(fine, c1, norm), _grid_difference(np.asarray(c1.phi), c2, norm)
    scale = max(1.0, float(np.max(np.abs(result.phi))))
    if d2 <= AGREE * scale:  # the two time-accurate coarse runs agree: the grids represent the solution
        return d2, how, None, None, (f"the coarse grids agree to their runs' time accuracy ({d2:.2g}, the value "
                                     "given): the solution is represented (nearly) exactly on every grid"), runs
    observed = math.log2(d2 / d1) if d2 > 0 else -math.inf
    low, high = ORDER_RANGE
    if not (low <= observed <= high) or abs(observed - nominal) > ORDER_SPREAD:
        shown = f"{observed:.2f}" if math.isfinite(observed) else "none"
        return None, how, None, observed if math.isfinite(observed) else None, (
            f"not in the asymptotic range: the observed order {shown} (from nz = {n2}, {n1}, {nz}) is outside "
            f"[{low:g}, {high:g}] or more than {ORDER_SPREAD:g} from the nominal {nominal}"), runs
    order = min(observed, float(nominal))
    note = "" if time_error is not None else "the run's own time error enters the grids' difference"
    return d1 / (2.0**order - 1.0), how, order, observed, note, runs
