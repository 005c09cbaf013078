"""The compiled diffrax solve of a model: terms, solver, step control, event and outputs.

A whole solve (steps, outputs, steady-state event) is one ahead-of-time
compiled float64 XLA program.  The model's terms give the vector fields:
all of them for the fully implicit and the explicit methods; for the IMEX
method the non-linear terms explicit and the linear ones implicit
(``MultiTerm(ODETerm(explicit), ODETerm(implicit))``, as KenCarp4 expects).
The Newton systems of the implicit methods are solved by the structured
solvers of :mod:`._linear`.  This module imports diffrax; it is
imported only when a diffrax method runs.
"""

from __future__ import annotations

import contextlib

import diffrax
import jax
import jax.numpy as jnp
import optimistix as optx

from ...model._diagnostics import steady_criterion
from ...model._jax import parameter_shapes
from . import _host
from ._chord import LinearChord, RobustChord
from ._linear import BlockTridiagonal, Dense, SizeTridiagonal

DT_MIN_REL = 1e-12  # step size underflow, relative to t_end
EVENT_RTOL = 1e-10  # relative location accuracy of the steady-state time
RESOLVED_ULPS = 8  # width, in float64 spacings of t, of a bracket the event's bisection cannot usefully halve
PROGRESS_INCREMENT = 0.01  # fraction of t_end between progress reports

_count_rhs = _host.count("rhs_evals")


class _Meter(diffrax.AbstractProgressMeter):
    """Reports progress to the run of ``token`` every ``PROGRESS_INCREMENT`` of the run."""

    token: object
    t_end: object

    def init(self):
        return jnp.array(0.0)

    def step(self, state, progress):
        due = (progress - state >= PROGRESS_INCREMENT) | (progress == 1)
        jax.lax.cond(due, lambda: jax.debug.callback(_host.progress, self.token, progress * self.t_end),
                     lambda: None)
        return jnp.where(due, progress, state)

    def close(self, state):
        pass


class TimeBracketBisection(optx.Bisection):
    """optimistix's bisection, that also stops once the time bracket is at float64's resolution.

    :class:`~optimistix.Bisection` stops when the bracket is below
    ``atol + rtol |t|`` *and* ``|f| < atol``.  With ``f`` the steady criterion
    minus ``steady_tol`` and ``atol`` a fraction of ``steady_tol``, a small
    ``steady_tol`` asks for the criterion to an accuracy it cannot be computed
    to (it sums differences of fluxes and carries their round-off, far above
    ``1e-10 * steady_tol`` on a diffusive scene at ``steady_tol = 1e-8``): the
    bracket shrank to adjacent floats and the search ran out of steps.  The
    bracket keeps a sign change of ``f``, so once it is ``RESOLVED_ULPS``
    float64 spacings wide the crossing is located as well as t can be, and the
    search stops there.  Where ``|f|`` can be resolved the search ends as
    optimistix's does, at the same step.
    """

    def terminate(self, fn, y, args, options, state, tags):
        done, result = super().terminate(fn, y, args, options, state, tags)
        width = jnp.abs(state.lower - state.upper)
        resolved = width <= RESOLVED_ULPS * jnp.finfo(width.dtype).eps * jnp.abs(y)
        return done | resolved, result


def event_root_finder(steady_tol):
    """The root finder of the steady-state event: the crossing time to ``EVENT_RTOL`` relative to t
    and the criterion to ``EVENT_RTOL * steady_tol``, or the time to float64's resolution where the
    criterion cannot be computed that accurately (:class:`TimeBracketBisection`)."""
    return TimeBracketBisection(rtol=EVENT_RTOL, atol=EVENT_RTOL * steady_tol, flip=True)


def newton_solver(model, terms, linear_solver, token=None):
    """``(lineax solver, RHS-equivalent passes per Jacobian)`` for implicit ``terms``."""
    coupled = any(t.couples_sizes for t in terms)
    r = max((t.radius for t in terms), default=1)
    kw = dict(nz=model.nz, ns=model.ns, token=token)
    if coupled or r > 1:
        cls = Dense if linear_solver == "dense" else BlockTridiagonal
        return cls(**kw, r=max(r, 1)), 1 + (2 * max(r, 1) + 1) * model.ns
    return SizeTridiagonal(**kw), 1 + 3


def implicit_terms(model, scheme):
    """The terms the Newton iterations of ``scheme`` solve for: all, or the linear ones (IMEX)."""
    return tuple(t for t in model.terms if t.linear) if scheme == "imex" else model.terms


def build(model, scheme, n_eval, has_event, has_progress, max_steps, linear_solver, count):
    """The AOT-compiled solve; ``scheme`` is ``"implicit"``, ``"imex"`` or ``"explicit"``.

    Arguments of the program: ``(parameters, y0, ts, t_end, rtol, atol, steady_tol,
    token)``, where ``parameters`` are the model's
    (:meth:`~polyseg_mol.model._model.Model.parameters`), so the program serves every
    model of its skeleton; it returns ``(ts, ys, result, stats)`` of
    :func:`diffrax.diffeqsolve`.
    """
    return lowered(model, scheme, n_eval, has_event, has_progress, max_steps, linear_solver, count).compile()


