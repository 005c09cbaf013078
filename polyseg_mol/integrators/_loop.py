"""The one integration loop: outputs, steady-state stop, step budget, checks, statistics.

:func:`integrate` drives any :class:`~._base.Integrator` through its
stepping contract.  It records the state at every requested output time,
stops at the steady state when asked (the paper's criterion
``int int |dphi/dt| dz ds <= steady_tol``; the crossing time is
``t_steady``, later outputs are dropped and the state at the crossing is
appended), enforces ``max_steps``, checks that the state stays finite and
that an adaptive method has not stagnated,
reports progress, and turns every failure into a
:class:`~polyseg_mol.SolverError` carrying the statistics (what an
integrator raises, and what its back end may: :mod:`._failures`).

numpy's floating-point errors inside a run (overflow, invalid value, divide
by zero: from the RHS at a state a failing step produced, or from a back
end's difference quotients) are counted, not warned about one by one: a
failed run names their count in its ``SolverError``, a finished run issues
one ``RuntimeWarning`` with it.  The progress callback runs under the
caller's own settings.

Statistics (:data:`STAT_KEYS`): counts are exact or ``None`` where the
method does not expose them; ``min_phi`` is the smallest volume fraction
density at any step's end or output (below zero where a method lost
positivity); ``restarts`` counts the times the solver was re-initialised
from a corrected state (``nonnegative=True``); ``wall_time`` excludes what ``compile_time``
reports: importing JAX (or scikit-sundae, scipy.integrate) the first time,
compiling or loading from the persistent cache (:mod:`polyseg_mol.cache`), and the first call of a jitted
function.  ``cache_hits`` and ``cache_misses`` count the programs the run
loaded from that cache and those it compiled while the cache was on;
:attr:`RawSolution.compile_times` splits ``compile_time`` by program.
"""

from __future__ import annotations

import contextlib
import importlib
import math
import sys
import time
import warnings
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from ..errors import SolverError
from ..model._jax import CACHE_EVENTS
from ._causes import likely_cause, suggestion
from ._failures import NONFINITE, FloatingPointErrors, StepFailure, not_installed

#: the statistics of every run, in :attr:`RawSolution.stats` and ``Result.stats`` (module docstring)
STAT_KEYS = ("steps", "rejected_steps", "rhs_evals", "jac_evals", "linear_solves", "restarts",
             "wall_time", "compile_time", "cache_hits", "cache_misses", "min_phi")

STALL_WINDOW = 100  # steps of an adaptive method over which its progress is judged
STALL_REL = 1e-6  # mean step, relative to t, below which a method that cannot finish has stagnated


def empty_stats() -> dict:
    return {k: (0.0 if k.endswith("time") else 0) for k in STAT_KEYS}


@dataclass
class RawSolution:
    """What the integration loop returns; :func:`polyseg_mol.solve` turns it into a ``Result``.

    Attributes
    ----------
    t : ndarray
        Output times, ``(nt,)``; the steady-state time last where the run stopped there.
    y : ndarray
        Flat states at ``t``, ``(nt, nz * ns)``.
    stats : dict
        :data:`STAT_KEYS` -> count or seconds (None where the method does not expose it).
    t_steady : float or None
        Where the steady-state criterion fell to ``steady_tol``.
    compile_times : dict
        Program label -> seconds of ``compile_time`` (``{"rhs": ..., "import jax": ...}``).
    backend : str
        ``"numpy"``, ``"numba"`` or ``"jax"``: what evaluated the RHS.
    closest_steady : tuple of float, or None
        ``(criterion, t)``: the smallest criterion seen at a step's end, when a
        steady stop was asked for and not reached.
    """

    t: np.ndarray
    y: np.ndarray
    stats: dict = field(default_factory=empty_stats)
    t_steady: float | None = None
    compile_times: dict = field(default_factory=dict)
    backend: str = "numpy"
    closest_steady: tuple[float, float] | None = None


