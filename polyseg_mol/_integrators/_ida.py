"""SUNDIALS IDA (scikit-sundae) on the DAE form, with the sparse exact Jacobian.

The face mean size (and density) are algebraic unknowns (see ``_dae``); the
initial values are made consistent by IDA's ``calc_initcond`` from exact
starting values.  SuperLU_MT factorises the O(N)-non-zero Jacobian.
"""

from __future__ import annotations

import time

import numpy as np

from .._dae import dae_form
from .._diagnostics import steady_criterion
from .._jax import warm
from ._base import Integrator, empty_stats
from ._stepping import drive


class IDAAdapter(Integrator):
    """``ida``: variable-order BDF on the DAE with the sparse exact Jacobian.

    Options
    -------
    rtol, atol : float
        Tolerances (default 1e-6, 1e-9).
    max_steps : int
        Internal steps allowed over the whole run (default 1 000 000).
    """

    names = ("ida",)
    defaults = {"rtol": 1e-6, "atol": 1e-9, "max_steps": 1_000_000}

    def integrate(self, phi0, t_eval, t_end, *, steady_tol=None, progress=None):
        import sksundae as sun

        model, stats = self.model, empty_stats()
        start = time.perf_counter()
        dae = dae_form(model)
        y0, yp0 = dae.initial_state(np.asarray(phi0, dtype=float))
        stats["compile_time"] += warm(dae.residual_jit, y0, yp0)
        stats["compile_time"] += warm(dae.jacobian_data, y0, 1.0)

        def resfn(t, y, yp, res):
            stats["rhs_evals"] += 1
            res[:] = np.asarray(dae.residual_jit(y, yp))

        def jacfn(t, y, yp, res, cj, JJ):
            stats["jac_evals"] += 1
            stats["rhs_evals"] += dae.n_jvps
            JJ[:] = dae.jacobian_data(np.array(y), cj)

        opts = dict(rtol=self.options["rtol"], atol=self.options["atol"], linsolver="sparse",
                    sparsity=dae.pattern, jacfn=jacfn, max_num_steps=100_000,
                    algebraic_idx=np.arange(dae.n_phi, dae.n), calc_initcond="yp0")
        if steady_tol is not None:
            shape = (model.nz, model.ns)

            def eventsfn(t, y, yp, events):
                events[0] = steady_criterion(model, np.asarray(yp[: dae.n_phi]).reshape(shape)) - steady_tol

            eventsfn.terminal = [True]
            eventsfn.direction = [-1]
            opts.update(eventsfn=eventsfn, num_events=1)
        solver = sun.ida.IDA(resfn, **opts)
        stats["rejected_steps"] = None  # not exposed by scikit-sundae
        stats["linear_solves"] = None
        return drive(solver, self.method, (y0, yp0), t_eval, t_end, stats, n_state=dae.n_phi,
                     max_steps=self.options["max_steps"], progress=progress,
                     has_event=steady_tol is not None, start=start)
