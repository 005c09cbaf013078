"""diffrax (JAX) integrators on the one RHS, with structure-aware linear solvers.

Methods
-------
- ``diffrax-kvaerno5``: Kvaerno's 5(4) ESDIRK, fully implicit.  Each stage's
  chord (simplified Newton) iteration solves ``(I - gamma h J) x = b`` with the
  full Jacobian ``J``, which couples every size through the face mean size.
- ``diffrax-kencarp4``: Kennedy & Carpenter's 4(3) IMEX ARK: the limited
  segregation flux explicit, the linear diffusion implicit
  (``MultiTerm(ODETerm(explicit), ODETerm(implicit))``, as KenCarp4 expects).
  The step is bounded by the explicit advective stability limit.
- ``diffrax-tsit5``: Tsitouras' 5(4) explicit Runge--Kutta.

All run in float64 with a ``PIDController(rtol, atol)``; a whole solve
(steps, outputs, steady-state event) is one ahead-of-time compiled XLA program.

Linear solvers (no dense Jacobian above ``DENSE_MAX`` unknowns)
---------------------------------------------------------------
By default diffrax materialises the ``N x N`` Jacobian with ``N`` forward
passes and LU-factorises it.  Here the root finder gets a lineax solver that
knows the stencil (see :mod:`polyseg_mol._jacobian`):

- ``BlockTridiagonal`` (Kvaerno5, sizes coupled).  The iteration matrix
  ``M = I - gamma h J`` is read from ``(2r + 1) ns`` coloured products
  ``M s_c`` of the (already linearised) operator that diffrax passes -- a
  number independent of ``nz`` (``r`` = stencil radius, 2 for limited
  reconstructions).  Grouping ``r`` cells (``m = r ns`` unknowns, z-major)
  per block makes ``M`` exactly block tridiagonal; block Thomas elimination
  (``lax.scan`` over ``nz / r`` blocks, LU with partial pivoting of each
  ``m x m`` pivot block) factorises it once per step, and each chord
  iteration costs two sweeps of ``m x m`` triangular solves and mat-vecs.
  Work per factorisation ``~ (14/3) r^2 nz ns^3``, memory ``~ 3 r nz ns^2``:
  linear in ``nz``, cubic in ``ns``.  The solve is exact, so the iteration
  converges as with a dense LU (same steps and rejections, checked).
  Matrix-free GMRES was not used: a good preconditioner is needed (CVODE's
  uses the Jacobian with the face mean size frozen, which cannot be
  recovered from the operator diffrax hands to the linear solver), and the
  natural one from that operator is this banded solve itself.
- ``SizeTridiagonal`` (KenCarp4's implicit diffusion; Kvaerno5 when sizes do
  not couple).  Diffusion keeps sizes apart: per size ``M`` is tridiagonal in
  ``z``, read from 3 coloured products and solved with
  ``lax.linalg.tridiagonal_solve`` batched over sizes, ``O(N)``.
- ``linear_solver="dense"``: the same coloured matrix in a dense LU, a
  cross-check (slower even at N = 200), refused above ``DENSE_MAX``.

Chord termination
-----------------
diffrax's ``VeryChord`` accepts a stage only after two iterations with a
contraction rate below 1.  When the predictor is already good both
corrections are round-off, the "rate" is noise near 1, and the stage is
declared divergent and the step rejected: on paper-fig2 at rtol 1e-8 about
half of all Kvaerno5 steps were rejected (439 of 912), and KenCarp4 stalled
at t = 0.11 (1e6 steps).  ``RobustChord`` also accepts once a correction is
below ``kappa`` (1e-2) in the tolerance-scaled norm (Kvaerno5: 95 steps, none
rejected).  ``LinearChord`` (KenCarp4) stops after one iteration, which is
exact: the implicit term is linear, its Jacobian constant and the diagonal
coefficient the same in every stage, so the chord matrix is the exact one.

Start
-----
diffrax only picks a first step for a bare ``ODETerm`` and otherwise starts at
0.01; the adapter passes ``0.01 |y0| / |f(y0)|`` in the tolerance-scaled max
norm (the first estimate of Hairer, Norsett & Wanner), which removed the
start-up rejections (each a re-factorisation) at nz = 1000.

Compilation
-----------
The program is compiled with ``jax.jit(run).lower(...).compile()``, so
``compile_time`` is measured apart from ``wall_time`` (which excludes it),
and cached per model (``_jax.model_key``), method, number of output times,
event and progress switches, ``max_steps``, ``linear_solver`` and
``count_evals``.  ``rtol``, ``atol``, ``t_end``, the output times and
``steady_tol`` are traced arguments: changing them does not recompile.
``compile_time`` is reported by the first run of a compiled program, 0 after.

Steady state
------------
``diffrax.Event`` with the real-valued condition
``int int |dphi/dt| dz ds - steady_tol`` (the paper's criterion, section 4.3),
triggered on a down-crossing and located by bisection on the solver's dense
output (relative ``1e-10``).  Outputs later than the event are dropped and the
state at ``t_steady`` appended.  A state already below the threshold at
``t = 0`` returns ``t_steady = 0`` without integrating.

Statistics
----------
``steps`` (accepted) and ``rejected_steps`` come from ``sol.stats``.
``jac_evals`` is exact: Kvaerno5 and KenCarp4 linearise once per attempted
step (at their second stage); each Jacobian is also charged
``1 + (2r + 1) ns`` (or ``1 + 3``) RHS passes, as the CVODE adapters charge
theirs.  The chord iteration counts stay inside diffrax, so by default the
implicit methods report ``rhs_evals`` and ``linear_solves`` as ``None``.
Tsit5's ``rhs_evals`` is exact by formula, ``6`` per attempted step (FSAL) +
``1`` (first stage) + ``1`` (first-step choice); with the steady event its
bisection is not known, so ``None``.  ``count_evals=True`` counts every
evaluation and solve exactly with host callbacks (in KenCarp4 the explicit
and implicit parts each count as one evaluation), at ~0.1 ms per callback:
it made paper-fig2 10x slower, so it is a diagnostic, off by default.

Measured on a shared, loaded 2-core CPU (run time without compilation, best
of 5 interleaved runs; paper-fig2, rtol 1e-8, atol 1e-9).  van Albada: cvode
0.17-0.27 s (376 steps), kvaerno5 0.40-0.61 s (96 steps, 2 rejected) -- 1.6
to 2.7x cvode --, kencarp4 0.12-0.15 s, tsit5 0.015-0.03 s.  SuperBee: cvode
0.60 s, kvaerno5 1.34 s (191 steps, 115 rejected: the kinks cost chord
convergence, but it does not stall), kencarp4 0.13 s, tsit5 0.026 s.
Compilation 5-25 s per program.  At N = 1e5 (nz = 5000, ns = 20, t_end =
0.005, rtol 1e-6) kvaerno5 took ~16 s per step (10 steps, none rejected,
1.1 GB) against cvode's 25 s for all 45 of its steps: diffrax re-linearises
and re-factorises every step, CVODE reuses its Jacobian; kencarp4 needed
3.4 s.
"""