def lowered(model, scheme, n_eval, has_event, has_progress, max_steps, linear_solver, count):
    """The solve of :func:`build`, traced and lowered but not compiled."""
    shape = (model.nz, model.ns)

    def field(m, terms, token):
        def f(t, y, args):
            out = m.tendency(y.reshape(shape), jnp, terms).reshape(-1)
            if count:
                jax.debug.callback(_count_rhs, token)
            return out
        return f

    def solver_and_terms(m, token):
        if scheme == "explicit":
            return diffrax.Tsit5(), diffrax.ODETerm(field(m, None, token))
        newton_terms = implicit_terms(m, scheme)
        lin, _ = newton_solver(m, newton_terms, linear_solver, token if count else None)
        if scheme == "imex":
            explicit_terms = tuple(t for t in m.terms if not t.linear)
            root = diffrax.with_stepsize_controller_tols(LinearChord)(linear_solver=lin)
            return diffrax.KenCarp4(root_finder=root), diffrax.MultiTerm(
                diffrax.ODETerm(field(m, explicit_terms, token)), diffrax.ODETerm(field(m, newton_terms, token)))
        root = diffrax.with_stepsize_controller_tols(RobustChord)(linear_solver=lin)
        return diffrax.Kvaerno5(root_finder=root), diffrax.ODETerm(field(m, None, token))

    def initial_step(f, y0, t_end, rtol, atol):
        """First step: ``0.01 |y0| / |f(y0)|`` in the tolerance-scaled max norm.

        This is the first estimate of Hairer, Norsett & Wanner's starting step
        (one RHS evaluation), with the max norm because at the start only the
        cells next to the walls move.  diffrax applies its own choice only to a
        bare ``ODETerm`` and otherwise starts at 0.01; at fine grids that, and
        HNW's second (error-order) estimate, cost a string of rejected --
        for the implicit methods re-factorised -- steps.
        """
        scale = atol + rtol * jnp.abs(y0)
        d0 = jnp.max(jnp.abs(y0) / scale)
        d1 = jnp.max(jnp.abs(f(0.0, y0, None)) / scale)
        h0 = jnp.where((d0 < 1e-5) | (d1 < 1e-5), 1e-6 * t_end, 0.01 * d0 / jnp.where(d1 > 0, d1, 1.0))
        h0 = jnp.where(jnp.isfinite(h0) & (h0 > 0), h0, 1e-6 * t_end)
        return jnp.minimum(h0, t_end)

    def run(parameters, y0, ts, t_end, rtol, atol, steady_tol, token):
        m = model.bind(parameters, jnp)
        solver, terms = solver_and_terms(m, token)
        full = field(m, None, token)
        controller = diffrax.PIDController(rtol=rtol, atol=atol, dtmin=DT_MIN_REL * t_end, force_dtmin=False)
        event = None
        if has_event:
            def distance(t, y, args, **kw):
                return steady_criterion(m, full(t, y, args).reshape(shape), jnp) - steady_tol

            event = diffrax.Event(distance, direction=False, root_finder=event_root_finder(steady_tol))
        sol = diffrax.diffeqsolve(
            terms, solver, t0=0.0, t1=t_end, dt0=initial_step(full, y0, t_end, rtol, atol), y0=y0,
            saveat=diffrax.SaveAt(ts=ts, t1=True), stepsize_controller=controller,
            event=event, max_steps=max_steps, throw=False, adjoint=diffrax.ForwardMode(),
            progress_meter=_Meter(token, t_end) if has_progress else diffrax.NoProgressMeter(),
        )
        stats = {k: sol.stats[k] for k in ("num_steps", "num_accepted_steps", "num_rejected_steps")}
        return sol.ts, sol.ys, sol.result, stats

    scalar = jax.ShapeDtypeStruct((), jnp.float64)
    args = (parameter_shapes(model),
            jax.ShapeDtypeStruct((model.n_unknowns,), jnp.float64),
            jax.ShapeDtypeStruct((n_eval,), jnp.float64), scalar, scalar, scalar, scalar,
            jax.ShapeDtypeStruct((), jnp.int64))
    with _checks_without_callbacks():
        return jax.jit(run).lower(*args)


@contextlib.contextmanager
def _checks_without_callbacks():
    """Trace equinox's runtime checks (``error_if``) as NaN results, not host callbacks.

    diffrax checks its inputs at run time (output times increasing and inside
    ``[t0, t1]``, ...); equinox's default raises from a Python callback, and
    JAX does not write a program with host callbacks to the persistent
    cache, so every process would compile the solve again
    (``comparisons/bench_startup.py --diffrax`` measures the difference).
    With ``nan`` a failed check fills the outputs with NaN, which the
    integration loop reports as a :class:`~polyseg_mol.SolverError`.  The
    switch is equinox's own setting (``EQX_ON_ERROR``), changed only while
    this package traces its program, and only from its default ``raise``.
    Programs with a progress bar or ``count_evals`` keep their callbacks and
    are not cached.
    """
    try:
        from equinox import _errors
    except ImportError:  # a future equinox without the module: callbacks stay, nothing breaks
        yield
        return
    previous = getattr(_errors, "EQX_ON_ERROR", None)
    if previous != "raise":
        yield
        return
    _errors.EQX_ON_ERROR = "nan"
    try:
        yield
    finally:
        _errors.EQX_ON_ERROR = previous


def suggestion(result):
    """``(reason, suggestion, kind)`` for a failed diffrax result code (kind: see :mod:`._causes`)."""
    R = diffrax.RESULTS
    if result == R.max_steps_reached:
        return "too many steps", "raise max_steps, or use an implicit method (diffrax-kvaerno5)", "steps"
    if result == R.dt_min_reached:
        return ("the step size underflowed (Newton iterations kept failing or the state "
                "became NaN)", "use a smooth limiter (vanalbada), loosen rtol/atol, or try cvode", "convergence")
    return R[result], "loosen rtol/atol or use a smooth limiter (vanalbada)", None
