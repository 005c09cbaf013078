"""The time part of an error estimate: the run against the exact solution of its own semi-discrete system.

The semi-discrete system (grid, scene, limiter) is the same for every
method and setting, so a second run of the same method with a known change
of accuracy gives the run's time error by Richardson extrapolation:

- adaptive methods: a run at ``rtol / q``, ``atol / q`` (``q`` =
  :data:`TOLERANCE_RATIO`); their global error is about proportional to the
  tolerance (exponent :data:`TOLERANCE_EXPONENT`), so the run's error is
  ``|y - y_tight| / (1 - q^-p)``.  A tighter run costs more than the run, but
  only ``q^(1/(k+1))`` times the steps of a method of order ``k``; ``q = 3``
  keeps it under the 1.5x the estimate may cost.
- explicit TVD schemes (order ``p`` = 1, 2, 3 at a fixed cfl): runs at
  looser cfl, ``r c`` (and ``r^2 c`` where it is allowed, for an observed
  order), cheaper than the run: ``|y - y_loose| / (r^p - 1)``.

The extra runs' outputs are the run's own output times (those of a run
stopped at its steady state end there), without a steady stop.
"""

from __future__ import annotations

import math

import numpy as np

from .._run import run
from ..errors import SolverError
from ..integrators import get_integrator
from ..model._norms import largest_norm

#: the tolerance of the tighter run of an adaptive method is the run's over this
TOLERANCE_RATIO = 3.0
#: the exponent of the tolerance proportionality assumed (global error ~ tolerance^p)
TOLERANCE_EXPONENT = 1.0
#: the looser cfl of the explicit schemes is the run's times this (where it stays <= 1)
CFL_RATIO = 2.0
#: time order of the explicit schemes at a fixed cfl
TVD_ORDER = {"tvd": 1, "tvd-ssprk2": 2, "tvd-ssprk3": 3}
#: an observed time order of an explicit scheme is used where it lies in [low, nominal + high]
OBSERVED_LOW, OBSERVED_ABOVE = 0.5, 0.5
#: a looser run whose mean step is less than this times the run's was not set by the cfl
MIN_STEP_RATIO = 1.2
#: the same-grid reference where Richardson's extrapolation cannot be used
REFERENCE_METHODS = ("cvode", "cvode-gmres")
REFERENCE_RTOL, REFERENCE_ATOL = 1e-10, 1e-13


def extra_run(scene, method, t, options, progress):
    """``(Result, None)`` of one extra run at the outputs ``t`` without a steady stop, or ``(None, message)``
    where the method raised a SolverError or refused the settings."""
    try:
        return run(scene, method, t, None, None, None, progress, dict(options)), None
    except (SolverError, ValueError) as exc:
        return None, f"{method} {_settings(options)} failed: {type(exc).__name__}: {str(exc).splitlines()[0]}"


def run_record(r, options) -> dict:
    """The ``EstimatePart.runs`` entry of an extra run."""
    shown = {k: float(options[k]) for k in ("rtol", "atol", "cfl") if k in options}
    return {"method": r.method, **shown, "nz": int(r.model.nz), "wall_time": float(r.stats["wall_time"]),
            "steps": None if r.stats.get("steps") is None else int(r.stats["steps"])}


def difference(a, b, norm) -> float:
    """``norm`` of ``a.phi - b.phi`` (same grid and outputs), the largest over the outputs."""
    return largest_norm(np.asarray(a.phi) - np.asarray(b.phi), a.weights, a.model.grid.dz, norm)


def _phi(r) -> np.ndarray:
    return np.asarray(r.phi, dtype=float)


def _norm(result, e, norm) -> float:
    return largest_norm(e, result.weights, result.model.grid.dz, norm)


def _settings(options) -> str:
    return " ".join(f"{k}={options[k]:g}" for k in ("rtol", "atol", "cfl") if k in options) or "defaults"


def run_options(result) -> dict:
    """The run's method options with their defaults filled in, without its steady stop."""
    options = {**get_integrator(result.method).defaults(), **result.options}
    options.pop("steady_tol", None)
    return options


def time_part(result, norm, progress):
    """``(value, how, order, observed_order, note, runs, error)`` of the time part (see the module docstring):
    ``error`` is the run's estimated time error itself (its outputs' shape; None without a value), which
    the space part takes away from the run."""
    cls = get_integrator(result.method)
    options = run_options(result)
    if cls.adaptive:
        return _adaptive(result, options, norm, progress)
    if result.method.removesuffix("-jax") in TVD_ORDER and "cfl" in options:
        return _explicit(result, options, TVD_ORDER[result.method.removesuffix("-jax")], norm, progress)
    return (None, f"no time estimate for {result.method}", None, None,
            "the method has neither tolerances nor a cfl of known order", [], None)


def _adaptive(result, options, norm, progress):
    q, p = TOLERANCE_RATIO, TOLERANCE_EXPONENT
    tight = {**options, "rtol": options["rtol"] / q, "atol": options["atol"] / q}
    how = (f"a second {result.method} run at rtol/{q:g}, atol/{q:g}; the difference over (1 - {q:g}^-p), "
           f"p = {p:g} (global error proportional to the tolerance)")
    r, failure = extra_run(result.scene, result.method, result.t, tight, progress)
    if r is None:
        return reference(result, norm, progress, f"the tighter run could not be made ({failure})")
    error = (_phi(result) - _phi(r)) / (1.0 - q**-p)
    return _norm(result, error, norm), how, p, None, "", [run_record(r, tight)], error


