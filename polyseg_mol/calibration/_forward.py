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
for each ``i``, so that its Jacobian keeps the state's locality: row
``(i, k)`` reads ``(l, 0)`` (``d(f_y S_k + f_p dp_k)/dy``) and ``(l, k)``
(``f_y`` itself) only for the unknowns ``l`` that row ``i`` of the state's
Jacobian reads.  CVODE's Newton iteration solves the augmented systems
``(I - gamma F_Y) x = r`` together (the "simultaneous corrector"), by one
of :data:`LINEAR_SOLVERS`:

- ``"gmres"`` (default): GMRES with SUNDIALS' difference-quotient products
  ``F_Y v`` (one augmented evaluation each), preconditioned by
  ``I - gamma J`` on every slot, ``J`` the state's Jacobian by coloured
  difference quotients (:func:`polyseg_mol.linalg._jacobian.structure`),
  factorised by SuperLU.  Since ``F_Y`` is ``J`` on the diagonal blocks and
  its only other blocks (the ``y`` columns of the sensitivity rows) lie
  below them, the preconditioned operator is the identity plus a nilpotent
  part of order 2, so GMRES needs about two iterations.
- ``"band-dq"``: SUNDIALS' banded difference-quotient Jacobian of the
  augmented system, lower and upper bandwidths ``b (P + 1) + P`` and
  ``b (P + 1)`` for the state's half-bandwidth ``b``: simple, and costly
  (``(P + 1) (2 b + 1) + P`` evaluations per Jacobian).

The error test covers the sensitivities with the same ``rtol``/``atol`` as
the state, so they converge to the derivatives of the continuous-in-time
solution as the tolerances fall.

