"""The one integration loop: outputs, steady-state stop, step budget, checks, statistics.

:func:`integrate` drives any :class:`~._base.Integrator` through its
stepping contract.  It records the state at every requested output time,
stops at the steady state when asked (the paper's criterion
``int int |dphi/dt| dz ds <= steady_tol``; the crossing time is
``t_steady``, later outputs are dropped and the state at the crossing is
appended), enforces ``max_steps``, checks that the state stays finite and
that an adaptive method has not stagnated,
reports progress, and turns every failure into a
:class:`~polyseg_mol.SolverError` carrying the statistics.  The adapters
turn what their back end raises inside a step (:data:`BACKEND_ERRORS`) into
a :class:`StepFailure` with :func:`backend_failure`; a back end that is not
installed is a :class:`BackendNotInstalled` naming the package, before any
step.

numpy's floating-point errors inside a run (overflow, invalid value, divide
by zero: from the RHS at a state a failing step produced, or from a back
end's difference quotients) are counted, not warned about one by one: a
failed run names their count in its ``SolverError``, a finished run issues
one ``RuntimeWarning`` with it.  The progress callback runs under the
caller's own settings.

Statistics (:data:`STAT_KEYS`): counts are exact or ``None`` where the
method does not expose them; ``min_phi`` is the smallest volume fraction
density at any step's end or output (below zero where a method lost
positivity); ``wall_time`` excludes what ``compile_time``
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
from collections import Counter, deque
from dataclasses import dataclass, field

import numpy as np

from ..errors import SolverError
from ..model._jax import CACHE_EVENTS
from ._causes import likely_cause, suggestion

#: the statistics of every run, in :attr:`RawSolution.stats` and ``Result.stats`` (module docstring)
STAT_KEYS = ("steps", "rejected_steps", "rhs_evals", "jac_evals", "linear_solves",
             "wall_time", "compile_time", "cache_hits", "cache_misses", "min_phi")

NONFINITE = dict(reason="the state became NaN or infinite",
                 suggestion="lower cfl or loosen rtol/atol, use a smooth limiter (vanalbada), or check the scene",
                 kind="nonfinite")

#: what a back end raises from inside a step: SUNDIALS' and SuperLU's RuntimeError, JAX's runtime errors
#: (XlaRuntimeError, equinox's checks: RuntimeErrors), LAPACK's LinAlgError (a ValueError), FloatingPointError
BACKEND_ERRORS = (RuntimeError, ValueError, ArithmeticError)
#: the distribution that provides a back end's module, where its name differs
DISTRIBUTIONS = {"sksundae": "scikit-sundae"}

STALL_WINDOW = 100  # steps of an adaptive method over which its progress is judged
STALL_REL = 1e-6  # mean step, relative to t, below which a method that cannot finish has stagnated


def empty_stats() -> dict:
    return {k: (0.0 if k.endswith("time") else 0) for k in STAT_KEYS}


class StepFailure(Exception):
    """Raised by an integrator's ``start`` or ``advance``: why it stopped, and what to try.

    The loop turns it into a :class:`~polyseg_mol.SolverError` with the
    run's statistics and, where ``kind`` is given, the likely cause.

    Parameters
    ----------
    reason : str
        What went wrong, in words.
    suggestion : str
        What to try instead.
    t : float, optional
        The time reached, where it differs from the integrator's ``t``.
    steps : int, optional
        Steps taken in the failing call and not yet returned to the loop.
    kind : str, optional
        ``"error_test"``, ``"convergence"``, ``"stagnation"``,
        ``"singular"``, ``"nonfinite"``, ``"explicit_cost"``, ``"steps"`` or
        ``"backend"`` (the back end raised an error of its own): the
        failure's kind, from which the cause is inferred.

    Notes
    -----
    Raise it ``from`` the back end's exception, where there is one: the
    ``SolverError`` keeps it as its ``__cause__``.
    """

    def __init__(self, reason, suggestion, t=None, steps=0, kind=None):
        super().__init__(reason)
        self.reason, self.suggestion, self.t, self.steps, self.kind = reason, suggestion, t, steps, kind


def backend_failure(where: str, exc: BaseException, t=None, steps=0) -> StepFailure:
    """The :class:`StepFailure` of an exception ``exc`` raised inside a back end's step (``where``:
    ``"scikit-sundae's CVODE"``, ...): its type and the first line of its message are the reason,
    and a singular matrix is told apart from the rest.  Raise it ``from exc``."""
    lines = [line for line in str(exc).splitlines() if line.strip()]
    text = lines[0].strip()[:300] if lines else "no message"
    reason = f"{where} raised {type(exc).__name__}: {text}"
    if "singular" in text.lower():
        return StepFailure(reason, "use cvode-sparse (an exact Jacobian), or loosen rtol/atol", t=t, steps=steps,
                           kind="singular")
    return StepFailure(reason, "use another method (cvode-gmres, cvode-sparse, or an explicit tvd scheme), or "
                       "loosen rtol/atol", t=t, steps=steps, kind="backend")


class BackendNotInstalled(ImportError, ValueError):
    """A method's back end is not installed: an :class:`ImportError` naming the package to install.

    Also a :class:`ValueError`, like every refusal before any work (the
    command line reports it as one, with exit status 2).
    """


def not_installed(method: str, exc: ModuleNotFoundError) -> BackendNotInstalled:
    """The :class:`BackendNotInstalled` of ``method`` whose import raised ``exc``; raise it ``from exc``."""
    module = (exc.name or "?").partition(".")[0]
    dist = DISTRIBUTIONS.get(module, module)
    return BackendNotInstalled(f"method {method!r} needs the {dist} package (module {module!r}), which is not "
                               f"installed: pip install {dist}", name=module)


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
        ``"numpy"`` or ``"jax"``: the array library of the RHS.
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


class FloatingPointErrors:
    """numpy's floating-point errors inside a run, counted by kind (``np.errstate`` calls it).

    Attributes
    ----------
    counts : collections.Counter
        ``"overflow"``, ``"invalid value"``, ``"divide by zero"`` -> count.
    """

    def __init__(self):
        self.counts = Counter()

    def __call__(self, kind, flag):
        self.counts[kind] += 1

    def counting(self):
        """The ``np.errstate`` under which errors are counted here instead of warned about."""
        return np.errstate(divide="call", over="call", invalid="call", call=self)

    def summary(self) -> str | None:
        """``"531 floating-point errors (overflow 412, invalid value 119)"``, or None where there were none."""
        total = sum(self.counts.values())
        if not total:
            return None
        kinds = ", ".join(f"{kind} {n}" for kind, n in self.counts.most_common())
        return f"{total} floating-point error{'s' if total > 1 else ''} ({kinds})"


def _callers_errstate(progress):
    """``progress`` run under the numpy error settings of the caller, not of the counting run."""
    if progress is None:
        return None
    settings, call = np.geterr(), np.geterrcall()

    def report(t, dt):
        with np.errstate(**settings, call=call):
            progress(t, dt)
    return report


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
    if summary:  # stacklevel: here, Integrator.integrate, polyseg_mol._solve's _solve and solve, then the caller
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
        if not np.all(np.isfinite(y)):
            raise StepFailure(**NONFINITE, t=t)
        stats["min_phi"] = min(stats["min_phi"], float(np.min(y)))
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
        while t_steady is None and stepper.t < t_end:
            if stats["steps"] >= max_steps:
                raise StepFailure("too many steps", "raise max_steps, or use an implicit method", kind="steps")
            t_next = targets[0] if targets else t_end
            stats["steps"] += stepper.advance(min(t_next, t_end), max_steps - stats["steps"])
            last_step = stepper.last_step() or last_step
            if not np.all(np.isfinite(stepper.y)):
                raise StepFailure(**NONFINITE)
            stats["min_phi"] = min(stats["min_phi"], float(np.min(stepper.y)))
            if stepper.adaptive:
                recent.append(stepper.t)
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
