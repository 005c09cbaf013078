"""Shared driver for adapters that step a SUNDIALS integrator one step at a time."""

from __future__ import annotations

import time

import numpy as np

from .._diagnostics import steady_criterion
from .._errors import SolverError
from ._base import RawSolution

ROOT_RETURN = 2  # CV_ROOT_RETURN / IDA_ROOT_RETURN

_SUGGESTIONS = {
    -1: "raise max_steps, or use an implicit method with an exact Jacobian",
    -2: "loosen rtol/atol",
    -3: "loosen rtol/atol, use a smooth limiter (vanalbada), or check the scene",
    -4: "use a smooth limiter (vanalbada) or an exact Jacobian (cvode-sparse)",
}


def steady_event(model, rhs_numpy, tol, counter):
    """Event function ``g = criterion(y) - tol`` in scikit-sundae's signature."""
    shape = (model.nz, model.ns)

    def eventsfn(t, y, events):
        counter["rhs_evals"] += 1
        rate = rhs_numpy(y[: model.n_unknowns]).reshape(shape)
        events[0] = steady_criterion(model, rate) - tol

    eventsfn.terminal = [True]
    eventsfn.direction = [-1]
    return eventsfn


def drive(solver, method, y0, t_eval, t_end, stats, *, n_state, max_steps, progress, has_event,
          start, count_jacobians=False):
    """Step ``solver`` (CVODE or IDA) from 0 to ``t_end``, collecting outputs.

    Uses one-step mode so steps are counted and progress reported; outputs are
    interpolated by the solver inside the last step.  ``count_jacobians``
    takes ``jac_evals`` from the solver (its own difference-quotient
    Jacobians, which no callback of ours sees).
    """
    solver.init_step(0.0, *y0)
    out_t, out_y = [], []
    targets = list(t_eval)
    t = 0.0
    while targets and targets[0] <= 0.0:
        out_t.append(targets.pop(0))
        out_y.append(np.array(y0[0][:n_state]))
    t_steady = None
    while t < t_end:
        if stats["steps"] >= max_steps:
            _fail(method, t, stats, start, "too many steps", _SUGGESTIONS[-1])
        res = solver.step(t_end, method="onestep", tstop=t_end)
        if count_jacobians:
            stats["jac_evals"] = int(res.njev)
        if not res.success:
            _fail(method, t, stats, start, res.message, _SUGGESTIONS.get(res.status, "loosen rtol/atol"))
        if res.t > t:
            stats["steps"] += 1
        t_new = float(res.t)
        rooted = has_event and res.status == ROOT_RETURN
        while targets and targets[0] <= t_new:
            ti = targets.pop(0)
            yi = res.y if ti == t_new else solver.step(ti).y
            out_t.append(ti)
            out_y.append(np.array(yi[:n_state]))
        if rooted:
            t_steady = t_new
            targets = []
            out_t.append(t_new)
            out_y.append(np.array(res.y[:n_state]))
            break
        if not np.all(np.isfinite(res.y)):
            _fail(method, t_new, stats, start, "the state became NaN or infinite", _SUGGESTIONS[-3])
        t = t_new
        if progress is not None:
            progress(t)
    stats["wall_time"] = time.perf_counter() - start
    return RawSolution(t=np.asarray(out_t), y=np.asarray(out_y), stats=stats, t_steady=t_steady)


def _fail(method, t, stats, start, reason, suggestion):
    stats["wall_time"] = time.perf_counter() - start
    raise SolverError(method, t, stats, reason, suggestion)
