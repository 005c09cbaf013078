"""The segregation time and its derivatives, by the implicit-function theorem at the crossing.

The segregation time ``t*`` is the first time at which the paper's criterion

    g(p, y) = int int |f(p, y)| dz ds        (f the right-hand side, ``dphi/dt``)

falls to ``tol``.  Along a run, ``G(t, p) = g(p, y(t; p)) - tol`` vanishes at
``t*(p)``, so

    dt*/dp_k = -(g_y S_k(t*) + g_p dp_k) / (g_y f(y(t*))),

with ``g_y v = sum sign(f) (f_y v) w dz`` (and ``g_p`` the same with
``f_p``, plus ``|f|`` times the tangent of the class weights ``w``).  Both
products are JAX forward-mode derivatives of ``g``, one program per skeleton
and number of parameters.

``t*`` is first located by a plain run of the engine's scheme stopping at
the steady state (:func:`polyseg_mol._run.run`, which locates the crossing
on the solver's dense output), then refined by Newton's method on
``g(y(t)) = tol`` along the engine's own trajectory: each iterate is one run
of the engine, sampled at a few times around the estimate (:data:`SAMPLES`
on each side, :data:`SAMPLE_RTOL` apart relative to ``max(t, 1)``), which
also gives the sensitivities there.  Once the Newton correction from the
nearest sample is within the samples' spacing, the state and sensitivities
are carried to the crossing by one Taylor step (their time derivatives are
the augmented right-hand side), whose error is of order ``dt**2``.  CVODE's
internal steps do not depend on the output times, so every sample of a run
lies on one interpolant.
"""

from __future__ import annotations

import math
import time

import numpy as np

from .._run import run
from ..errors import SolverError
from ..model._jax import jax_modules
from ._forward import augmented_rhs, integrate, interleave, split

#: each run samples the trajectory at ``t + k SAMPLE_RTOL max(t, 1)``, ``|k| <= SAMPLES``
SAMPLE_RTOL, SAMPLES = 1e-6, 4
MAX_NEWTON = 6
PROGRAM = "segregation-time-derivatives"
SUM_KEYS = ("steps", "rhs_evals", "jac_evals", "compile_time")


def _build(model, n_params: int):
    jax, jnp = jax_modules()
    from ..model._diagnostics import steady_criterion

    shape = (model.nz, model.ns)

    def rhs(p, y):
        return model.bind(p, jnp).flat_rhs(jnp)(y)

    def criterion(p, y):
        bound = model.bind(p, jnp)
        return steady_criterion(bound, jnp.reshape(bound.flat_rhs(jnp)(y), shape), jnp)

    def derivatives(p, dps, y, S):
        """``(g, dg/dt, dg/dp_k)``: the criterion, its rate along the run, and its total derivatives."""
        g, dg = jax.vmap(lambda dp, s: jax.jvp(criterion, (p, y), (dp, s)))(dps, S)
        _, g_t = jax.jvp(lambda u: criterion(p, u), (y,), (rhs(p, y),))
        return g[0], g_t, dg

    return jax.jit(derivatives)


def _derivatives(problem):
    jax, jnp = jax_modules()
    n_params = len(problem.params)
    fn = problem.model.shape_programs.get((PROGRAM, n_params), lambda: _build(problem.model, n_params))
    p = jax.tree.map(jnp.asarray, problem.p)
    dps = jax.tree.map(lambda *leaves: jnp.stack([jnp.asarray(a) for a in leaves]), *problem.dp)

    def at(y, s):
        g, g_t, dg = fn(p, dps, jnp.asarray(y), jnp.asarray(s))
        return float(g), float(g_t), np.asarray(dg)

    return at


