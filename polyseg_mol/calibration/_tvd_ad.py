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
from ._sensitivity import Trajectory

STAGES = {"tvd": EULER, "tvd-ssprk2": SSPRK2, "tvd-ssprk3": SSPRK3}
#: steps a differentiated run may take: the compiled schemes' default budget
MAX_STEPS = TvdSsprk3Jax.defaults()["max_steps"]
FAILURES = {
    NONFINITE: ("the state became NaN or infinite", "lower cfl, use a smooth limiter (vanalbada), or check the scene"),
    TOO_MANY_STEPS: ("too many steps", "use a coarser grid, a shorter t_end, or the cvode method"),
    EXPLICIT_COST: ("the stable step predicts more than max_steps steps to reach t_end",
                    "use the cvode method (forward sensitivity equations), a coarser grid or a shorter t_end"),
}


def _program(problem, scheme, nt):
    """The compiled ``(p, y0, dp, dy0, t_eval, t_end, cfl, max_steps, sep) -> (run, tangents of phi)``."""
    jax, jnp = jax_modules()
    model, P = problem.model, len(problem.params)
    run = whole_run(model, STAGES[scheme], False)

    def differentiated(p, y0, dp, dy0, t_eval, t_end, cfl, max_steps, separated):
        def phi(p, y0):
            out = run(p, y0, t_eval, t_end, cfl, max_steps, -jnp.inf, separated)
            return out["phi"], out

        def along(dp_k, dy0_k):
            return jax.jvp(phi, (p, y0), (dp_k, dy0_k), has_aux=True)

        _, dphi, out = jax.vmap(along, out_axes=(None, 0, None))(dp, dy0)
        return out, dphi

    def build():
        f64, i64 = jax.ShapeDtypeStruct((), jnp.float64), jax.ShapeDtypeStruct((), jnp.int64)
        shapes = jax.tree.map(lambda a: jax.ShapeDtypeStruct(np.shape(a), jnp.float64), problem.p)
        tangents = jax.tree.map(lambda a: jax.ShapeDtypeStruct((P, *np.shape(a)), jnp.float64), problem.p)
        state = jax.ShapeDtypeStruct((model.nz * model.ns,), jnp.float64)
        return jax.jit(differentiated).lower(shapes, state, tangents, jax.ShapeDtypeStruct((P, state.shape[0]),
                                                                                          jnp.float64),
                                             jax.ShapeDtypeStruct((nt,), jnp.float64), f64, f64, i64,
                                             f64).compile()

    return model.shape_programs, ("tvd-ad", STAGES[scheme], P, nt), build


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
    start = time.perf_counter()
    cfl = CFL.validate(settings["cfl"], scheme)  # the schemes' own bound: TVD up to cfl = 1
    imported = jax_modules.cache_info().currsize > 0
    jax, jnp = jax_modules()
    compile_time = 0.0 if imported else time.perf_counter() - start  # importing JAX: a one-off cost
    t_eval = np.asarray(t_eval, dtype=float)
    cache, key, build = _program(problem, scheme, t_eval.size)
    compile_start = time.perf_counter()
    compiled = key in cache
    program = cache.get(key, build)
    compile_time += 0.0 if compiled else time.perf_counter() - compile_start
    # the step budget's prediction from the scene's own model: problem.model may carry a placeholder D
    separated = Model.from_scene(problem.scene).separated_rate()
    dp = jax.tree.map(lambda *leaves: np.stack(leaves), *problem.dp)
    out, dphi = program(problem.p, problem.y0, dp, problem.dy0, t_eval, float(t_eval[-1]),
                        cfl, MAX_STEPS, separated)
    out, dphi = jax.device_get((out, dphi))
    steps, status = int(out["steps"]), int(out["status"])
    stats = {"steps": steps, "rhs_evals": len(STAGES[scheme]) * steps + 1,
             "wall_time": time.perf_counter() - start - compile_time, "compile_time": compile_time}
    if status != OK:
        reason, advice = FAILURES[status]
        if status == TOO_MANY_STEPS or status == EXPLICIT_COST:
            reason = f"{reason} (max_steps = {MAX_STEPS})"
        raise SolverError(scheme, float(out["t"]), stats, reason, advice)
    nt, n = t_eval.size, problem.y0.size
    return Trajectory(t=t_eval, y=np.asarray(out["phi"]).reshape(nt, n),
                      s=np.asarray(dphi).reshape(len(problem.params), nt, n), stats=stats)
