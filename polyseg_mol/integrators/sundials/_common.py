"""Stepping a SUNDIALS solver (scikit-sundae's CVODE or IDA) one internal step at a time.

One-step mode lets the integration loop count steps, report progress and
enforce its step budget; outputs and the steady-state crossing are
interpolated by the solver inside its last step.  SUNDIALS' own per-call
step cap does not apply in one-step mode, so none is passed.  What the
solver raises (:data:`~.._failures.BACKEND_ERRORS`: a failing SUNDIALS call, or
an exception of a callback) becomes a :class:`~.._failures.StepFailure`, so it
reaches the caller as a ``SolverError``.
"""

from __future__ import annotations

import warnings

import numpy as np

from ...model._positivity import conservative_nonnegative
from .._base import Integrator
from .._failures import BACKEND_ERRORS, StepFailure, backend_failure

KINDS = {-1: "steps", -3: "error_test", -4: "convergence"}  # SUNDIALS flag -> failure kind
SUGGESTIONS = {
    -1: "raise max_steps, or use an implicit method with an exact Jacobian",
    -2: "loosen rtol/atol",
    -3: "loosen rtol/atol, use a smooth limiter (vanalbada), or check the scene",
    -4: "use a smooth limiter (vanalbada) or an exact Jacobian (cvode-sparse)",
}

# scikit-sundae warns whenever a sparse ``jacfn`` comes with the ``sparsity`` it needs to
# allocate its matrix: the user's Jacobian is used, nothing is ignored.
SPARSE_JACOBIAN_WARNING = "Custom sparse Jacobian approximation will be ignored"


def build_quietly(cls, *args, **kwargs):
    """``cls(*args, **kwargs)`` without scikit-sundae's misleading sparse-Jacobian warning."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=SPARSE_JACOBIAN_WARNING)
        return cls(*args, **kwargs)


def _own_state(y, n):
    """The first ``n`` entries of the solver's output ``y`` as an array of their own.

    scikit-sundae hands back a fresh copy of its state vector at every step;
    that copy is kept as it is where it is the whole state (CVODE), and
    copied where it is a slice (IDA's face means follow ``phi``) or does
    not own its memory.
    """
    if y.shape[0] != n:
        y = y[:n]
    return y if y.flags.owndata else np.array(y)


class SundialsIntegrator(Integrator):
    """Common stepping of CVODE and IDA; subclasses build ``self.solver`` in ``start``.

    ``n_state`` is the length of ``phi`` in the solver's state (IDA appends
    the face means).
    """

    adaptive = True
    newton = True
    count_solver_jacobians = False  # take jac_evals from the solver (its own DQ Jacobians)

    def begin(self, solver, *initial):
        self.solver = solver
        try:  # IDA's consistent initial condition (IDACalcIC) fails as a RuntimeError
            solver.init_step(0.0, *initial)
        except BACKEND_ERRORS as exc:
            raise backend_failure(self._where(), exc, t=0.0) from exc
        self.n_state = self.model.n_unknowns
        self._restart_from = None
        self.y = np.asarray(initial[0][: self.n_state])
        stats = self.run.stats
        stats["rejected_steps"] = None  # not exposed by scikit-sundae

    def _where(self) -> str:
        return f"scikit-sundae's {type(self.solver).__name__}"

    def _step(self, *args, **kwargs):
        """``solver.step``; what it raises (a SUNDIALS call's RuntimeError, an exception of a callback:
        LAPACK's LinAlgError in the preconditioner, JAX's errors in the RHS) is a :class:`StepFailure`."""
        try:
            return self.solver.step(*args, **kwargs)
        except BACKEND_ERRORS as exc:
            raise backend_failure(self._where(), exc) from exc

    def advance(self, t_next, budget):
        if self._restart_from is not None:  # the corrected state of the last step (see :meth:`nonnegative`)
            self._step_restart()
        try:  # as _step, inlined: once per step
            res = self.solver.step(self.t_end, "onestep", self.t_end)
        except BACKEND_ERRORS as exc:
            raise backend_failure(self._where(), exc) from exc
        if self.count_solver_jacobians:
            self.run.stats["jac_evals"] = int(res.njev)
        if not res.success:
            hint = SUGGESTIONS.get(res.status, "loosen rtol/atol")
            if res.status == -4 and self.exact_jacobian:
                hint = "use a smooth limiter (vanalbada), or cvode-gmres"
            raise StepFailure(res.message, hint, kind=KINDS.get(res.status))
        t_new = float(res.t)
        steps = int(t_new > self.t)
        self.t_old, self.t = self.t, t_new
        self.y = self.nonnegative(_own_state(res.y, self.n_state), restart=True)
        return steps

    def state_at(self, t):
        if t == self.t:
            return self.y
        return self.nonnegative(_own_state(self._step(t).y, self.n_state))

    def nonnegative(self, y, restart=False):
        """``y``, or with ``nonnegative=True`` and ``phi < -atol`` somewhere, its conservative correction.

        The correction (:func:`~polyseg_mol.model._positivity.conservative_nonnegative`) raises
        every negative ``phi`` to zero and keeps each size's volume and each cell's partition
        to round-off.  After a step's end (``restart``) the solver continues from the corrected
        state: it is re-initialised there before the next step (counted in ``restarts``), which
        costs it its history (order 1, a new first step).  A state interpolated for an output
        is corrected the same way; the solver's own history is not touched by that.
        """
        if not self.settings.get("nonnegative") or float(y.min()) >= -self.settings["atol"]:
            return y
        phi, _ = conservative_nonnegative(y.reshape(self.shape), self.model.sizes.w)
        y = phi.reshape(-1)
        if restart:
            self._restart_from = y
        return y

    def _step_restart(self):
        y, self._restart_from = self._restart_from, None
        self.run.stats["restarts"] += 1
        try:
            self.solver.init_step(self.t, y)
        except BACKEND_ERRORS as exc:
            raise backend_failure(self._where(), exc) from exc
