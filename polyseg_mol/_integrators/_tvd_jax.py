"""The explicit TVD schemes with the whole time loop compiled by JAX.

``tvd-jax``, ``tvd-ssprk2-jax`` and ``tvd-ssprk3-jax`` are the schemes of
:mod:`._tvd` (forward Euler, SSPRK(2,2), SSPRK(3,3) in Shu-Osher form) step
for step: the same step

    dt = cfl / (max|v| / dz + 2 D / dz^2)

recomputed every step from the current state, shortened to land exactly on
every output time, and the same steady-state stop (the paper's criterion
``int int |dphi/dt| dz ds <= steady_tol``; the crossing time and the state
there linear within the last step, later outputs dropped).  The difference is where the loop runs: here the steps
are a ``jax.lax.while_loop`` inside one jitted float64 program, and the
outputs are written into a preallocated ``(n_out, N)`` array inside the loop,
so a run is a single call into XLA with no Python per step.

Compilation
-----------
One program per (``_jax.model_key``, scheme, number of outputs, steady stop
on/off, progress on/off), compiled ahead of time
(``jit(...).lower(...).compile()``) and cached; ``compile_time`` is the time
of that compilation (0 when cached) and is *not* part of ``wall_time``.  The
initial state, the output times, ``t_end``, ``cfl``, ``max_steps`` and
``steady_tol`` are traced arguments: changing them does not recompile.

Statistics
----------
``steps`` (all accepted; explicit steps are never rejected), ``rhs_evals``
(``stages * steps + 1``: every step evaluates the RHS once per stage, and
the state reached is evaluated once more, as in the numpy loop), no Jacobian
or linear solves.
"""

from __future__ import annotations

import functools
import math
import time

import numpy as np

from .._diagnostics import crossing_time
from .._errors import SolverError
from .._jax import jax_modules, model_key
from ._base import RawSolution, empty_stats
from ._tvd import _SCHEMES, TVD

_JAX_SCHEMES = {f"{name}-jax": stages for name, stages in _SCHEMES.items()}
PROGRESS_EVERY = 200  # steps between progress(t) calls, as in the numpy loop

_MODELS: dict[tuple, object] = {}
_progress_slot: list = [None]  # the progress callback of the run in flight


def _report_progress(t):
    callback = _progress_slot[0]
    if callback is not None:
        callback(float(t))


@functools.lru_cache(maxsize=32)
def _program(key, method, n_out, has_steady, has_progress):
    """The AOT-compiled run of ``method`` for the model of ``key``."""
    jax, jnp = jax_modules()
    from .._operators import tendency_and_speed

    model = _MODELS[key]
    stages = _JAX_SCHEMES[method]
    nz, ns = model.nz, model.ns
    dz = model.grid.dz
    diff_rate = 2.0 * model.D / dz**2
    w = model.sizes.w

    def L(u):
        dphi, speed = tendency_and_speed(model, u, jnp)
        return dphi, jnp.asarray(speed, dtype=jnp.float64)

    def criterion(dphi):
        return (jnp.abs(dphi) @ w).sum(axis=-1) * dz

    def step(phi, dphi, dt):
        u = phi + dt * dphi
        for a, b in stages[1:]:
            du, _ = L(u)
            u = a * phi + b * (u + dt * du)
        return u

    def run(phi0, targets, t_end, cfl, max_steps, tol):
        def record(t, phi, k, out):
            """Write ``phi`` for every pending output time ``<= t``."""
            def pending(c):
                k, _ = c
                return (k < n_out) & (targets[jnp.minimum(k, n_out - 1)] <= t)

            def write(c):
                k, out = c
                return k + 1, out.at[k].set(phi.reshape(-1))

            return jax.lax.while_loop(pending, write, (k, out))

        dphi0, speed0 = L(phi0)
        crit0 = criterion(dphi0) if has_steady else jnp.float64(jnp.inf)
        k0, out0 = record(0.0, phi0, jnp.int64(0), jnp.zeros((n_out, nz * ns)))
        zero = jnp.float64(0.0)
        init = dict(t=zero, phi=phi0, dphi=dphi0, speed=speed0, crit=crit0,
                    prev_t=zero, prev_crit=crit0, prev_phi=phi0, k=k0, out=out0,
                    steps=jnp.int64(0), steady=crit0 <= tol, bad=jnp.bool_(False))

        def going(c):
            return (c["t"] < t_end) & (c["steps"] < max_steps) & ~c["steady"] & ~c["bad"]

        def body(c):
            t, k = c["t"], c["k"]
            rate = c["speed"] / dz + diff_rate
            dt = jnp.where(rate == 0, jnp.inf, cfl / jnp.where(rate == 0, 1.0, rate))
            stop = jnp.where(k < n_out, jnp.minimum(targets[jnp.minimum(k, n_out - 1)], t_end),
                             t_end)
            land = (t + dt >= stop) | ~jnp.isfinite(dt)
            dt = jnp.where(land, stop - t, dt)
            t_new = jnp.where(land, stop, t + dt)
            phi = step(c["phi"], c["dphi"], dt)
            steps = c["steps"] + 1
            bad = ~jnp.all(jnp.isfinite(phi))
            dphi, speed = L(phi)
            k, out = record(t_new, phi, k, c["out"])
            new = dict(t=t_new, phi=phi, dphi=dphi, speed=speed, crit=c["crit"],
                       prev_t=t, prev_crit=c["crit"], prev_phi=c["phi"], k=k, out=out, steps=steps,
                       steady=c["steady"], bad=bad)
            if has_steady:
                crit = criterion(dphi)
                new.update(crit=crit, steady=(crit <= tol) & ~bad)
            if has_progress:
                jax.lax.cond(steps % PROGRESS_EVERY == 0,
                             lambda: jax.debug.callback(_report_progress, t_new),
                             lambda: None)
            return new

        c = jax.lax.while_loop(going, body, init)
        return (c["t"], c["phi"], c["k"], c["out"], c["steps"], c["steady"], c["bad"],
                c["crit"], c["prev_t"], c["prev_crit"], c["prev_phi"])

    f64 = jax.ShapeDtypeStruct((), jnp.float64)
    args = (jax.ShapeDtypeStruct((nz, ns), jnp.float64), jax.ShapeDtypeStruct((n_out,), jnp.float64),
            f64, f64, jax.ShapeDtypeStruct((), jnp.int64), f64)
    return jax.jit(run).lower(*args).compile()


