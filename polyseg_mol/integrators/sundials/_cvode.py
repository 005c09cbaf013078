"""SUNDIALS CVODE (scikit-sundae) on the one RHS, with three linear-solver strategies."""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from .._backend import backend_option, resolve, rhs_function
from .._options import Choice, Integer, max_steps, nonnegative, tolerances
from ._common import SundialsIntegrator, build_quietly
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
        Keep ``phi >= -atol`` (default False).  Where a step ends with a
        volume fraction below ``-atol``, every negative ``phi`` is raised to
        zero by moving volume of the same size from the nearest cells that
        hold some, which keeps each size's volume and each cell's partition
        to round-off, and CVODE restarts from the corrected state (counted in
        ``stats["restarts"]``; docs/integrators.md#invariants).
    """

    #: how the Newton systems are solved
    linear_solver: ClassVar[LinearSolver]
    options = (*tolerances(), Choice("lmm", "BDF", "linear multistep family", choices=("BDF", "Adams")),
               max_steps(1_000_000), backend_option(), nonnegative())
    takes_forcing = True

    def rhs(self, y, t=None):
        return np.asarray(self._f(y, t))

    def start(self, y0, t_eval, t_end, steady_tol, run):
        sun = run.imported("sksundae")
        requested = self.settings.get("backend", type(self).backend)
        self.backend = resolve(self.model, requested, implicit=True)
        f = self._f = rhs_function(self.model, self.backend, run, y0)
        stats = run.stats
        if self.backend == "numba":  # the tendency written into CVODE's vector
            into = f.into

            def rhsfn(t, y, yp):
                stats["rhs_evals"] += 1
                into(y, yp)
        else:
            def rhsfn(t, y, yp):
                stats["rhs_evals"] += 1
                yp[:] = f(y, t)

        lin = self.linear_solver
        self.count_solver_jacobians = lin.solver_counts_jacobians
        opts = dict(method=self.settings["lmm"], rtol=self.settings["rtol"], atol=self.settings["atol"],
                    **lin.options(self.model, run, y0, self.settings, self.backend))
        self.begin(build_quietly(sun.cvode.CVODE, rhsfn, **opts), y0)
        if not lin.counts_linear_solves:
            stats["linear_solves"] = None  # not exposed for direct solvers


class CVODEBand(CVODE):
    """``cvode``: CVODE with SUNDIALS' banded difference-quotient Jacobian."""

    name = "cvode"
    description = "SUNDIALS CVODE BDF, banded difference-quotient Jacobian"
    linear_solver = BandDQ()


class CVODESparse(CVODE):
    """``cvode-sparse``: CVODE with the exact Jacobian from coloured JAX forward mode, factorised by
    SuperLU_MT; always on JAX, so it has no ``backend`` option and refuses a time-dependent forcing."""

    name = "cvode-sparse"
    description = "SUNDIALS CVODE BDF, exact coloured-AD Jacobian, sparse LU (SuperLU_MT)"
    linear_solver = SparseExact()
    options = tuple(o for o in CVODE.options if o.name != "backend")
    backend = "jax"
    takes_forcing = False
    exact_jacobian = True


class CVODEGMRES(CVODE):
    """``cvode-gmres``: CVODE with matrix-free GMRES and the per-size banded preconditioner.

    Takes the options of :class:`CVODE` and ``krylov_dim``, the GMRES basis
    size (default 10).
    """

    name = "cvode-gmres"
    description = ("SUNDIALS CVODE BDF, GMRES with Jacobian-vector products and a per-size banded "
                   "preconditioner")
    linear_solver = PreconditionedGMRES()
    options = (*CVODE.options, Integer("krylov_dim", 10, "GMRES basis size", minimum=1))