from __future__ import annotations

import functools
import threading
import time

import numpy as np

from .._diagnostics import steady_criterion
from .._errors import SolverError
from .._jacobian import stencil_radius
from .._jax import jax_modules, model_key
from ._base import Integrator, RawSolution, empty_stats

DENSE_MAX = 3000  # unknowns above which a dense Jacobian is refused
DT_MIN_REL = 1e-12  # step size underflow, relative to t_end
EVENT_RTOL = 1e-10  # relative location accuracy of the steady-state time
PROGRESS_INCREMENT = 0.01  # fraction of t_end between progress(t) calls

_METHODS = ("diffrax-kvaerno5", "diffrax-kencarp4", "diffrax-tsit5")
_LINEAR_SOLVERS = ("auto", "dense")

# -- host-side counters and progress (callbacks from inside the compiled program)
_lock = threading.Lock()
_counts = {"rhs": 0, "solve": 0}
_progress_slot: list = [None, 1.0]  # (callback, t_end) of the run in flight


def _tick(kind):
    def cb(*_):
        with _lock:
            _counts[kind] += 1
    return cb


def _report_progress(frac):
    callback, t_end = _progress_slot
    if callback is not None:
        callback(float(frac) * t_end)


# -- lineax solvers -----------------------------------------------------------------


