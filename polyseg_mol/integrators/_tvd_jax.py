"""The explicit TVD schemes with their time loop compiled by JAX.

``tvd-jax``, ``tvd-ssprk2-jax`` and ``tvd-ssprk3-jax`` are the schemes of
:mod:`._tvd` step for step: the same step rule, landing on outputs, and
steady-state crossing.  The difference is where the steps run: from one
output time to the next (or a step budget) they are a ``jax.lax.while_loop``
inside one jitted float64 program, a single call into XLA with no Python per
step.  The integration loop of :mod:`._loop` calls that program once per
output interval, at most every ``CHECK_EVERY`` steps (the predicted cost is
checked between calls, as in :mod:`._tvd`), and every ``PROGRESS_EVERY``
steps when progress is reported.

One program per model skeleton, scheme and steady stop on/off, compiled
ahead of time and shared by the models of the skeleton; the model's
parameters, the state, times, ``cfl``, the budget and ``steady_tol`` are
traced arguments, so changing them does not recompile.
``rhs_evals`` is ``stages * steps + 1``, as in the numpy loop.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from ..model._diagnostics import steady_criterion
from ..model._jax import device_parameters, jax_modules, parameter_shapes
from ._options import max_steps
from ._tvd import CFL, ExplicitTVD, Tvd, TvdSsprk2, TvdSsprk3

PROGRESS_EVERY = 200  # steps between progress reports
CHECK_EVERY = 20_000  # steps between checks of the predicted cost


def stage_functions(model, stages, has_steady):
    """``(L, step, landing)`` of ``stages`` traced on ``model``'s skeleton, both of the parameters ``p`` first.

    ``L(p, u)`` is ``(dphi, rate, criterion)`` (the criterion NaN without ``has_steady``);
    ``step(p, phi, dphi, dt)`` the Shu-Osher step from ``phi`` whose tendency ``dphi`` is known;
    ``landing(t, rate, cfl, t_stop)`` the step's size, the time it reaches and whether it lands on ``t_stop``.
    """
    _, jnp = jax_modules()

    def L(p, u):
        m = model.bind(p, jnp)
        dphi, rate = m.tendency_and_rate(u, jnp)
        crit = steady_criterion(m, dphi, jnp) if has_steady else jnp.float64(jnp.nan)
        return dphi, jnp.asarray(rate, dtype=jnp.float64), crit

    def step(p, phi, dphi, dt):
        u = phi + dt * dphi
        for a, b, _ in stages[1:]:
            du, _, _ = L(p, u)
            u = a * phi + b * (u + dt * du)
        return u

    def landing(t, rate, cfl, t_stop):
        """``(dt, t_new, land)``: the step ``cfl / rate``, shortened to land on ``t_stop``."""
        dt = jnp.where(rate == 0, jnp.inf, cfl / jnp.where(rate == 0, 1.0, rate))
        land = (t + dt >= t_stop) | ~jnp.isfinite(dt)
        dt = jnp.where(land, t_stop - t, dt)
        return dt, jnp.where(land, t_stop, t + dt), land

    return L, step, landing


def _build(model, stages, has_steady):
    """The AOT-compiled evaluation and advance of ``stages`` for ``model``'s skeleton;
    both take the model's parameters as first argument."""
    jax, jnp = jax_modules()
    L, step, landing = stage_functions(model, stages, has_steady)

    def advance(p, phi, dphi, rate, crit, t, t_stop, cfl, budget, tol):
        """Step from ``phi`` (its tendency, rate and criterion known) until ``t_stop``, the
        budget, the steady state or a non-finite state."""
        def going(c):
            return (c["t"] < t_stop) & (c["steps"] < budget) & ~(c["crit"] <= tol) & ~c["bad"]

        def body(c):
            dt, t_new, _ = landing(c["t"], c["rate"], cfl, t_stop)
            phi = step(p, c["phi"], c["dphi"], dt)
            dphi, rate, crit = L(p, phi)
            return dict(t=t_new, phi=phi, dphi=dphi, rate=rate, crit=crit, prev_t=c["t"],
                        prev_crit=c["crit"], prev_phi=c["phi"], steps=c["steps"] + 1,
                        bad=~jnp.all(jnp.isfinite(phi)))

        init = dict(t=t, phi=phi, dphi=dphi, rate=rate, crit=crit, prev_t=t, prev_crit=crit,
                    prev_phi=phi, steps=jnp.int64(0), bad=jnp.bool_(False))
        return jax.lax.while_loop(going, body, init)

    f64 = jax.ShapeDtypeStruct((), jnp.float64)
    state = jax.ShapeDtypeStruct((model.nz, model.ns), jnp.float64)
    params = parameter_shapes(model)
    return (jax.jit(L).lower(params, state).compile(),
            jax.jit(advance).lower(params, state, state, f64, f64, f64, f64, f64,
                                   jax.ShapeDtypeStruct((), jnp.int64), f64).compile())


