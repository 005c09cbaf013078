"""Forward sensitivity equations integrated with the state by CVODE (BDF).

For parameters ``p_1 .. p_P`` the state ``y`` (``N = nz * ns`` unknowns) and
its tangents ``S_k = dy/dp_k`` obey

    dy/dt = f(p, y),        dS_k/dt = f_y(p, y) S_k + f_p(p, y) dp_k,

with ``y(0) = y0`` and ``S_k(0) = dy0_k``.  The whole augmented right-hand
side is one jitted JAX program of ``(p, dp, Y)``: JAX's forward mode over
both ``p`` and ``y`` of the model's one flat right-hand side, vectorised over
the ``P`` tangents, so that the products are exact (no difference quotients
of the sensitivities).  It takes the parameters as arguments and is held by
the model's :attr:`~polyseg_mol.model._model.Model.shape_programs` under a
key that includes ``P``: one compilation per skeleton and number of
parameters.

The augmented state is interleaved per unknown, ``[y_i, S_1i, .., S_Pi]``
for each ``i``, so that its Jacobian stays banded: with ``b`` the state
Jacobian's half-bandwidth, row ``(i, k)`` reads ``(l, 0)`` and ``(l, k)``
for ``|i - l| <= b`` only, which gives a lower bandwidth ``b (P + 1) + P``
and an upper one ``b (P + 1)``.  CVODE's Newton iteration uses SUNDIALS'
banded difference-quotient Jacobian of the augmented system (the
"simultaneous corrector"), and its error test covers the sensitivities with
the same ``rtol``/``atol`` as the state, so they converge to the derivatives
of the continuous-in-time solution as the tolerances fall.

The solver is stepped one internal step at a time toward the scene's
``t_end`` without a stop time, and each output is interpolated inside the
step that passes it: the internal steps do not depend on the output times,
so runs asking for different times sample one and the same interpolant
(what :mod:`._crossing` relies on).
"""

from __future__ import annotations

import time
from collections import deque

import numpy as np

from ..errors import SolverError
from ..integrators._failures import BACKEND_ERRORS, NONFINITE, backend_failure
from ..integrators.sundials._common import SUGGESTIONS
from ..linalg._jacobian import half_bandwidth
from ..model._jax import jax_modules
from ._sensitivity import Trajectory

METHOD = "cvode"
PROGRAM = "forward-sensitivity"
MAX_STEPS = 1_000_000


def bandwidths(model, n_params: int) -> tuple[int, int]:
    """``(lband, uband)`` of the interleaved augmented Jacobian of ``model`` with ``n_params`` tangents."""
    b = half_bandwidth(model)
    return b * (n_params + 1) + n_params, b * (n_params + 1)


def _build(model, n_params: int):
    jax, jnp = jax_modules()
    width = n_params + 1

    def f(p, y):
        return model.bind(p, jnp).flat_rhs(jnp)(y)

    def augmented(p, dps, Y):
        Y = jnp.reshape(Y, (-1, width))
        y, S = Y[:, 0], Y[:, 1:].T
        ydot, dS = jax.vmap(lambda dp, s: jax.jvp(f, (p, y), (dp, s)))(dps, S)
        return jnp.concatenate([ydot[0][:, None], dS.T], axis=1).reshape(-1)

    return jax.jit(augmented)


def program(problem):
    """The jitted augmented right-hand side ``F(p, dp, Y)`` of ``problem`` (``dp`` stacked, leading axis P).

    Returns
    -------
    fn : callable
        The program of the model's skeleton and ``P``.
    args : tuple
        ``(p, dp)`` of ``problem`` as JAX arrays.
    """
    jax, jnp = jax_modules()
    n_params = len(problem.params)
    fn = problem.model.shape_programs.get((PROGRAM, n_params), lambda: _build(problem.model, n_params))
    p = jax.tree.map(jnp.asarray, problem.p)
    dps = jax.tree.map(lambda *leaves: jnp.stack([jnp.asarray(a) for a in leaves]), *problem.dp)
    return fn, (p, dps)


def interleave(y, s) -> np.ndarray:
    """The augmented state ``[y_i, S_1i, .., S_Pi]`` per unknown ``i`` from ``y`` (N,) and ``s`` (P, N)."""
    return np.column_stack([np.asarray(y), np.asarray(s).T]).reshape(-1)


def split(Y, n_params: int) -> tuple[np.ndarray, np.ndarray]:
    """``(y, s)`` of augmented states ``Y`` (..., N (P + 1)): ``y`` (..., N) and ``s`` (P, ..., N)."""
    Y = np.asarray(Y).reshape(*np.shape(Y)[:-1], -1, n_params + 1)
    return Y[..., 0], np.moveaxis(Y[..., 1:], -1, 0)


