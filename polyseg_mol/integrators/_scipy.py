"""scipy's ``solve_ivp`` steppers: the baseline a user would otherwise pick.

``scipy-bdf`` and ``scipy-radau`` get the Jacobian's sparsity pattern (scipy
then groups columns for its finite differences); ``scipy-lsoda`` gets the
bandwidths.  The RHS is the plain numpy one, counted at every call.  The
integration loop drives scipy's ``OdeSolver`` one step at a time; outputs and
the steady-state crossing come from each step's dense output.  An exception
from inside a step (:data:`BACKEND_ERRORS`) becomes a :class:`StepFailure`
naming it, so that it reaches the caller as a ``SolverError``.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from ..linalg._jacobian import half_bandwidth, structure
from ._backend import backend_option, resolve, rhs_function
from ._base import Integrator
from ._failures import StepFailure
from ._options import max_steps, tolerances

#: what scipy's steppers raise from inside a step: SuperLU's RuntimeError ("Factor is exactly
#: singular"), LAPACK's LinAlgError (a ValueError), a ValueError on a non-finite matrix, ZeroDivisionError
BACKEND_ERRORS = (RuntimeError, ValueError, ArithmeticError)


class ScipyIntegrator(Integrator):
    """A ``scipy.integrate.OdeSolver`` class stepped by the integration loop.

    Options
    -------
    rtol, atol : float
        Tolerances (default 1e-6, 1e-12).
    max_steps : int
        Steps allowed over the whole run (default 1 000 000).
    backend : {"auto", "numpy", "jax"}
        Array library of the RHS; see :mod:`._backend`.
    """

    #: name of the ``scipy.integrate.OdeSolver`` class
    solver_class: ClassVar[str]
    #: pass the Jacobian's bandwidths instead of its sparsity pattern
    banded: ClassVar[bool] = False
    adaptive = True
    newton = True
    takes_forcing = True
    options = (*tolerances(), max_steps(1_000_000), backend_option())

    def rhs(self, y, t=None):
        return np.asarray(self._f(y, t))

    def jacobian_structure(self) -> dict:
        if self.banded:
            band = half_bandwidth(self.model)
            return {"lband": band, "uband": band}
        return {"jac_sparsity": structure(self.model).pattern}

    def start(self, y0, t_eval, t_end, steady_tol, run):
        integrate = run.imported("scipy.integrate")
        self.backend = resolve(self.model, self.settings["backend"], implicit=True)
        self._f = rhs_function(self.model, self.backend, run, y0)
        cls = getattr(integrate, self.solver_class)
        self.solver = cls(lambda t, y: run.rhs(y, t), 0.0, y0, t_end, rtol=self.settings["rtol"],
                          atol=self.settings["atol"], **self.jacobian_structure())
        self.y = y0
        self._dense = None
        run.stats["rejected_steps"] = None  # not exposed by scipy's OdeSolver

    def advance(self, t_next, budget):
        try:
            message = self.solver.step()
        except BACKEND_ERRORS as exc:
            self._count()
            raise self._backend_failure(exc) from exc
        self._count()
        if self.solver.status == "failed":
            raise StepFailure(message, "loosen rtol/atol or use a smooth limiter (vanalbada)",
                              t=float(self.solver.t), kind="error_test")
        self.t_old, self.t, self.y = float(self.solver.t_old), float(self.solver.t), self.solver.y
        self._dense = None
        return 1

    def _count(self):
        stats = self.run.stats
        stats["jac_evals"] = self.solver.njev
        stats["linear_solves"] = getattr(self.solver, "nlu", None)

    def _backend_failure(self, exc) -> StepFailure:
        """The :class:`StepFailure` of an exception raised inside scipy's step (SuperLU's "Factor is
        exactly singular", LAPACK's errors, ...): its type and message are the reason."""
        solver, text = self.solver, str(exc) or "no message"
        reason = f"scipy's {self.solver_class} raised {type(exc).__name__}: {text}"
        if "singular" in text.lower():
            return StepFailure(reason, "use cvode-sparse (an exact Jacobian) or cvode, or loosen rtol/atol",
                               t=float(solver.t), kind="singular")
        return StepFailure(reason, "use another method (cvode, cvode-sparse), or loosen rtol/atol",
                           t=float(solver.t), kind="backend")

    def state_at(self, t):
        if t == self.t:
            return self.y
        if self._dense is None:
            self._dense = self.solver.dense_output()
        return self._dense(t)


class ScipyBDF(ScipyIntegrator):
    """``scipy-bdf``: scipy's variable-order BDF, finite-difference Jacobian on the sparsity pattern."""

    name = "scipy-bdf"
    description = "scipy solve_ivp BDF with the Jacobian sparsity pattern (finite differences)"
    solver_class = "BDF"


class ScipyRadau(ScipyIntegrator):
    """``scipy-radau``: scipy's Radau IIA of order 5, finite-difference Jacobian on the sparsity pattern."""

    name = "scipy-radau"
    description = "scipy solve_ivp Radau IIA with the Jacobian sparsity pattern (finite differences)"
    solver_class = "Radau"


class ScipyLSODA(ScipyIntegrator):
    """``scipy-lsoda``: scipy's LSODA (Adams or BDF, switched by stiffness), banded Jacobian."""

    name = "scipy-lsoda"
    description = "scipy solve_ivp LSODA with the Jacobian bandwidths"
    solver_class = "LSODA"
    banded = True