def _explicit(result, options, p, norm, progress):
    c = float(options["cfl"])
    factor = CFL_RATIO if CFL_RATIO * c <= 1.0 else 1.0 / c
    if factor <= 1.0 + 1e-9:  # cfl 1: the only change allowed is a tighter one
        return _explicit_tighter(result, options, c, p, norm, progress)
    loose = {**options, "cfl": factor * c}
    r1, failure = extra_run(result.scene, result.method, result.t, loose, progress)
    if r1 is None:
        return reference(result, norm, progress, f"the looser run could not be made ({failure})")
    runs = [run_record(r1, loose)]
    ratio = step_ratio(result, r1)
    if ratio is None or ratio < MIN_STEP_RATIO:
        return reference(result, norm, progress, f"a run at cfl {factor * c:.3g} took {r1.stats.get('steps')} "
                         f"steps to the run's {result.stats.get('steps')}: the output times, not the cfl, set "
                         "the steps", runs)
    how = (f"a {result.method} run at cfl {factor * c:.3g}, {ratio:.3g} times the run's mean step; the "
           f"difference over ({ratio:.3g}^p - 1)")
    d1 = difference(result, r1, norm)
    order, observed, note = float(p), None, ""
    if factor**2 * c <= 1.0 and d1 > 0:
        looser = {**options, "cfl": factor**2 * c}
        r2, failure = extra_run(result.scene, result.method, result.t, looser, progress)
        ratio2 = None if r2 is None else step_ratio(r1, r2)
        if r2 is not None:
            runs.append(run_record(r2, looser))
        if ratio2 is not None and ratio2 >= MIN_STEP_RATIO:
            observed = observed_order(d1, difference(r1, r2, norm), ratio, ratio2)
            if observed is not None and OBSERVED_LOW <= observed <= p + OBSERVED_ABOVE:
                order = observed
                how += f", p observed from a third run at cfl {factor**2 * c:.3g}"
            else:
                note = (f"the order observed from cfl {factor**2 * c:.3g} ({_plain(observed)}) is outside "
                        f"[{OBSERVED_LOW:g}, {p + OBSERVED_ABOVE:g}]; the nominal order {p} is used")
                how += f", p = {p} (nominal)"
        else:
            why = failure if r2 is None else "its steps were set by the output times"
            note = f"no observed order ({why}); the nominal order {p} is used"
            how += f", p = {p} (nominal)"
    else:
        how += f", p = {p} (nominal)"
    error = (_phi(r1) - _phi(result)) / (ratio**order - 1.0)
    return _norm(result, error, norm), how, order, observed, note, runs, error


def step_ratio(fine, coarse) -> float | None:
    """The ratio of two runs' mean step sizes over the same times: their steps' ratio."""
    a, b = fine.stats.get("steps"), coarse.stats.get("steps")
    return a / b if a and b else None


def observed_order(d1, d2, r1, r2) -> float | None:
    """``p`` with ``d2 / d1 = r1^p (r2^p - 1) / (r1^p - 1)``: the differences ``d1`` of the runs at steps
    ``h`` and ``r1 h`` and ``d2`` of those at ``r1 h`` and ``r1 r2 h``, errors ``~ h^p`` (bisection in
    [0.05, 8]; None where ``d2 / d1`` lies outside what that range gives)."""
    if not (d1 > 0 and d2 > 0):
        return None
    def excess(q):
        return q * math.log(r1) + math.log((r2**q - 1.0) / (r1**q - 1.0)) - math.log(d2 / d1)
    low, high = 0.05, 8.0
    if excess(low) > 0 or excess(high) < 0:
        return None
    for _ in range(60):
        mid = 0.5 * (low + high)
        low, high = (mid, high) if excess(mid) < 0 else (low, mid)
    return 0.5 * (low + high)


def reference(result, norm, progress, why, runs=()):
    """The time part from a run of a time-accurate method on the same grid (:data:`REFERENCE_METHODS` at
    :data:`REFERENCE_RTOL`), where Richardson's extrapolation cannot be used: the difference is the run's
    time error (plus the reference's, far smaller)."""
    runs = list(runs)
    options = {"rtol": REFERENCE_RTOL, "atol": REFERENCE_ATOL}
    failures = []
    for method in REFERENCE_METHODS:
        how = f"a {method} run at rtol {REFERENCE_RTOL:g} on the same grid; the difference"
        r, failure = extra_run(result.scene, method, result.t, options, progress)
        if r is not None:
            runs.append(run_record(r, options))
            error = _phi(result) - _phi(r)
            return _norm(result, error, norm), how, None, None, why, runs, error
        failures.append(failure)
    return None, how, None, None, f"{why}; no reference run either ({'; '.join(failures)})", runs, None


def _explicit_tighter(result, options, c, p, norm, progress):
    tight = {**options, "cfl": c / CFL_RATIO}
    how = (f"a {result.method} run at cfl {c / CFL_RATIO:.3g}; the difference over (1 - {CFL_RATIO:g}^-p), "
           f"p = {p} (nominal)")
    r, failure = extra_run(result.scene, result.method, result.t, tight, progress)
    if r is None:
        return None, how, p, None, f"the tighter run could not be made ({failure})", [], None
    note = "at cfl 1 only a tighter run is possible, which costs more than the run"
    error = (_phi(result) - _phi(r)) / (1.0 - CFL_RATIO**-p)
    return _norm(result, error, norm), how, float(p), None, note, [run_record(r, tight)], error


def _plain(value) -> str:
    return "none" if value is None else f"{value:.2f}"
