"""SUNDIALS IDA (scikit-sundae) on the DAE form, with the sparse exact Jacobian.

The face mean size (and density) are algebraic unknowns (see ``_dae``); the
initial values are made consistent by IDA's ``calc_initcond`` from exact
starting values.  SuperLU_MT factorises the O(N)-non-zero Jacobian.
"""

from __future__ import annotations

import numpy as np

from ...linalg._dae import dae_form, unsupported
from .._failures import StepFailure
from .._options import max_steps, tolerances
from ._common import SundialsIntegrator, build_quietly

#: SuperLU_MT (in scikit-sundae's SUNDIALS) allocates its factors once, for ``nnz(L + U)`` up to about
#: this multiple of ``nnz(A)``, and exits the process when they need more (the COLAMD fills of
#: :meth:`~polyseg_mol.linalg._dae.DAEForm.lu_fill` that ran and that exited are in docs/integrators.md)
SUPERLU_MT_FILL = 20
#: the fill above which ``ida`` refuses a run, a margin below :data:`SUPERLU_MT_FILL`
SAFE_LU_FILL = 19.0


class IDA(SundialsIntegrator):
    """``ida``: variable-order BDF on the DAE with the sparse exact Jacobian.

    Before the solver is built, the fill of a sparse LU of the initial
    Jacobian is measured; a system whose factors would not fit SuperLU_MT's
    allocation (which ends the process instead of failing) is refused with a
    :class:`~polyseg_mol.SolverError` that suggests ``cvode-gmres``.

    Options
    -------
    rtol, atol : float
        Tolerances (default 1e-6, 1e-12).
    max_steps : int
        Internal steps allowed over the whole run (default 1 000 000).

    No ``nonnegative`` option as for CVODE: a restart of IDA from a corrected
    ``phi`` would also need consistent face means and derivatives, and at
    default settings IDA stays within ``-250 atol`` on every scene measured
    (docs/integrators.md#invariants).
    """

    name = "ida"
    description = ("SUNDIALS IDA on the DAE with face mean sizes as algebraic unknowns, "
                   "exact sparse Jacobian")
    options = (*tolerances(), max_steps(1_000_000))
    backend = "jax"
    exact_jacobian = True

    @classmethod
    def unsupported(cls, model, settings):
        return unsupported(model)

    def start(self, y0, t_eval, t_end, steady_tol, run):
        sun = run.imported("sksundae")
        stats = run.stats
        run.jax()
        dae = dae_form(self.model)
        yy0, yp0 = dae.initial_state(y0.reshape(self.shape))
        fill = dae.lu_fill(yy0)
        if fill > SAFE_LU_FILL:
            raise StepFailure(
                f"the sparse LU of the DAE Jacobian ({dae.n} unknowns, {dae.nnz} non-zeros) fills to "
                f"{fill:.1f} times its non-zeros, beyond the {SUPERLU_MT_FILL}x that SuperLU_MT allocates; "
                "it would end the process when that runs out, so the run is refused",
                "use cvode-gmres (matrix-free, O(N) memory) or fewer size classes", t=0.0)
        run.warm("dae-residual", dae.residual_jit, yy0, yp0)
        run.warm("dae-jacobian", dae.jacobian_data, yy0, 1.0)

        def resfn(t, y, yp, res):
            stats["rhs_evals"] += 1
            res[:] = np.asarray(dae.residual_jit(y, yp))

        def jacfn(t, y, yp, res, cj, JJ):
            stats["jac_evals"] += 1
            stats["rhs_evals"] += dae.n_jvps
            JJ[:] = dae.jacobian_data(np.array(y), cj)

        solver = build_quietly(sun.ida.IDA, resfn, rtol=self.settings["rtol"], atol=self.settings["atol"],
                               linsolver="sparse", sparsity=dae.pattern, jacfn=jacfn,
                               algebraic_idx=np.arange(dae.n_phi, dae.n), calc_initcond="yp0")
        self.begin(solver, yy0, yp0)
        stats["linear_solves"] = None
