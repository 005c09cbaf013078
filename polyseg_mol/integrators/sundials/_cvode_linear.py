"""CVODE's linear solvers as strategies: each gives the scikit-sundae options it needs.

- :class:`BandDQ`: SUNDIALS' banded difference-quotient Jacobian (no N x N
  template: neither ``jacfn`` nor ``sparsity`` is passed with ``band``).
- :class:`SparseExact`: the exact Jacobian from coloured forward-mode AD, as
  CSC data for SuperLU_MT.
- :class:`PreconditionedGMRES`: matrix-free GMRES with Jacobian-vector
  products (JAX forward mode, or one-sided difference quotients of the
  run's RHS) and the size-separable banded preconditioner of
  :mod:`polyseg_mol.linalg._preconditioner` (its compiled loops timed as
  compilation, label ``banded (numba)``, when a process first uses them).
"""

from __future__ import annotations

import abc
import math

import numpy as np

from ...linalg._jacobian import ColouredJacobian, half_bandwidth, structure
from ...linalg._preconditioner import ROOT_EPS, SeparablePreconditioner
from ...model._jax import compiled
from .._backend import rhs_function


class LinearSolver(abc.ABC):
    """How CVODE solves its Newton systems for one model."""

    #: whether SUNDIALS computes the Jacobians itself (then it counts them)
    solver_counts_jacobians = False
    #: whether GMRES iterations are counted as ``linear_solves`` (else None)
    counts_linear_solves = False

    @abc.abstractmethod
    def options(self, model, run, y0, settings, backend) -> dict:
        """scikit-sundae options; compilations inside ``run.compiling()``.

        ``backend`` is ``"numpy"`` or ``"jax"`` (see :mod:`._backend`).
        """


class BandDQ(LinearSolver):
    solver_counts_jacobians = True

    def options(self, model, run, y0, settings, backend):
        band = half_bandwidth(model)
        return dict(linsolver="band", lband=band, uband=band)


class SparseExact(LinearSolver):
    def options(self, model, run, y0, settings, backend):
        st = structure(model)
        jac = ColouredJacobian(model, st)
        run.warm("jvp_batch", jac.csc_data, y0)
        stats = run.stats

        def jacfn(t, y, yp, JJ):
            stats["jac_evals"] += 1
            stats["rhs_evals"] += jac.n_colours
            JJ[:] = jac.csc_data(y)

        return dict(linsolver="sparse", sparsity=st.pattern, jacfn=jacfn)


def _read_only(a):
    a = a.view()
    a.flags.writeable = False
    return a


def difference_quotient(f, run=None, y0=None):
    """``J v ~ (f(y + sigma v, t) - f(y, t)) / sigma`` from ``fy = f(y, t)``: one RHS call.

    ``sigma = sqrt(eps) (1 + |y|) / |v|`` (2-norms) perturbs ``y`` by a
    relative ``sqrt(eps)``, which balances truncation and round-off for a
    smooth ``f``.  ``out``, when given, receives the product (no array is
    made for it); the values are the same either way.  Where ``f`` is the
    numba kernel's (:class:`~polyseg_mol.model._numba.NumbaRHS`), the norms,
    the perturbation, the call and the quotient are one compiled call (split
    between numba's threads where the kernel's tendency is), compiled (or
    loaded from the disk cache) with ``run`` timing it as ``"numba jvp"``
    for CVODE's argument types (its inputs read-only) on ``y0``; its norms
    are summed in another order than numpy's, so its products differ from
    this function's on numpy in the last bits of ``sigma``.
    """
    if getattr(f, "product_fused", False):
        if run is not None and not f.difference_quotient_compiled:
            with run.compiling("numba jvp"):
                ro = _read_only(np.ascontiguousarray(y0, dtype=float))
                f.difference_quotient(ro, ro, ro, np.empty(ro.size))

        work = None if y0 is None else np.empty(np.size(y0))  # y + sigma v, one array for the run's products

        def fused(y, fy, v, t, out=None):
            return f.difference_quotient(y, fy, v, np.empty(v.size) if out is None else out, work)

        return fused

    def jv(y, fy, v, t, out=None):
        norm_v = math.sqrt(v.dot(v))  # np.linalg.norm's arithmetic for a flat float vector
        if norm_v == 0.0:
            if out is None:
                return np.zeros_like(v)
            out[:] = 0.0
            return out
        sigma = ROOT_EPS * (1.0 + math.sqrt(y.dot(y))) / norm_v
        u = np.multiply(v, sigma)
        u += y  # y + sigma v
        out = np.subtract(f(u, t), fy, out=out)
        out /= sigma
        return out

    return jv


class PreconditionedGMRES(LinearSolver):
    counts_linear_solves = True

    def options(self, model, run, y0, settings, backend):
        import sksundae as sun

        pre = SeparablePreconditioner(model, backend)
        stats = run.stats
        if backend == "jax":
            jvp = compiled(model, "jvp")
            run.warm("jvp", jvp, y0, y0)
            run.warm("jvp_batch_decoupled", pre.setup, y0)
            run.warm("banded", lambda: (pre.factor(0.1), pre.solve(y0)))

            def jvsolve(t, y, yp, v, Jv):
                stats["linear_solves"] += 1
                Jv[:] = np.asarray(jvp(y, v))
        else:
            if pre.needs_compiling:  # its compiled loops, once per process
                run.imported("numba")
                with run.compiling("banded (numba)"):
                    pre.compile(y0)
            jv = difference_quotient(rhs_function(model, backend, run, y0), run, y0)  # the run's back end's RHS

            def jvsolve(t, y, yp, v, Jv):
                stats["linear_solves"] += 1
                stats["rhs_evals"] += 1
                jv(y, yp, v, t, out=Jv)

        def psetup(t, y, yp, jok, jnew, gamma):
            if not jok:  # otherwise the stored J_sep is refactored with the new gamma
                pre.setup(y)
                stats["jac_evals"] += 1
                stats["rhs_evals"] += pre.evals_per_setup
            jnew[0] = int(not jok)
            pre.factor(gamma)

        solve = pre.solver()

        def psolve(t, y, yp, rvec, zvec, gamma, delta, lr):
            solve(rvec, zvec)

        return dict(linsolver="gmres", krylov_dim=settings["krylov_dim"],
                    jactimes=sun.cvode.CVODEJacTimes(None, jvsolve),
                    precond=sun.cvode.CVODEPrecond(psetup, psolve))