A limiter with kinks (SuperBee, the paper's) makes ``f_y`` jump where a
face changes branch, so the sensitivities' right-hand side is discontinuous
in time there and CVODE takes many more steps than for the state alone (a
smooth limiter, ``vanalbada``, takes far fewer).  Where a class's volume
fraction has decayed to round-off level (a pure layer without diffusion),
the branch is decided by round-off, and the steps may collapse: the run
then fails with a :class:`~polyseg_mol.SolverError`.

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
from ..integrators.sundials._common import SUGGESTIONS, build_quietly
from ..linalg._jacobian import half_bandwidth, structure
from ..linalg._preconditioner import ROOT_EPS
from ..model._jax import jax_modules
from ._trajectory import Trajectory

METHOD = "cvode"
PROGRAM = "forward-sensitivity"
#: how CVODE solves the augmented Newton systems (the module docstring)
LINEAR_SOLVERS = ("gmres", "band-dq")
KRYLOV_DIM = 5
MAX_STEPS = 1_000_000


def bandwidths(model, n_params: int) -> tuple[int, int]:
    """``(lband, uband)`` of the interleaved augmented Jacobian of ``model`` with ``n_params`` tangents."""
    b = half_bandwidth(model)
    return b * (n_params + 1) + n_params, b * (n_params + 1)


def _build(model, n_params: int):
    """The jitted augmented right-hand side ``F(p, dp, Y)``."""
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


def augmented_rhs(problem, stats: dict | None = None):
    """``F(Y)``: the augmented right-hand side of ``problem`` on a flat interleaved state, as numpy.

    The jitted program (of the model's skeleton and ``P``, the parameters and their tangents as its
    arguments) is compiled on its first call for the skeleton; importing JAX and that compilation
    are added to ``stats["compile_time"]`` where ``stats`` is given.
    """
    since = time.perf_counter()
    jax, jnp = jax_modules()
    n_params = len(problem.params)
    shape_programs = problem.model.shape_programs
    fn = shape_programs.get((PROGRAM, n_params), lambda: _build(problem.model, n_params))
    p = jax.tree.map(jnp.asarray, problem.p)
    dps = jax.tree.map(lambda *leaves: jnp.stack([jnp.asarray(a) for a in leaves]), *problem.dp)

    def F(Y):
        return np.asarray(fn(p, dps, Y))

    if shape_programs.first_use((PROGRAM, n_params, "called")):
        F(interleave(problem.y0, problem.dy0))
        if stats is not None:
            stats["compile_time"] += time.perf_counter() - since
    return F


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
        ``linear_solver`` (``"gmres"``, default, or ``"band-dq"``: see the module docstring) and
        ``max_steps`` (internal steps over the run, default 1 000 000).

    Returns
    -------
    Trajectory
        Its stats: ``steps``, ``rhs_evals`` (of the augmented right-hand side, the difference
        quotients of products and Jacobians included), ``jac_evals``, ``wall_time`` (without ``compile_time``),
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
    name = settings.get("linear_solver", LINEAR_SOLVERS[0])
    if name not in LINEAR_SOLVERS:
        raise ValueError(f"linear_solver: one of {', '.join(LINEAR_SOLVERS)}; got {name!r}")
    F = augmented_rhs(problem, stats)

    def rhsfn(t, Y, Yp):
        stats["rhs_evals"] += 1
        Yp[:] = F(Y)

    linear = _linear_solver(problem, name, F, stats)
    max_steps = int(settings.get("max_steps", MAX_STEPS))
    t_end = max(float(problem.scene.t_end), float(t_eval[-1]))
    where = "scikit-sundae's CVODE"
    out: list[np.ndarray] = []
    t, step = 0.0, None

    def finish():
        stats["wall_time"] = time.perf_counter() - start - stats["compile_time"]

    try:
        solver = build_quietly(sun.cvode.CVODE, rhsfn, method="BDF", rtol=float(settings["rtol"]),
                               atol=float(settings["atol"]), **linear)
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
            if "precond" not in linear:  # SUNDIALS' own Jacobians
                stats["jac_evals"] = int(res.njev)
            if not res.success:
                finish()
                raise _failure(stats, t, f"CVODE: {res.message}", SUGGESTIONS.get(res.status, "loosen rtol/atol"),
                               step)
            t_new = float(res.t)
            if t_new > t:  # a call may return at the step it ended (after an interpolation)
                stats["steps"] += 1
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


def _linear_solver(problem, name: str, F, stats: dict) -> dict:
    """scikit-sundae's options for the Newton systems (:data:`LINEAR_SOLVERS`, the module docstring)."""
    if name == "band-dq":
        lband, uband = bandwidths(problem.model, len(problem.params))
        return dict(linsolver="band", lband=lband, uband=uband)
    return dict(linsolver="gmres", krylov_dim=KRYLOV_DIM, precond=_preconditioner(problem, F, stats))


def _preconditioner(problem, F, stats):
    """``I - gamma J`` on every slot of the augmented state, ``J`` the state's Jacobian by coloured
    difference quotients of the augmented right-hand side ``F`` (the ``y`` rows of ``F`` do not read
    the sensitivities), factorised by SuperLU."""
    import scipy.sparse as sp
    import sksundae as sun
    from scipy.sparse.linalg import splu

    width = len(problem.params) + 1
    st = structure(problem.model)
    n = st.colours.size
    pattern = st.pattern
    rows = pattern.indices
    cols = np.repeat(np.arange(n), np.diff(pattern.indptr))
    pick = st.colours[cols]
    groups = [np.flatnonzero(st.colours == c) for c in range(st.n_colours)]
    identity = sp.identity(n, format="csc")
    held: dict = {}

    def psetup(t, Y, Yp, jok, jnew, gamma):
        if not jok or "J" not in held:
            y = np.asarray(Y[::width])
            inc = ROOT_EPS * np.maximum(np.abs(y), 1.0)
            f0 = np.asarray(Yp[::width])
            compressed = np.empty((n, st.n_colours))
            for c, group in enumerate(groups):
                U = np.array(Y)
                U[group * width] += inc[group]
                compressed[:, c] = np.asarray(F(U))[::width] - f0
            stats["rhs_evals"] += st.n_colours
            stats["jac_evals"] += 1
            values = compressed[rows, pick] / inc[cols]
            held["J"] = sp.csc_matrix((values, pattern.indices, pattern.indptr), shape=(n, n))
        jnew[0] = int(not jok)
        held["lu"] = splu((identity - gamma * held["J"]).tocsc())

    def psolve(t, Y, Yp, rvec, zvec, gamma, delta, lr):
        zvec[:] = held["lu"].solve(np.asarray(rvec).reshape(n, width)).reshape(-1)

    return sun.cvode.CVODEPrecond(psetup, psolve)
