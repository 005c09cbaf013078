"""scipy's ``solve_ivp`` steppers: the baseline a user would otherwise pick.

``scipy-bdf`` and ``scipy-radau`` get the Jacobian's sparsity pattern (scipy
then groups columns for its finite differences); ``scipy-lsoda`` gets the
bandwidths.  The RHS is the plain numpy one.  The adapter drives scipy's
``OdeSolver`` classes step by step, so outputs come from each step's dense
output and the steady-state crossing is located inside the step.
"""

from __future__ import annotations

import time

import numpy as np
from scipy import integrate
from scipy.optimize import brentq

from .._diagnostics import steady_criterion
from .._errors import SolverError
from .._jacobian import half_bandwidth, structure
from .._operators import tendency
from ._base import Integrator, RawSolution, empty_stats

_CLASSES = {"scipy-bdf": integrate.BDF, "scipy-radau": integrate.Radau, "scipy-lsoda": integrate.LSODA}


class ScipyAdapter(Integrator):
    """``scipy-bdf``, ``scipy-radau``, ``scipy-lsoda``.

    Options
    -------
    rtol, atol : float
        Tolerances (default 1e-6, 1e-9).
    max_steps : int
        Steps allowed before giving up (default 1 000 000).
    """

    names = tuple(_CLASSES)
    defaults = {"rtol": 1e-6, "atol": 1e-9, "max_steps": 1_000_000}

    def integrate(self, phi0, t_eval, t_end, *, steady_tol=None, progress=None):
        model, stats = self.model, empty_stats()
        shape = (model.nz, model.ns)
        start = time.perf_counter()

        def fun(t, y):
            return tendency(model, y.reshape(shape), np).reshape(-1)

        kw = dict(rtol=self.options["rtol"], atol=self.options["atol"])
        if self.method == "scipy-lsoda":
            band = half_bandwidth(model)
            kw.update(lband=band, uband=band)
        else:
            kw.update(jac_sparsity=structure(model).pattern)
        y0 = np.asarray(phi0, dtype=float).reshape(-1)
        solver = _CLASSES[self.method](fun, 0.0, y0, t_end, **kw)
        crit = lambda y: steady_criterion(model, fun(0.0, y).reshape(shape)) - steady_tol  # noqa: E731
        extra_evals = 0
        targets = list(t_eval)
        out_t, out_y, t_steady = [], [], None
        while targets and targets[0] <= 0.0:
            out_t.append(targets.pop(0))
            out_y.append(y0.copy())
        g_old = None
        if steady_tol is not None:
            g_old = crit(y0)
            extra_evals += 1
            if g_old <= 0:
                t_steady, targets = 0.0, []
                out_t.append(0.0)
                out_y.append(y0.copy())
        while t_steady is None and solver.status == "running":
            if stats["steps"] >= self.options["max_steps"]:
                self._fail(solver, stats, start, "too many steps", "raise max_steps")
            t_old = solver.t
            message = solver.step()
            if solver.status == "failed":
                self._fail(solver, stats, start, message, "loosen rtol/atol or use a smooth limiter")
            stats["steps"] += 1
            if not np.all(np.isfinite(solver.y)):
                self._fail(solver, stats, start, "the state became NaN or infinite",
                           "loosen rtol/atol or use a smooth limiter")
            dense = None
            if steady_tol is not None:
                g_new = crit(solver.y)
                extra_evals += 1
                if g_new <= 0:
                    dense = solver.dense_output()
                    t_steady = brentq(lambda t, d=dense: crit(d(t)), t_old, solver.t, xtol=1e-12 * max(1, t_end))
                    extra_evals += 20  # brentq's bounded evaluations, counted conservatively
            t_stop = t_steady if t_steady is not None else solver.t
            while targets and targets[0] <= t_stop:
                ti = targets.pop(0)
                if ti == solver.t:
                    yi = solver.y
                else:
                    dense = dense or solver.dense_output()
                    yi = dense(ti)
                out_t.append(ti)
                out_y.append(np.array(yi))
            if t_steady is not None:
                out_t.append(t_steady)
                out_y.append(np.array(dense(t_steady)))
            if progress is not None:
                progress(solver.t)
        stats["rhs_evals"] = solver.nfev + extra_evals
        stats["jac_evals"] = solver.njev
        stats["linear_solves"] = getattr(solver, "nlu", None)
        stats["rejected_steps"] = None  # not exposed by scipy's OdeSolver
        stats["wall_time"] = time.perf_counter() - start
        return RawSolution(t=np.asarray(out_t), y=np.asarray(out_y), stats=stats, t_steady=t_steady)

    def _fail(self, solver, stats, start, reason, suggestion):
        stats["rhs_evals"] = solver.nfev
        stats["jac_evals"] = solver.njev
        stats["wall_time"] = time.perf_counter() - start
        raise SolverError(self.method, float(solver.t), stats, reason, suggestion)