def _failure(stats, t, reason, suggestion, step=None, cause=None) -> SolverError:
    return SolverError(METHOD, float(t), stats, reason, suggestion, cause=cause, step=step)


def integrate(problem, scheme: str, t_eval, settings: dict) -> Trajectory:
    """The state and its ``P`` tangents at ``t_eval``, by CVODE on the forward sensitivity equations.

    Parameters
    ----------
    problem : Problem
        The scene, its named parameters and their tangents (:func:`._parameters.problem_of`).
    scheme : {"cvode"}
    t_eval : array_like
        Increasing output times in ``[0, t_end]``.
    settings : dict
        ``rtol`` and ``atol``, applied to the state and the sensitivities alike; optionally
        ``max_steps`` (internal steps over the run, default 1 000 000).

    Returns
    -------
    Trajectory
        Its stats: ``steps``, ``rhs_evals`` (of the augmented right-hand side, the Jacobian's
        difference quotients included), ``jac_evals``, ``wall_time`` (without ``compile_time``),
        ``compile_time`` (importing JAX and compiling the program, the first time).

    Raises
    ------
    SolverError
        If CVODE fails, a callback raises, the state becomes non-finite or the steps run out.
    """
    if scheme != METHOD:
        raise ValueError(f"scheme: the forward sensitivity engine runs {METHOD!r}; got {scheme!r}")
    import sksundae as sun

    start = time.perf_counter()
    t_eval = np.asarray(t_eval, dtype=float)
    n_params = len(problem.params)
    stats = {"steps": 0, "rhs_evals": 0, "jac_evals": 0, "wall_time": 0.0, "compile_time": 0.0}
    Y0 = interleave(problem.y0, problem.dy0)
    compile_start = time.perf_counter()
    fn, args = program(problem)
    stats["compile_time"] = _first_call(problem, fn, args, Y0, compile_start)

    def rhsfn(t, Y, Yp):
        stats["rhs_evals"] += 1
        Yp[:] = np.asarray(fn(*args, Y))

    lband, uband = bandwidths(problem.model, n_params)
    max_steps = int(settings.get("max_steps", MAX_STEPS))
    t_end = max(float(problem.scene.t_end), float(t_eval[-1]))
    where = "scikit-sundae's CVODE"
    out: list[np.ndarray] = []
    t, step = 0.0, None

    def finish():
        stats["wall_time"] = time.perf_counter() - start - stats["compile_time"]

    try:
        solver = sun.cvode.CVODE(rhsfn, method="BDF", rtol=float(settings["rtol"]), atol=float(settings["atol"]),
                                 linsolver="band", lband=lband, uband=uband)
        solver.init_step(0.0, Y0)
        targets = deque(float(ti) for ti in t_eval)
        while targets and targets[0] <= 0.0:
            targets.popleft()
            out.append(Y0)
        while targets:
            if stats["steps"] >= max_steps:
                finish()
                raise _failure(stats, t, "too many steps", "raise max_steps, or loosen rtol/atol", step)
            res = solver.step(t_end, "onestep")
            stats["jac_evals"] = int(res.njev)
            if not res.success:
                finish()
                raise _failure(stats, t, f"CVODE: {res.message}", SUGGESTIONS.get(res.status, "loosen rtol/atol"),
                               step)
            stats["steps"] += 1
            t_new = float(res.t)
            step, t = t_new - t, t_new
            if not np.all(np.isfinite(res.y)):
                finish()
                raise _failure(stats, t, NONFINITE["reason"], NONFINITE["suggestion"], step)
            while targets and targets[0] <= t:
                ti = targets.popleft()
                out.append(np.array(res.y) if ti == t else np.array(solver.step(ti).y))
    except SolverError:
        raise
    except BACKEND_ERRORS as exc:  # a failing SUNDIALS call, or an exception of the right-hand side
        finish()
        failure = backend_failure(where, exc)
        raise _failure(stats, t, failure.reason, failure.suggestion, step) from exc
    finish()
    y, s = split(np.asarray(out).reshape(len(out), -1), n_params)
    return Trajectory(t=t_eval, y=y, s=s, stats=stats)


def _first_call(problem, fn, args, Y0, since) -> float:
    """Seconds since ``since`` (importing JAX, building and compiling ``fn``) where this is the first call
    of ``fn`` for the model's skeleton and ``P``; else 0 (that time is then the run's)."""
    if not problem.model.shape_programs.first_use((PROGRAM, len(problem.params), "called")):
        return 0.0
    jax, _ = jax_modules()
    jax.block_until_ready(fn(*args, Y0))
    return time.perf_counter() - since

