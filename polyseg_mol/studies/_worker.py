"""One point of a study, run wherever it is sent: solve, classify, extract the asked quantities.

:func:`run_point` never raises for a failure of the point itself: a
:class:`~polyseg_mol.SolverError` gives status ``solver_error``, any other
exception ``error``, each with its message.  What comes back is plain
numbers and arrays, so that it pickles to and from worker processes and
stores as netCDF.  (``timeout`` and ``crashed`` are set by the executor.)
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
import tomllib
import warnings

import numpy as np

STATUSES = ("ok", "solver_error", "error", "timeout", "crashed")
REPORT_EVERY = 1.0  # seconds between progress reports of a point under a timeout

#: scalar quantities of a Result, by name
SCALARS = {
    "mass_error": lambda r: float(np.max(r.mass_error)),
    "partition_error": lambda r: float(np.max(r.partition_error)),
    "min_phi": lambda r: float(np.min(r.phi)),
    "t_final": lambda r: float(r.t[-1]),
}
#: profiles of a Result, by name: ``sbar`` at the last output (nz,), the whole ``phi`` (nt, nz, ns),
#: the output times ``t`` (nt,)
PROFILES = {
    "sbar": lambda r: r.sbar[-1],
    "phi": lambda r: r.phi,
    "t": lambda r: r.t,
}
QUANTITIES = ("segregation_time", *SCALARS, *PROFILES)
STEADY_TOL = 0.01  # the paper's criterion, for segregation_time


def check_quantities(outputs) -> dict:
    """``name -> spec`` for the requested ``outputs``: names of :data:`QUANTITIES` or ``{name: callable}``."""
    if outputs is None:
        return {}
    if isinstance(outputs, str):
        outputs = [outputs]
    items = outputs.items() if isinstance(outputs, dict) else ((o, o) for o in outputs)
    chosen = {}
    for name, spec in items:
        if not isinstance(name, str):
            raise ValueError(f"outputs: names must be strings, got {name!r}")
        if callable(spec):
            chosen[name] = spec
        elif spec in QUANTITIES:
            chosen[name] = spec
        else:
            raise ValueError(f"outputs: unknown quantity {spec!r}; choose from {', '.join(QUANTITIES)} "
                             "or give {name: function(result)}")
    return chosen


def peak_rss_mb() -> float:
    """The process's peak resident memory so far in MB (NaN where the OS does not say).

    On Linux this is ``VmHWM`` of ``/proc/self/status``, which starts afresh
    with the process image; ``ru_maxrss`` is kept across ``exec`` and would
    give a spawned worker the size of the parent it was forked from.
    """
    import sys

    try:
        with open("/proc/self/status", encoding="ascii") as status:
            for line in status:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 2**10
    except (OSError, ValueError):
        pass
    try:
        import resource
    except ImportError:  # not on Windows
        return math.nan
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 2**20 if sys.platform == "darwin" else peak / 2**10


def failed(status: str, message: str, wall_time: float = math.nan) -> dict:
    """The record of a point that produced no result."""
    return {"status": status, "message": message, "stats": {"wall_time": wall_time}, "values": {}}


def _every_second(report, t_end):
    """A ``progress(t)`` that passes ``(t, t_end)`` to ``report`` at most once a second."""
    last = [-math.inf]

    def progress(t):
        now = time.perf_counter()
        if now - last[0] >= REPORT_EVERY:
            last[0] = now
            report(t, t_end)
    return progress


@contextlib.contextmanager
def counting_warnings(stats: dict):
    """Count the RuntimeWarnings raised inside into ``stats["runtime_warnings"]``, and show them.

    Only in a process's main thread (a worker process, or a caller's own
    loop): ``warnings.catch_warnings`` is process-wide, so a point run in a
    thread of a threaded scheduler counts nothing (NaN).
    """
    if threading.current_thread() is not threading.main_thread():
        stats["runtime_warnings"] = math.nan
        yield
        return
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            yield
        finally:
            stats["runtime_warnings"] = float(sum(issubclass(w.category, RuntimeWarning) for w in caught))
    for w in caught:
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)


def run_point(point, quantities: dict, report=None) -> dict:
    """Solve ``point`` and return ``{"status", "message", "stats", "values"}``; ``report(t, t_end)``,
    if given, hears of the run's progress about once a second.  ``stats["runtime_warnings"]``
    counts the run's RuntimeWarnings (:func:`counting_warnings`)."""
    from .._solve import solve
    from ..errors import SolverError
    from ..problem._scene import Scene

    start = time.perf_counter()
    counted = {}
    try:
        scene = Scene.from_dict(tomllib.loads(point.scene_toml))
        settings = point.settings
        if report is not None:
            settings["progress"] = _every_second(report, scene.t_end)
        wants_time = "segregation_time" in quantities.values()
        if wants_time:
            settings.setdefault("steady_tol", STEADY_TOL)
            settings.setdefault("t_eval", [0.0])
        with counting_warnings(counted):
            result = solve(scene, point.method, **settings)
        values = {}
        for name, spec in quantities.items():
            if callable(spec):
                values[name] = np.asarray(spec(result), dtype=float)
            elif spec == "segregation_time":
                values[name] = np.asarray(math.nan if result.t_steady is None else result.t_steady)
            elif spec in SCALARS:
                values[name] = np.asarray(SCALARS[spec](result))
            else:
                values[name] = np.asarray(PROFILES[spec](result), dtype=float)
        stats = {k: (math.nan if v is None else float(v)) for k, v in result.stats.items()}
        stats["peak_rss_mb"] = peak_rss_mb()
        stats.update(counted)
        return {"status": "ok", "message": "", "stats": stats, "values": values}
    except SolverError as exc:
        out = failed("solver_error", str(exc), time.perf_counter() - start)
        out["stats"].update({k: (math.nan if v is None else float(v)) for k, v in exc.stats.items()})
        out["stats"].update(counted)
        return out
    except Exception as exc:  # noqa: BLE001 -- recorded with its message; the sweep goes on
        return failed("error", f"{type(exc).__name__}: {exc}", time.perf_counter() - start)