class Run:
    """The per-run state an integrator sees as ``self.run``.

    Attributes
    ----------
    stats : dict
        The run's statistics (:data:`STAT_KEYS`); an integrator adds its counts.
    compile_times : dict
        Program label -> seconds spent in :meth:`compiling`.
    progress : callable or None
        The run's progress callback, ``progress(t, dt)``.
    """

    def __init__(self, stepper, progress):
        self.stats = empty_stats()
        self.compile_times: dict[str, float] = {}
        self.progress = progress
        self._stepper = stepper
        self._cache_events = dict(CACHE_EVENTS)

    def finish(self, wall_start):
        """Set ``wall_time`` and the cache counts at the end of the run."""
        stats = self.stats
        stats["wall_time"] = time.perf_counter() - wall_start - stats["compile_time"]
        for key in ("cache_hits", "cache_misses"):
            stats[key] = CACHE_EVENTS[key] - self._cache_events[key]

    def rhs(self, y, t=None):
        """The integrator's numpy RHS at time ``t``, counted in ``rhs_evals``."""
        self.stats["rhs_evals"] += 1
        return self._stepper.rhs(y, t)

    def jax(self):
        """``(jax, jax.numpy)``; importing them the first time counts as ``compile_time``."""
        from ..model._jax import jax_modules

        try:
            return self.first_time(jax_modules, "import jax")
        except ModuleNotFoundError as exc:
            raise not_installed(self._stepper.name, exc) from exc

    def imported(self, name):
        """The module ``name``; importing it the first time counts as ``compile_time``
        (``"import <name>"``): a one-off cost of the back end, like importing JAX."""
        module = sys.modules.get(name)
        if module is not None:
            return module
        try:
            with self.compiling(f"import {name}"):
                return importlib.import_module(name)
        except ModuleNotFoundError as exc:
            raise not_installed(self._stepper.name, exc) from exc

    def first_time(self, fn, label):
        """``fn()`` (a cached import or build), timed as ``compile_time`` unless it ran before."""
        if getattr(fn, "cache_info", None) is not None and fn.cache_info().currsize:
            return fn()
        with self.compiling(label):
            return fn()

    def program(self, key, build, label=None):
        """The cached program ``key`` (a tuple) of the model's skeleton; its build on first use
        counts as ``compile_time``, under ``label`` (default ``key[0]``)."""
        cache = self._stepper.model.shape_programs
        if key in cache:
            return cache.get(key, build)
        with self.compiling(label or key[0]):
            return cache.get(key, build)

    def warm(self, key, fn, *args):
        """Call the jitted ``fn`` once to compile it, the first time the model's skeleton uses ``key``."""
        if self._stepper.model.shape_programs.first_use(key):
            jax, _ = self.jax()
            with self.compiling(key):
                jax.block_until_ready(fn(*args))

    @contextlib.contextmanager
    def compiling(self, label):
        """Time spent inside is ``compile_time`` (of program ``label``), not ``wall_time``."""
        start = time.perf_counter()
        try:
            yield
        finally:
            spent = time.perf_counter() - start
            self.stats["compile_time"] += spent
            self.compile_times[label] = self.compile_times.get(label, 0.0) + spent


def _callers_errstate(progress):
    """``progress`` run under the numpy error settings of the caller, not of the counting run."""
    if progress is None:
        return None
    settings, call = np.geterr(), np.geterrcall()

    def report(t, dt):
        with np.errstate(**settings, call=call):
            progress(t, dt)
    return report


def _finite_min(y, state_range=None) -> float:
    """The smallest entry of the state ``y``; a :class:`StepFailure` where an entry is NaN or infinite.

    Two reductions without temporaries instead of ``isfinite``, ``all`` and
    ``min``: NaN propagates to both the minimum and the maximum, and an
    infinity of either sign shows in one of them.  ``state_range``, where
    given, is the stepper's ``(min, max)`` of ``y``, computed on the way.
    """
    if state_range is None:
        y = np.asarray(y)
        lo, hi = float(y.min()), float(y.max())
    else:
        lo, hi = state_range
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise StepFailure(**NONFINITE)
    return lo


def _check_progress(recent, t_end, budget) -> None:
    """Fail when the last ``STALL_WINDOW`` steps have stagnated.

    Stagnation is a mean step below ``STALL_REL * t`` whose pace would not
    reach ``t_end`` within the remaining step ``budget``: a step size that
    has collapsed relative to t, or no progress at all.  Small steps near
    ``t = 0`` (an initial layer) are not small relative to t.
    """
    if len(recent) <= STALL_WINDOW:
        return
    t = recent[-1]
    mean = (t - recent[0]) / STALL_WINDOW
    if mean >= STALL_REL * t or (mean > 0 and (t_end - t) / mean <= budget):
        return
    raise StepFailure(
        f"stagnated: the last {STALL_WINDOW} steps advanced t by {t - recent[0]:.3g} (mean step {mean:.3g} "
        f"at t = {t:.6g}); at that pace t_end = {t_end:g} is out of reach of max_steps",
        "loosen rtol/atol, use a smooth limiter (vanalbada), or another method (cvode-gmres, cvode, "
        "or an explicit tvd scheme for a non-stiff scene)", kind="stagnation")