class TVDJax(TVD):
    """Compiled explicit TVD integrators: ``tvd-jax``, ``tvd-ssprk2-jax``, ``tvd-ssprk3-jax``.

    The same schemes, steps and outputs as ``tvd``, ``tvd-ssprk2`` and
    ``tvd-ssprk3``, with the time loop compiled by JAX.

    Options as for :class:`~._tvd.TVD`.
    """

    names = tuple(_JAX_SCHEMES)
    schemes = _JAX_SCHEMES

    def integrate(self, phi0, t_eval, t_end, *, steady_tol=None, progress=None):
        jax, jnp = jax_modules()
        model, stats = self.model, empty_stats()
        key = model_key(model)
        _MODELS.setdefault(key, model)
        t_eval = np.asarray(t_eval, dtype=float).reshape(-1)
        has_steady = steady_tol is not None
        start = time.perf_counter()
        program = _program(key, self.method, t_eval.size, has_steady, progress is not None)
        stats["compile_time"] = time.perf_counter() - start

        start = time.perf_counter()
        _progress_slot[0] = progress
        try:
            res = program(jnp.asarray(np.asarray(phi0, dtype=float).reshape(model.nz, model.ns)),
                          jnp.asarray(t_eval), float(t_end), float(self.options["cfl"]),
                          int(self.options["max_steps"]),
                          float(steady_tol) if has_steady else -math.inf)
            (t, phi, k, out, steps, steady, bad, crit, prev_t, prev_crit,
             prev_phi) = jax.device_get(res)
            if progress is not None:
                jax.effects_barrier()  # every progress callback has run
        finally:
            _progress_slot[0] = None
        stats["steps"] = int(steps)
        stats["rhs_evals"] = len(self.stages) * int(steps) + 1
        stats["wall_time"] = time.perf_counter() - start
        t = float(t)
        if bad:
            raise SolverError(self.method, t, stats, "the state became NaN or infinite",
                              "lower cfl or check the scene's parameters")
        if not steady and t < t_end:
            raise SolverError(self.method, t, stats, "too many steps",
                              "raise max_steps or shorten t_end")
        k = int(k)
        out_t, out_y = list(t_eval[:k]), list(out[:k])
        t_steady = None
        if steady:
            t_steady, state = self._crossing(t, phi, crit, float(prev_t), prev_crit, prev_phi,
                                             int(steps), float(steady_tol))
            while out_t and out_t[-1] > t_steady:  # outputs after the crossing are dropped
                out_t.pop()
                out_y.pop()
            out_t.append(t_steady)
            out_y.append(state.reshape(-1))
        return RawSolution(t=np.asarray(out_t, dtype=float),
                           y=np.asarray(out_y).reshape(len(out_t), model.n_unknowns),
                           stats=stats, t_steady=t_steady)

    @staticmethod
    def _crossing(t, phi, crit, prev_t, prev_crit, prev_phi, steps, tol):
        """Crossing time and state, linear within the last step (as the numpy loop)."""
        if steps == 0:
            return t, np.asarray(phi)
        ts = crossing_time([prev_t, t], [float(prev_crit), float(crit)], tol)
        theta = (ts - prev_t) / (t - prev_t)
        return ts, prev_phi + theta * (phi - prev_phi)
