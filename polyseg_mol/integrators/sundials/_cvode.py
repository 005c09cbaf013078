"""SUNDIALS CVODE (scikit-sundae) on the one RHS, with three linear-solver strategies."""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from .._backend import backend_option, resolve, rhs_function
from .._base import define
from .._options import Choice, Integer, max_steps, nonnegative, tolerances
from ._common import SundialsIntegrator, build_quietly, constraints
from ._cvode_linear import BandDQ, LinearSolver, PreconditionedGMRES, SparseExact


class CVODE(SundialsIntegrator):
    """CVODE with a linear-solver strategy, the RHS on numpy or compiled by JAX.

    Options
    -------
    rtol, atol : float
        Tolerances (default 1e-6, 1e-12).
    lmm : {"BDF", "Adams"}
        Linear multistep family, default BDF.
    max_steps : int
        Internal steps allowed over the whole run (default 1 000 000).
    backend : {"auto", "numpy", "jax"}
        Array library of the RHS (and of the Jacobian products of
        ``cvode-gmres``); see :mod:`._backend`.  ``cvode-sparse`` always uses
        JAX, whose automatic differentiation gives its exact Jacobian.
    nonnegative : bool
        Constrain ``phi >= 0`` with SUNDIALS' inequality constraints (default
        False).  Where a step would make a volume fraction negative, CVODE
        shortens it or projects a small violation back onto ``phi >= 0``;
        measured on the uniform-shear bimixture without diffusion, the most
        negative ``phi`` goes from -8.6e-12 to -3.1e-13, but the volume of
        each size is then kept only to 1.9e-12 instead of 2.8e-15 (1.8e-6 on
        sizes 0.01 and 1, docs/integrators.md).
    """

    linear_solver: ClassVar[LinearSolver]
    options = (*tolerances(), Choice("lmm", "BDF", "linear multistep family", choices=("BDF", "Adams")),
               max_steps(1_000_000), backend_option(), nonnegative())

    takes_forcing = True

    def rhs(self, y, t=None):
        return np.asarray(self._f(y, t))

    def start(self, y0, t_eval, t_end, steady_tol, run):
        sun = run.imported("sksundae")
        self.backend = resolve(self.model, self.settings.get("backend", "jax"))
        self._f = rhs_function(self.model, self.backend, run, y0)
        stats = run.stats

        def rhsfn(t, y, yp):
            stats["rhs_evals"] += 1
            yp[:] = self._f(y, t)

        lin = self.linear_solver
        self.count_solver_jacobians = lin.solver_counts_jacobians
        opts = dict(method=self.settings["lmm"], rtol=self.settings["rtol"], atol=self.settings["atol"],
                    **lin.options(self.model, run, y0, self.settings, self.backend),
                    **constraints(y0.size, self.settings))
        self.begin(build_quietly(sun.cvode.CVODE, rhsfn, **opts), y0)
        if not lin.counts_linear_solves:
            stats["linear_solves"] = None  # not exposed for direct solvers


CVODEBand = define(CVODE, "cvode", "SUNDIALS CVODE BDF, banded difference-quotient Jacobian",
                   linear_solver=BandDQ())
CVODESparse = define(CVODE, "cvode-sparse", "SUNDIALS CVODE BDF, exact coloured-AD Jacobian, sparse LU "
                     "(SuperLU_MT)", linear_solver=SparseExact(), takes_forcing=False, exact_jacobian=True,
                     options=tuple(o for o in CVODE.options if o.name != "backend"))
CVODEGMRES = define(CVODE, "cvode-gmres", "SUNDIALS CVODE BDF, GMRES with Jacobian-vector products and "
                    "a per-size banded preconditioner", linear_solver=PreconditionedGMRES(),
                    options=(*CVODE.options, Integer("krylov_dim", 10, "GMRES basis size", minimum=1)))