class CompiledTVD(ExplicitTVD):
    """The TVD schemes with the steps between outputs compiled by JAX.

    Options as for the numpy schemes, with ``max_steps`` 1 000 000 by default
    (a compiled step costs no Python, so a run can afford more of them).
    """

    options = (CFL, max_steps(1_000_000))
    backend = "jax"
    takes_forcing = False
    compiled = True

    def start(self, y0, t_eval, t_end, steady_tol, run):
        jax, jnp = run.jax()
        self.steady = steady_tol is not None
        self.tol = -math.inf if steady_tol is None else float(steady_tol)
        key = ("tvd-jax", self.stages, self.steady)
        evaluate, advance = run.program(key, lambda: _build(self.model, self.stages, self.steady))
        p = device_parameters(self.model)
        self._evaluate, self._advance = functools.partial(evaluate, p), functools.partial(advance, p)
        self.phi = self.prev_phi = y0.reshape(self.shape).copy()
        self.y = self.phi.reshape(-1)
        dphi, rate, crit = self._evaluate(jnp.asarray(self.phi))
        run.stats["rhs_evals"] += 1
        self._carry = (jnp.asarray(self.phi), dphi, rate, crit)
        self.crit = self.crit_old = float(crit)
        self.rate = float(rate)
        self.check_cost()

    def advance(self, t_next, budget):
        jax, _ = jax_modules()
        budget = min(budget, PROGRESS_EVERY if self.run.progress is not None else CHECK_EVERY)
        phi, dphi, rate, crit = self._carry
        c = self._advance(phi, dphi, rate, crit, self.t, float(t_next), self.settings["cfl"],
                          int(budget), self.tol)
        self._carry = (c["phi"], c["dphi"], c["rate"], c["crit"])
        host = jax.device_get({k: c[k] for k in ("t", "phi", "prev_t", "prev_phi", "crit", "prev_crit",
                                                 "steps", "rate")})
        steps = int(host["steps"])
        self.run.stats["rhs_evals"] += len(self.stages) * steps
        if steps:
            self.t_old, self.t = float(host["prev_t"]), float(host["t"])
            self.prev_phi, self.phi = np.asarray(host["prev_phi"]), np.asarray(host["phi"])
            self.y = self.phi.reshape(-1)
            self.crit_old, self.crit = float(host["prev_crit"]), float(host["crit"])
            self.rate = float(host["rate"])
            self.check_cost(steps)
        return steps


class TvdJax(CompiledTVD):
    """``tvd-jax``: :class:`~._tvd.Tvd` with its time loop compiled."""

    name = "tvd-jax"
    description = f"{Tvd.description}; time loop compiled by JAX"
    stages = Tvd.stages


class TvdSsprk2Jax(CompiledTVD):
    """``tvd-ssprk2-jax``: :class:`~._tvd.TvdSsprk2` with its time loop compiled."""

    name = "tvd-ssprk2-jax"
    description = f"{TvdSsprk2.description}; time loop compiled by JAX"
    stages = TvdSsprk2.stages


class TvdSsprk3Jax(CompiledTVD):
    """``tvd-ssprk3-jax``: :class:`~._tvd.TvdSsprk3` with its time loop compiled."""

    name = "tvd-ssprk3-jax"
    description = f"{TvdSsprk3.description}; time loop compiled by JAX"
    stages = TvdSsprk3.stages
