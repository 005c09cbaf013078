"""SUNDIALS IDA (scikit-sundae) on the DAE form, with the sparse exact Jacobian.

The face mean size (and density) are algebraic unknowns (see ``_dae``); the
initial values are made consistent by IDA's ``calc_initcond`` from exact
starting values.  SuperLU_MT factorises the O(N)-non-zero Jacobian.
"""

from __future__ import annotations

import numpy as np

from .._dae import dae_form
from ._options import max_steps, tolerances
from ._sundials import SundialsIntegrator, build_quietly


class IDA(SundialsIntegrator):
    """``ida``: variable-order BDF on the DAE with the sparse exact Jacobian.

    Options
    -------
    rtol, atol : float
        Tolerances (default 1e-6, 1e-9).
    max_steps : int
        Internal steps allowed over the whole run (default 1 000 000).
    """

    name = "ida"
    description = ("SUNDIALS IDA on the DAE with face mean sizes as algebraic unknowns, "
                   "exact sparse Jacobian")
    options = (*tolerances(), max_steps(1_000_000))
    backend = "jax"

    @classmethod
    def unsupported(cls, model, settings):
        if sum(t.couples_sizes for t in model.terms) != 1:
            return ("the DAE form carries the face means of the segregation term, and this model "
                    "has none (one size class of one density, or C = 0); use cvode")
        return None

    def start(self, y0, t_eval, t_end, steady_tol, run):
        sun = run.imported("sksundae")
        stats = run.stats
        run.jax()
        dae = dae_form(self.model)
        yy0, yp0 = dae.initial_state(y0.reshape(self.shape))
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
