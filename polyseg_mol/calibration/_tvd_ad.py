"""Derivatives of a TVD run by forward-mode automatic differentiation of its compiled loop.

The engine of the methods ``tvd``, ``tvd-ssprk2`` and ``tvd-ssprk3`` (and
their ``-jax`` names) of :func:`~._sensitivity.sensitivity`.  The whole run
(:func:`polyseg_mol.integrators._tvd_program.whole_run`: the step rule of
``tvd-jax`` and its relatives, landing on outputs) is differentiated with
``jax.jvp`` in the model's parameters and the initial state along each
parameter's tangent (:class:`~._parameters.Problem`), ``jax.vmap``-ed over
the tangents: forward mode, since a fit names few parameters.  The result is
the exact derivative of what the scheme computes, the step sizes'
dependence included (``dt = cfl / rate`` depends on the parameters and the
state), not an approximation of the continuous solution's.  One program per
skeleton, scheme, number of parameters and of output times, compiled once
and kept in the skeleton's :attr:`~polyseg_mol.model._model.Model.shape_programs`.
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import SolverError
from ..integrators._tvd import CFL, EULER, SSPRK2, SSPRK3
from ..integrators._tvd_jax import TvdSsprk3Jax
from ..integrators._tvd_program import EXPLICIT_COST, NONFINITE, OK, TOO_MANY_STEPS, whole_run
from ..model._jax import jax_modules
from ..model._model import Model
from ._trajectory import Trajectory

STAGES = {"tvd": EULER, "tvd-ssprk2": SSPRK2, "tvd-ssprk3": SSPRK3}
#: steps a differentiated run may take: the compiled schemes' default budget
MAX_STEPS = TvdSsprk3Jax.defaults()["max_steps"]
FAILURES = {
    NONFINITE: ("the state became NaN or infinite", "lower cfl, use a smooth limiter (vanalbada), or check the scene"),
    TOO_MANY_STEPS: ("too many steps", "use a coarser grid, a shorter t_end, or the cvode method"),
    EXPLICIT_COST: ("the stable step predicts more than max_steps steps to reach t_end",
                    "use the cvode method (forward sensitivity equations), a coarser grid or a shorter t_end"),
}


def _program(problem, scheme, nt, steady=False):
    """The compiled ``(p, y0, dp, dy0, t_eval, t_end, cfl, max_steps, tol, sep) -> (run, tangents)``:
    the tangents of ``phi`` at the outputs, or with ``steady`` those of the crossing time ``t_steady``."""
    jax, jnp = jax_modules()
    model, P = problem.model, len(problem.params)
    run = whole_run(model, STAGES[scheme], steady)

    def differentiated(p, y0, dp, dy0, t_eval, t_end, cfl, max_steps, tol, separated):
        def quantity(p, y0):
            out = run(p, y0, t_eval, t_end, cfl, max_steps, tol, separated)
            return (out["t_steady"] if steady else out["phi"]), out

        def along(dp_k, dy0_k):
            return jax.jvp(quantity, (p, y0), (dp_k, dy0_k), has_aux=True)

        _, tangent, out = jax.vmap(along, out_axes=(None, 0, None))(dp, dy0)
        return out, tangent

    def build():
        f64, i64 = jax.ShapeDtypeStruct((), jnp.float64), jax.ShapeDtypeStruct((), jnp.int64)
        shapes = jax.tree.map(lambda a: jax.ShapeDtypeStruct(np.shape(a), jnp.float64), problem.p)
        tangents = jax.tree.map(lambda a: jax.ShapeDtypeStruct((P, *np.shape(a)), jnp.float64), problem.p)
        state = jax.ShapeDtypeStruct((model.nz * model.ns,), jnp.float64)
        return jax.jit(differentiated).lower(shapes, state, tangents, jax.ShapeDtypeStruct((P, state.shape[0]),
                                                                                          jnp.float64),
                                             jax.ShapeDtypeStruct((nt,), jnp.float64), f64, f64, i64,
                                             f64, f64).compile()

    return model.shape_programs, ("tvd-ad", STAGES[scheme], P, nt, steady), build


def _differentiate(problem, scheme, t_eval, settings, tol=None):
    """One differentiated run: ``(out, tangents, stats)``; with ``tol`` to the steady crossing."""
    start = time.perf_counter()
    cfl = CFL.validate(settings["cfl"], scheme)  # the schemes' own bound: TVD up to cfl = 1
    imported = jax_modules.cache_info().currsize > 0
    jax, jnp = jax_modules()
    compile_time = 0.0 if imported else time.perf_counter() - start  # importing JAX: a one-off cost
    t_eval = np.asarray(t_eval, dtype=float)
    steady = tol is not None
    cache, key, build = _program(problem, scheme, t_eval.size, steady)
    compile_start = time.perf_counter()
    compiled = key in cache
    program = cache.get(key, build)
    compile_time += 0.0 if compiled else time.perf_counter() - compile_start
    # the step budget's prediction from the scene's own model: problem.model may carry a placeholder D
    separated = Model.from_scene(problem.scene).separated_rate()
    dp = jax.tree.map(lambda *leaves: np.stack(leaves), *problem.dp)
    t_end = float(problem.scene.t_end) if steady else float(t_eval[-1])
    out, tangents = program(problem.p, problem.y0, dp, problem.dy0, t_eval, t_end, cfl, MAX_STEPS,
                            float(tol) if steady else -np.inf, separated)
    out, tangents = jax.device_get((out, tangents))
    steps, status = int(out["steps"]), int(out["status"])
    stats = {"steps": steps, "rhs_evals": len(STAGES[scheme]) * steps + 1,
             "wall_time": time.perf_counter() - start - compile_time, "compile_time": compile_time}
    if status != OK:
        reason, advice = FAILURES[status]
        if status == TOO_MANY_STEPS or status == EXPLICIT_COST:
            reason = f"{reason} (max_steps = {MAX_STEPS})"
        raise SolverError(scheme, float(out["t"]), stats, reason, advice)
    return out, tangents, stats


def integrate(problem, scheme, t_eval, settings) -> Trajectory:
    """The run of ``scheme`` at ``t_eval`` and its derivatives along each parameter of ``problem``.

    Parameters
    ----------
    problem : Problem
    scheme : {"tvd", "tvd-ssprk2", "tvd-ssprk3"}
    t_eval : ndarray
        Output times, increasing, from 0 or later; the run ends at the last.
    settings : dict
        ``{"cfl": float}``, in (0, 1] as for the schemes' runs.

    Returns
    -------
    Trajectory
        ``stats``: ``steps``, ``rhs_evals`` (``stages * steps + 1``), ``wall_time``, ``compile_time``
        (importing JAX the first time, and compiling the program the first time of its key).

    Raises
    ------
    ValueError
        For a ``cfl`` outside (0, 1].
    SolverError
        If the state becomes non-finite, or the run needs more than the compiled schemes' step budget.
    """
    out, dphi, stats = _differentiate(problem, scheme, t_eval, settings)
    nt, n = len(t_eval), problem.y0.size
    return Trajectory(t=np.asarray(t_eval, dtype=float), y=np.asarray(out["phi"]).reshape(nt, n),
                      s=np.asarray(dphi).reshape(len(problem.params), nt, n), stats=stats)


def crossing(problem, scheme, tol, settings):
    """The scheme's segregation time and its exact derivatives: ``(t*, dt*/dp (P,), stats)``.

    The crossing is the scheme's own (the criterion linear between the two steps around it, as the
    integration loop locates it), differentiated with the run: the derivative of what ``segregation_time``
    returns for this scheme, not the implicit-function theorem's on the continuous run.

    Raises
    ------
    SolverError
        If the run fails, or the criterion never falls to ``tol`` by the scene's ``t_end``.
    """
    out, dt, stats = _differentiate(problem, scheme, [0.0], settings, tol=tol)
    if not bool(out["steady"]):
        raise SolverError(scheme, float(out["t"]), stats, f"the steady criterion never fell to {tol:g} by "
                          f"t_end = {problem.scene.t_end:g}", "raise the scene's t_end, or tol")
    return float(out["t_steady"]), np.asarray(dt, dtype=float), stats
