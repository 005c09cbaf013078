"""``estimate_error``: a run's time and space errors, estimated apart from extra runs."""

from __future__ import annotations

import dataclasses

from .._records import ErrorEstimate, EstimatePart
from .._result import Result
from ..model._norms import check_norm
from ._space import space_part
from ._time import time_part

PARTS = ("time", "space")
#: the statistics an estimate adds to the run's
STATS = ("estimate_wall_time", "estimate_time_cost", "estimate_space_cost")


def estimate_error(result, *, parts=PARTS, norm: str = "max", progress=None) -> Result:
    """Estimate a run's time and space discretisation errors.

    Both parts come from extra runs (never from the scene's exact solution,
    which is rarely known), in the norm ``norm`` of ``phi`` over z and s,
    the largest over the outputs, as :func:`~polyseg_mol.exact.error` and
    the work-precision study measure:

    - **time**: the difference between the run and the exact solution of
      the same semi-discrete system (same grid, same scene), from a second
      run of the same method by Richardson extrapolation: at a tighter
      tolerance (``rtol/3``, ``atol/3``, the error taken proportional to the
      tolerance) for adaptive methods, at a looser cfl with the scheme's
      time order (observed from a third run where the cfl allows) for the
      explicit TVD schemes, the step ratio being that of the runs' steps.
      Where the second run fails, or the output times and not the cfl set
      the steps, a time-accurate run on the same grid (``cvode`` at rtol
      1e-10) gives it, at a cost that may exceed the run's;
    - **space**: the difference between the semi-discrete solution on this
      grid and the PDE's cell averages, from time-accurate runs on
      ``nz // 2`` and ``nz // 4`` cells compared with the finer solution
      averaged onto their cells, with the observed order (at most the
      nominal: 2 for limited schemes, 1 for ``upwind`` and for ``D = 0``).
      The run is compared less its time error as the time part estimated
      it (Richardson's extrapolation of the run); without a time part, the
      run's own time error enters the difference, and the note says so.

    A part whose assumptions fail (coarse grids too small, an observed order
    far from the nominal, an extra run that fails) has ``value`` None and a
    note saying why; the estimate never raises for a run that succeeded.
    The extra runs' outputs are the run's output times (for a run stopped at
    its steady state, those up to it).

    Parameters
    ----------
    result : Result
        The run, from :func:`~polyseg_mol.solve` or :func:`~polyseg_mol.load`.
    parts : sequence of {"time", "space"} or str
        The parts to estimate (default both).
    norm : {"max", "l1", "l2"}
        The norm over z and s (see :mod:`polyseg_mol.exact`).
    progress : callable or bool, optional
        Passed to each extra run, as :func:`~polyseg_mol.solve` takes it.

    Returns
    -------
    Result
        ``result`` with ``error_estimate`` (an :class:`ErrorEstimate`) and
        ``stats["estimate_wall_time"]`` (seconds of the extra runs,
        compilation excluded), ``stats["estimate_time_cost"]`` and
        ``stats["estimate_space_cost"]`` (each part's extra wall time over the
        run's own, for the parts asked for).  Each :class:`EstimatePart`
        says how it was obtained, its orders and its extra runs.

    Raises
    ------
    ValueError
        ``result`` is not a Result, ``parts`` is empty or names another part,
        or ``norm`` is unknown.
    """
    if not isinstance(result, Result):
        raise ValueError(f"result: expected a polyseg_mol.Result (from solve or load), got "
                         f"{type(result).__name__}")
    parts = _check_parts(parts)
    norm = check_norm(norm)
    estimated, time_error = {}, None
    if "time" in parts:
        *made, time_error = time_part(result, norm, progress)
        estimated["time"] = _part(result, made)
    if "space" in parts:
        estimated["space"] = _part(result, space_part(result, norm, progress, time_error))
    estimate = ErrorEstimate(norm=norm, time=estimated.get("time"), space=estimated.get("space"))
    stats = {k: v for k, v in result.stats.items() if k not in STATS}  # an earlier estimate's are replaced
    stats["estimate_wall_time"] = float(sum(p.wall_time for p in estimated.values()))
    for name, part in estimated.items():
        stats[f"estimate_{name}_cost"] = part.cost
    return dataclasses.replace(result, error_estimate=estimate, stats=stats)


def _check_parts(parts) -> tuple:
    if isinstance(parts, str):
        parts = (parts,)
    try:
        parts = tuple(parts)
    except TypeError:
        raise ValueError(f"parts: a sequence of 'time' and 'space', got {parts!r}") from None
    if not parts or any(p not in PARTS for p in parts):
        raise ValueError(f"parts: a non-empty sequence of 'time' and 'space', got {parts!r}")
    return parts


def _part(result, made) -> EstimatePart:
    value, how, order, observed, note, runs = made
    wall = float(sum(r["wall_time"] for r in runs))
    own = result.stats.get("wall_time")
    cost = wall / own if own else None
    return EstimatePart(value=None if value is None else float(value), how=how,
                        order=None if order is None else float(order),
                        observed_order=None if observed is None else float(observed), note=note,
                        runs=tuple(runs), wall_time=wall, cost=cost)