def integrate(stepper, phi0, t_eval, t_end, *, steady_tol=None, progress=None) -> RawSolution:
    """Integrate ``stepper`` from ``t = 0`` to ``t_end``; see the module docstring."""
    errors = FloatingPointErrors()
    progress = _callers_errstate(progress)
    with errors.counting():
        raw = _integrate(stepper, phi0, t_eval, t_end, steady_tol, progress, errors)
    summary = errors.summary()
    if summary:  # stacklevel: here, Integrator.integrate, polyseg_mol._run's run and solve, then the caller
        warnings.warn(f"method {stepper.name!r}: {summary} inside the run, counted instead of shown one by one; "
                      "the run finished and its state stayed finite", RuntimeWarning, stacklevel=5)
    return raw


def _integrate(stepper, phi0, t_eval, t_end, steady_tol, progress, errors) -> RawSolution:
    run = stepper.run = Run(stepper, progress)
    stepper.t, stepper.t_old, stepper.t_end = 0.0, 0.0, float(t_end)
    stats = run.stats
    max_steps = stepper.settings["max_steps"]
    start = time.perf_counter()
    out_t, out_y = [], []
    t_steady = None
    closest = (math.inf, 0.0)  # smallest steady criterion seen at a step's end, and when
    recent = deque(maxlen=STALL_WINDOW + 1)  # t after the last calls of an adaptive stepper
    last_step = None  # the size of the last step that advanced t

    def record(t, y):
        y = np.array(y, dtype=float)
        try:
            stats["min_phi"] = min(stats["min_phi"], _finite_min(y))
        except StepFailure as failure:
            failure.t = t
            raise
        out_t.append(float(t))
        out_y.append(y)

    try:
        y0 = np.asarray(phi0, dtype=float).reshape(-1)
        if not np.all(np.isfinite(y0)):
            raise StepFailure("the initial state is not finite", "check the scene's initial mixture")
        stats["min_phi"] = float(np.min(y0))
        stepper.start(y0, np.asarray(t_eval, dtype=float), float(t_end), steady_tol, run)
        targets = deque(float(t) for t in t_eval)
        if steady_tol is not None and stepper.criterion() <= steady_tol:
            t_steady = 0.0
        while t_steady is None and targets and targets[0] <= 0.0:
            record(targets.popleft(), y0)
        adaptive = stepper.adaptive
        while t_steady is None and stepper.t < t_end:
            if stats["steps"] >= max_steps:
                raise StepFailure("too many steps", "raise max_steps, or use an implicit method", kind="steps")
            t_next = targets[0] if targets else t_end
            stats["steps"] += stepper.advance(min(t_next, t_end), max_steps - stats["steps"])
            last_step = stepper.last_step() or last_step
            lowest = _finite_min(stepper.y, stepper.state_range)
            if lowest < stats["min_phi"]:
                stats["min_phi"] = lowest
            if adaptive:
                recent.append(stepper.t)
                if len(recent) > STALL_WINDOW:  # stagnation is judged over a full window only
                    _check_progress(recent, t_end, max_steps - stats["steps"])
            if steady_tol is not None:
                t_steady = stepper.crossing(steady_tol)
                seen = stepper.criterion_seen() if t_steady is None else None
                if seen is not None:
                    closest = min(closest, (float(seen), float(stepper.t)))
            while targets and (targets[0] <= stepper.t if t_steady is None else targets[0] < t_steady):
                ti = targets.popleft()
                record(ti, stepper.state_at(ti))
            if progress is not None:
                progress(stepper.t if t_steady is None else t_steady, stepper.last_step() or math.nan)
        if t_steady is not None:
            record(t_steady, stepper.state_at(t_steady) if t_steady > 0 else y0)
    except StepFailure as failure:
        stats["steps"] += failure.steps
        run.finish(start)
        t_fail = stepper.t if failure.t is None else failure.t
        cause = likely_cause(failure.kind, stepper) if failure.kind else None
        advice = suggestion(failure.kind, stepper, failure.suggestion)
        step = (stepper.last_step() or last_step) if stats["steps"] else None
        summary = errors.summary()
        reason = f"{failure.reason} (after {summary} inside the run)" if summary else failure.reason
        raise SolverError(stepper.name, float(t_fail), stats, reason, advice,
                          cause=cause, step=step) from failure.__cause__
    run.finish(start)
    return RawSolution(t=np.asarray(out_t, dtype=float), y=np.asarray(out_y).reshape(len(out_t), y0.size),
                       stats=stats, t_steady=t_steady, compile_times=run.compile_times,
                       backend=stepper.backend,
                       closest_steady=closest if math.isfinite(closest[0]) and t_steady is None else None)