def _locate(problem, scheme, tol, settings) -> tuple[float, dict]:
    """The crossing of a plain run of ``scheme`` stopping at the steady state, and that run's stats."""
    if "rtol" in settings:
        result = run(problem.scene, scheme, [0.0], settings["rtol"], settings["atol"], tol, None, {})
    else:
        result = run(problem.scene, scheme, [0.0], None, None, tol, None, {"cfl": settings["cfl"]})
    if result.t_steady is None:
        closest = result.closest_steady
        seen = (f"; its smallest value was {closest[0]:.4g} at t = {closest[1]:.6g}" if closest else "")
        raise SolverError(scheme, float(problem.scene.t_end), result.stats,
                          f"the steady criterion never fell to tol = {tol:g} by t_end = {problem.scene.t_end:g}"
                          f"{seen}, so the segregation time and its derivatives do not exist",
                          "raise the scene's t_end, or raise tol")
    return float(result.t_steady), result.stats


def crossing(problem, scheme: str, tol: float, settings: dict):
    """The segregation time ``t*`` of ``problem`` and ``dt*/dp`` for its parameters.

    Parameters
    ----------
    problem : Problem
    scheme : str
        ``"cvode"``, also the plain method that locates ``t*``.
    tol : float
        The criterion's threshold.
    settings : dict
        The engine's settings.

    Returns
    -------
    t_star : float
    dt_star : ndarray, shape (P,)
    stats : dict
        The engine's counts summed over its runs (``steps``, ``rhs_evals``, ``jac_evals``,
        ``compile_time``), ``runs`` (engine runs), ``locate_steps`` (steps of the plain run),
        ``wall_time`` (of the whole, without ``compile_time``).

    Raises
    ------
    SolverError
        If a run fails, or the criterion never falls to ``tol`` by ``t_end``.
    """
    start = time.perf_counter()
    t, located = _locate(problem, scheme, tol, settings)
    stats = {key: 0 for key in SUM_KEYS} | {"runs": 0, "locate_steps": int(located["steps"] or 0)}
    stats["compile_time"] = float(located.get("compile_time") or 0.0)
    t_end = float(problem.scene.t_end)
    n_params = len(problem.params)
    at = _derivatives(problem)
    aug = augmented_rhs(problem, stats)
    first = problem.model.shape_programs.first_use((PROGRAM, n_params, "called"))
    for _ in range(MAX_NEWTON):
        spacing = SAMPLE_RTOL * max(t, 1.0)
        times = np.unique(np.clip(t + spacing * np.arange(-SAMPLES, SAMPLES + 1), 0.0, t_end))
        trajectory = integrate(problem, scheme, times, settings)
        stats["runs"] += 1
        for key in SUM_KEYS:
            stats[key] += trajectory.stats.get(key) or 0
        if first:
            compile_start = time.perf_counter()
            at(trajectory.y[0], trajectory.s[:, 0])
            stats["compile_time"] += time.perf_counter() - compile_start
            first = False
        newton = []  # per sample: (|correction|, correction, criterion's rate, index)
        for j in range(times.size):
            g, g_t, _ = at(trajectory.y[j], trajectory.s[:, j])
            if g_t < 0 and math.isfinite(g):
                dt = -(g - tol) / g_t
                newton.append((abs(dt), dt, g_t, j))
        if not newton:
            raise SolverError(scheme, t, stats, f"the steady criterion is not falling near t = {t:.6g}, so the "
                              "crossing has no derivative", "change tol, so that the criterion crosses it while "
                              "falling")
        _, dt, g_t, j = min(newton)
        if abs(dt) <= spacing:  # within the samples: one Taylor step from the nearest
            y, s = trajectory.y[j], trajectory.s[:, j]
            dy, ds = split(aug(interleave(y, s)), n_params)
            y, s, t = y + dt * dy, s + dt * ds, float(times[j] + dt)
            break
        t = min(max(float(times[j] + dt), 0.0), t_end)
    else:
        raise SolverError(scheme, t, stats, f"Newton's method on the steady criterion did not settle in "
                          f"{MAX_NEWTON} runs (last correction {dt:.3g})", "loosen tol, or tighten rtol/atol")
    _, g_t, dg = at(y, s)
    stats["wall_time"] = time.perf_counter() - start - stats["compile_time"]
    return t, -dg / g_t, stats