def _linear_solvers():
    """Define the lineax solver classes (lazily: jax is imported on first use)."""
    jax, jnp = jax_modules()
    import equinox as eqx
    import lineax as lx
    from jax.scipy.linalg import lu_factor, lu_solve

    def coloured_product(operator, colours, n_colours):
        """``M S`` for the seed matrix ``S`` of ``colours`` (one JVP per colour)."""
        n = colours.shape[0]

        def column(c):
            return operator.mv((colours == c).astype(jnp.float64))

        out = jax.lax.map(column, jnp.arange(n_colours), batch_size=n_colours if n < 50_000 else 8)
        return out.T  # (N, n_colours)

    def checked(x):
        ok = jnp.all(jnp.isfinite(x))
        return x, lx.RESULTS.where(ok, lx.RESULTS.successful, lx.RESULTS.singular)

    class _Base(lx.AbstractLinearSolver):
        nz: int = eqx.field(static=True)
        ns: int = eqx.field(static=True)
        count: bool = eqx.field(static=True)

        def transpose(self, state, options):
            raise NotImplementedError("the diffrax adapter does not differentiate its solves")

        def conj(self, state, options):
            return state, options

        def assume_full_rank(self):
            return True

        def _counted(self, x):
            if self.count:
                jax.debug.callback(_tick("solve"))
            return x

    class SizeTridiagonal(_Base):
        """``M`` tridiagonal in z for every size (diffusion only), z-major layout."""

        def init(self, operator, options):
            nz, ns = self.nz, self.ns
            cell = jnp.repeat(jnp.arange(nz), ns)
            comp = coloured_product(operator, cell % 3, 3).reshape(nz, ns, 3)
            i = jnp.arange(nz)
            pick = lambda d: jnp.take_along_axis(  # noqa: E731
                comp, ((i + d) % 3)[:, None, None], axis=2)[..., 0]
            d = pick(0).T  # (ns, nz)
            dl = jnp.where(i[None, :] > 0, pick(-1).T, 0.0)
            du = jnp.where(i[None, :] < nz - 1, pick(1).T, 0.0)
            return dl, d, du

        def compute(self, state, vector, options):
            dl, d, du = state
            b = vector.reshape(self.nz, self.ns).T[..., None]
            x = jax.lax.linalg.tridiagonal_solve(dl, d, du, b)[..., 0].T.reshape(-1)
            x, res = checked(self._counted(x))
            return x, res, {}

    class BlockTridiagonal(_Base):
        """``M`` block tridiagonal with blocks of ``r`` cells x ``ns`` sizes (z-major)."""

        r: int = eqx.field(static=True)

        def blocks(self, operator):
            """Sub-, main and super-diagonal blocks, each (nz / r, r ns, r ns)."""
            nz, ns, r = self.nz, self.ns, self.r
            period = 2 * r + 1
            nb = -(-nz // r)
            m = r * ns
            cell = jnp.repeat(jnp.arange(nz), ns)
            size = jnp.tile(jnp.arange(ns), nz)
            comp = coloured_product(operator, (cell % period) * ns + size, period * ns)
            # One gather: entry (row cell i, size j; column cell c, size k) of M is
            # comp[i ns + j, (c mod period) ns + k] where |c - i| <= r.
            shape = (nb, 3, r, ns, r, ns)  # block, block column, p, j, p', k
            blk, q, p, j, pc, k = (jax.lax.broadcasted_iota(jnp.int32, shape, a) for a in range(6))
            i = blk * r + p
            c = (blk + q - 1) * r + pc
            inside = (i < nz) & (c >= 0) & (c < nz) & (jnp.abs(c - i) <= r)
            flat = jnp.where(inside, (i * ns + j) * (period * ns) + (c % period) * ns + k, 0)
            vals = jnp.where(inside, comp.reshape(-1)[flat], 0.0)
            vals = jnp.where((i >= nz) & (c == i) & (j == k), 1.0, vals)  # padding cells: identity
            blocks = vals.reshape(nb, 3, m, m)
            return blocks[:, 0], blocks[:, 1], blocks[:, 2]

        def init(self, operator, options):
            lower, diag, upper = self.blocks(operator)
            m = diag.shape[1]

            def forward(e_prev, blk):
                low, dia, up = blk
                piv = lu_factor(dia - low @ e_prev)
                e = lu_solve(piv, up)
                return e, (piv, e)

            _, (pivots, e) = jax.lax.scan(forward, jnp.zeros((m, m)), (lower, diag, upper))
            return pivots, e, lower

        def compute(self, state, vector, options):
            (lu, piv), e, lower = state
            nz, ns, r = self.nz, self.ns, self.r
            nb, m = lu.shape[0], r * ns
            b = jnp.concatenate([vector, jnp.zeros(nb * m - nz * ns)]).reshape(nb, m)

            def fwd(y_prev, blk):
                lu_b, piv_b, low, rhs = blk
                y = lu_solve((lu_b, piv_b), rhs - low @ y_prev)
                return y, y

            _, y = jax.lax.scan(fwd, jnp.zeros(m), (lu, piv, lower, b))

            def back(x_next, blk):
                y_b, e_b = blk
                x = y_b - e_b @ x_next
                return x, x

            _, x = jax.lax.scan(back, jnp.zeros(m), (y, e), reverse=True)
            x, res = checked(self._counted(x.reshape(-1)[: nz * ns]))
            return x, res, {}

    class Dense(BlockTridiagonal):
        """The same coloured matrix scattered into a dense one: LU with partial pivoting."""

        def init(self, operator, options):
            lower, diag, upper = self.blocks(operator)
            nb, m = diag.shape[0], diag.shape[1]
            b = jnp.arange(nb)
            full = jnp.zeros((nb, m, nb, m))
            full = full.at[b, :, b, :].set(diag)
            full = full.at[b[1:], :, b[:-1], :].set(lower[1:])
            full = full.at[b[:-1], :, b[1:], :].set(upper[:-1])
            n = self.nz * self.ns
            return lu_factor(full.reshape(nb * m, nb * m)[:n, :n])

        def compute(self, state, vector, options):
            x, res = checked(self._counted(lu_solve(state, vector)))
            return x, res, {}

    return SizeTridiagonal, BlockTridiagonal, Dense


def _root_finders():
    """Chord iterations with a termination test that survives round-off.

    diffrax's ``VeryChord`` accepts only after two iterations whose
    contraction rate is below 1; when the predictor is already accurate both
    corrections are round-off, the rate is noise around 1 and the stage is
    declared divergent -- the step is rejected, and at rtol 1e-8 about half
    of all Kvaerno5 steps were (KenCarp4 stalled outright at t = 0.11 on
    paper-fig2).  ``RobustChord`` also accepts as soon as a correction is
    below ``kappa`` in the tolerance-scaled norm.  ``LinearChord`` stops
    after one iteration: exact when the implicit term is linear and the chord
    matrix is its exact iteration matrix (KenCarp4's diffusion, whose
    Jacobian is constant, with the same diagonal coefficient in every stage).
    """
    import diffrax
    import jax.numpy as jnp
    import optimistix as optx

    class RobustChord(diffrax.VeryChord):
        def terminate(self, fn, y, args, options, state, tags):
            del fn, y, args, options, tags
            at_least_two = state.step >= 2
            rate = state.diffsize / state.diffsize_prev
            factor = state.diffsize * rate / (1 - rate)
            tiny = (state.step >= 1) & (state.diffsize < self.kappa)
            diverged = at_least_two & ~tiny & (~jnp.isfinite(rate) | (rate > 2))
            converged = tiny | (at_least_two & (factor > 0) & (factor < self.kappa))
            linfail = state.result != optx.RESULTS.successful
            result = optx.RESULTS.where(
                linfail, state.result,
                optx.RESULTS.where(diverged, optx.RESULTS.nonlinear_divergence, optx.RESULTS.successful))
            return linfail | converged | diverged, result

    class LinearChord(diffrax.VeryChord):
        def terminate(self, fn, y, args, options, state, tags):
            del fn, y, args, options, tags
            return state.step >= 1, state.result

    return RobustChord, LinearChord


# -- the compiled program --------------------------------------------------------------

_MODELS: dict = {}


class _Program:
    """One AOT-compiled solve and what is needed to interpret its statistics."""

    def __init__(self, executable, compile_seconds, jac_cost):
        self.executable = executable
        self.compile_seconds = compile_seconds
        self.jac_cost = jac_cost  # RHS-equivalent passes per Jacobian
        self.compiled_once = False


def _program(model, method, n_eval, has_event, has_progress, max_steps, linear_solver, count):
    key = model_key(model)
    _MODELS.setdefault(key, model)
    return _build(key, method, n_eval, has_event, has_progress, max_steps, linear_solver, count)


@functools.lru_cache(maxsize=32)
def _build(key, method, n_eval, has_event, has_progress, max_steps, linear_solver, count):
    jax, jnp = jax_modules()
    import diffrax
    import optimistix as optx

    from .._operators import advective_flux, diffusive_flux, divergence, tendency

    model = _MODELS[key]
    shape = (model.nz, model.ns)
    w = jnp.asarray(model.sizes.w)
    dz = model.grid.dz

    def counted(fn):
        if not count:
            return fn

        def wrapped(t, y, args):
            out = fn(t, y, args)
            jax.debug.callback(_tick("rhs"))
            return out
        return wrapped

    def full(t, y, args):
        return tendency(model, y.reshape(shape), jnp).reshape(-1)

    def explicit(t, y, args):
        phi = y.reshape(shape)
        if not model.has_segregation:
            return jnp.zeros_like(y)
        return divergence(model, advective_flux(model, phi, jnp)[0], jnp).reshape(-1)

    def implicit(t, y, args):
        phi = y.reshape(shape)
        if not model.has_diffusion:
            return jnp.zeros_like(y)
        return divergence(model, diffusive_flux(model, phi), jnp).reshape(-1)

    SizeTridiagonal, BlockTridiagonal, Dense = _linear_solvers()
    r = max(stencil_radius(model), 1)
    n = model.n_unknowns
    jac_cost = 0
    if method == "diffrax-tsit5":
        terms = diffrax.ODETerm(counted(full))
        solver = diffrax.Tsit5()
    else:
        if method == "diffrax-kencarp4":
            terms = diffrax.MultiTerm(diffrax.ODETerm(counted(explicit)),
                                      diffrax.ODETerm(counted(implicit)))
            coupled = False
        else:
            terms = diffrax.ODETerm(counted(full))
            coupled = model.has_segregation
        if linear_solver == "dense" and coupled:
            lin = Dense(nz=model.nz, ns=model.ns, count=count, r=r)
            jac_cost = 1 + (2 * r + 1) * model.ns
        elif coupled:
            lin = BlockTridiagonal(nz=model.nz, ns=model.ns, count=count, r=r)
            jac_cost = 1 + (2 * r + 1) * model.ns
        else:
            lin = SizeTridiagonal(nz=model.nz, ns=model.ns, count=count)
            jac_cost = 1 + 3
        RobustChord, LinearChord = _root_finders()
        chord = LinearChord if method == "diffrax-kencarp4" else RobustChord
        root = diffrax.with_stepsize_controller_tols(chord)(linear_solver=lin)
        cls = diffrax.KenCarp4 if method == "diffrax-kencarp4" else diffrax.Kvaerno5
        solver = cls(root_finder=root)

    def criterion(y):
        rate = tendency(model, y.reshape(shape), jnp)
        if count:
            jax.debug.callback(_tick("rhs"))
        return jnp.sum(jnp.abs(rate) @ w) * dz

    class _Meter(diffrax.AbstractProgressMeter):
        def init(self):
            return jnp.array(0.0)

        def step(self, state, progress):
            due = (progress - state >= PROGRESS_INCREMENT) | (progress == 1)
            jax.lax.cond(due, lambda: jax.debug.callback(_report_progress, progress), lambda: None)
            return jnp.where(due, progress, state)

        def close(self, state):
            pass

    def initial_step(y0, t_end, rtol, atol):
        """First step: ``0.01 |y0| / |f(y0)|`` in the tolerance-scaled max norm.

        This is the first estimate of Hairer, Norsett & Wanner's starting step
        (one RHS evaluation), with the max norm because at the start only the
        cells next to the walls move.  diffrax applies its own choice only to a
        bare ``ODETerm`` and otherwise starts at 0.01; at fine grids that, and
        HNW's second (error-order) estimate, cost a string of rejected --
        for the implicit methods re-factorised -- steps (nz = 1000: 3-5
        rejections, none with this start).
        """
        scale = atol + rtol * jnp.abs(y0)
        d0 = jnp.max(jnp.abs(y0) / scale)
        d1 = jnp.max(jnp.abs(counted(full)(0.0, y0, None)) / scale)
        h0 = jnp.where((d0 < 1e-5) | (d1 < 1e-5), 1e-6 * t_end, 0.01 * d0 / jnp.where(d1 > 0, d1, 1.0))
        h0 = jnp.where(jnp.isfinite(h0) & (h0 > 0), h0, 1e-6 * t_end)
        return jnp.minimum(h0, t_end)

    def run(y0, ts, t_end, rtol, atol, steady_tol):
        controller = diffrax.PIDController(rtol=rtol, atol=atol, dtmin=DT_MIN_REL * t_end,
                                           force_dtmin=False)
        event = None
        if has_event:
            event = diffrax.Event(lambda t, y, args, **kw: criterion(y) - steady_tol,
                                  root_finder=optx.Bisection(rtol=EVENT_RTOL, atol=EVENT_RTOL * steady_tol,
                                                             flip=True),
                                  direction=False)
        sol = diffrax.diffeqsolve(
            terms, solver, t0=0.0, t1=t_end, dt0=initial_step(y0, t_end, rtol, atol), y0=y0,
            saveat=diffrax.SaveAt(ts=ts, t1=True), stepsize_controller=controller,
            event=event, max_steps=max_steps, throw=False, adjoint=diffrax.ForwardMode(),
            progress_meter=_Meter() if has_progress else diffrax.NoProgressMeter(),
        )
        stats = {k: sol.stats[k] for k in ("num_steps", "num_accepted_steps", "num_rejected_steps")}
        return sol.ts, sol.ys, sol.result, stats

    y0 = jax.ShapeDtypeStruct((n,), jnp.float64)
    ts = jax.ShapeDtypeStruct((n_eval,), jnp.float64)
    scalar = jax.ShapeDtypeStruct((), jnp.float64)
    start = time.perf_counter()
    executable = jax.jit(run).lower(y0, ts, scalar, scalar, scalar, scalar).compile()
    return _Program(executable, time.perf_counter() - start, jac_cost)


# -- the adapter ---------------------------------------------------------------------


def _suggestion(result, diffrax):
    R = diffrax.RESULTS
    if result == R.max_steps_reached:
        return "too many steps", "raise max_steps, or use an implicit method (diffrax-kvaerno5)"
    if result == R.dt_min_reached:
        return ("the step size underflowed (Newton iterations kept failing or the state "
                "became NaN)", "use a smooth limiter (vanalbada), loosen rtol/atol, or try cvode")
    return R[result], "loosen rtol/atol or use a smooth limiter (vanalbada)"


class DiffraxAdapter(Integrator):
    """diffrax solvers: ``diffrax-kvaerno5``, ``diffrax-kencarp4``, ``diffrax-tsit5``.

    Options
    -------
    rtol, atol : float
        Tolerances of the PID step-size controller and of the Newton
        iterations (default 1e-6, 1e-9).  Traced: changing them does not
        recompile.
    max_steps : int
        Steps allowed over the whole run (default 1 000 000).
    linear_solver : {"auto", "dense"}
        Newton linear solver of the implicit methods.  ``auto``: the
        block-tridiagonal (Kvaerno5) or per-size tridiagonal (KenCarp4, and
        Kvaerno5 without segregation) solve from coloured JVPs; ``dense``: the
        same coloured matrix in a dense LU (Kvaerno5 only; a cross-check,
        slower, refused above ``DENSE_MAX`` unknowns).
    count_evals : bool
        Count RHS evaluations and linear solves exactly with host callbacks
        (default False: each callback costs ~0.1 ms, 10x the run time of
        paper-fig2); see the module docstring.
    """

    names = _METHODS
    defaults = {"rtol": 1e-6, "atol": 1e-9, "max_steps": 1_000_000, "linear_solver": "auto",
                "count_evals": False}

    def __init__(self, model, method, **options):
        super().__init__(model, method, **options)
        o = self.options
        for name in ("rtol", "atol"):
            v = o[name]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v < 1:
                raise ValueError(f"option {name!r} must be a number in (0, 1), got {v!r}")
        ms = o["max_steps"]
        if isinstance(ms, bool) or not isinstance(ms, (int, np.integer)) or ms < 1:
            raise ValueError(f"option 'max_steps' must be a positive integer, got {ms!r}")
        if o["linear_solver"] not in _LINEAR_SOLVERS:
            raise ValueError(f"option 'linear_solver' must be one of {', '.join(_LINEAR_SOLVERS)}, "
                             f"got {o['linear_solver']!r}")
        if o["linear_solver"] == "dense" and model.n_unknowns > DENSE_MAX:
            raise ValueError(f"option 'linear_solver': 'dense' forms an N x N Jacobian and is refused "
                             f"above {DENSE_MAX} unknowns (this model has {model.n_unknowns}); "
                             "use 'auto'")
        if not isinstance(o["count_evals"], bool):
            raise ValueError(f"option 'count_evals' must be True or False, got {o['count_evals']!r}")

    def integrate(self, phi0, t_eval, t_end, *, steady_tol=None, progress=None):
        jax, jnp = jax_modules()
        import diffrax

        model, o, stats = self.model, self.options, empty_stats()
        start = time.perf_counter()
        y0 = np.asarray(phi0, dtype=float).reshape(-1)
        t_eval = np.asarray(t_eval, dtype=float).reshape(-1)
        shape = (model.nz, model.ns)
        if not np.all(np.isfinite(y0)):
            raise SolverError(self.method, 0.0, stats, "the initial state is not finite",
                              "check the scene's initial mixture")
        if steady_tol is not None:
            from .._operators import tendency

            crit0 = float(steady_criterion(model, tendency(model, y0.reshape(shape), np)))
            if crit0 <= steady_tol:  # steady already: the down-crossing event would never fire
                keep = t_eval[t_eval <= 0.0]
                stats["rhs_evals"] = 1
                stats["wall_time"] = time.perf_counter() - start
                return RawSolution(t=np.append(keep, 0.0), y=np.tile(y0, (keep.size + 1, 1)),
                                   stats=stats, t_steady=0.0)
        count = o["count_evals"]
        prog = _program(model, self.method, t_eval.size, steady_tol is not None, progress is not None,
                        int(o["max_steps"]), o["linear_solver"], count)
        if not prog.compiled_once:
            stats["compile_time"] = prog.compile_seconds
            prog.compiled_once = True
        with _lock:
            _counts["rhs"] = _counts["solve"] = 0
        _progress_slot[:] = [progress, float(t_end)]
        try:
            ts, ys, result, st = prog.executable(
                jnp.asarray(y0), jnp.asarray(t_eval), jnp.float64(t_end), jnp.float64(o["rtol"]),
                jnp.float64(o["atol"]), jnp.float64(steady_tol if steady_tol is not None else 0.0))
            ts, ys = np.asarray(ts), np.asarray(ys)
            jax.effects_barrier()
        finally:
            _progress_slot[:] = [None, 1.0]
        attempted = int(st["num_steps"])
        stats["steps"] = int(st["num_accepted_steps"])
        stats["rejected_steps"] = int(st["num_rejected_steps"])
        implicit = self.method != "diffrax-tsit5"
        stats["jac_evals"] = attempted if implicit else 0
        if count:
            with _lock:
                stats["rhs_evals"] = _counts["rhs"] + stats["jac_evals"] * prog.jac_cost
                stats["linear_solves"] = _counts["solve"]
        elif implicit:
            stats["rhs_evals"] = None
            stats["linear_solves"] = None
        elif steady_tol is None:
            stats["rhs_evals"] = 6 * attempted + 2
        else:  # the event's bisection is not counted without callbacks
            stats["rhs_evals"] = None
        stats["wall_time"] = time.perf_counter() - start - stats["compile_time"]
        event = bool(result == diffrax.RESULTS.event_occurred)
        ok = bool(result == diffrax.RESULTS.successful) or event
        # Finite entries: the outputs reached, then the final state (SaveAt t1=True).
        k = int(np.sum(np.isfinite(ts)))
        t_reached = float(ts[k - 1]) if k else 0.0
        if not ok:
            reason, suggestion = _suggestion(result, diffrax)
            raise SolverError(self.method, t_reached, stats, reason, suggestion)
        out_t, out_y = ts[: k - 1], ys[: k - 1]
        t_steady = None
        if event:
            t_steady = t_reached
            out_t, out_y = np.append(out_t, t_steady), np.vstack([out_y, ys[k - 1:k]])
        if not np.all(np.isfinite(out_y)):
            raise SolverError(self.method, t_reached, stats, "the state became NaN or infinite",
                              "use a smooth limiter (vanalbada) or loosen rtol/atol")
        if progress is not None:
            progress(t_reached)
        return RawSolution(t=out_t, y=out_y, stats=stats, t_steady=t_steady)
