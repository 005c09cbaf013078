"""SUNDIALS CVODE (scikit-sundae) on the one RHS, with three linear solvers.

- ``cvode``: BDF with SUNDIALS' banded difference-quotient Jacobian (no N x N
  template: no ``jacfn`` or ``sparsity`` is passed with ``band``).
- ``cvode-sparse``: the exact Jacobian from coloured forward-mode AD, as CSC
  data for SuperLU_MT.
- ``cvode-gmres``: matrix-free GMRES with JAX Jacobian-vector products and a
  per-size banded preconditioner ``I - gamma J_sep``, where ``J_sep`` is the
  Jacobian with the face mean size frozen (sizes decoupled).
"""

from __future__ import annotations

import functools
import time

import numpy as np

from .. import _banded as banded
from .._jacobian import ColouredJacobian, half_bandwidth, stencil_radius, structure
from .._jax import compiled, jax_modules, warm
from ._base import Integrator, empty_stats
from ._stepping import drive, steady_event


def _with_exact_sums(x, w, xp):
    """Columns ``:-1`` of ``x``, their ``w``-sums set to column ``-1`` (:meth:`SeparablePreconditioner.solve`)."""
    z = x[:, :-1]
    return z - ((z @ w - x[:, -1]) / xp.sum(w))[:, None]


@functools.cache
def _apply_kernel():
    """``P^-1 r`` on the unpivoted factors, one compiled program per shape."""
    jax, jnp = jax_modules()

    def apply(factors, r, w):
        rz = r.reshape(factors[0].shape[0], -1)
        x = banded.solve(factors, jnp.concatenate([rz, (rz @ w)[:, None]], axis=1))
        return _with_exact_sums(x, w, jnp).reshape(-1)

    return jax.jit(apply)


class SeparablePreconditioner:
    """``P = I - gamma J_sep``: one pentadiagonal system in ``z`` per size class.

    ``J_sep`` (sizes decoupled) is exact from ``2r + 1`` coloured JVPs
    (:meth:`setup`).  :meth:`factor` LU-factors ``P`` for a ``gamma``, together
    with the cell-sum operator of :meth:`solve` as one more lane, by the
    unpivoted lane-parallel elimination of :mod:`polyseg_mol._banded` (LAPACK's
    pivoted ``gbtrf`` where that shows growth); :meth:`solve` applies
    ``P^-1``.  CVODE refactors through the set-up callback whenever ``gamma``
    has changed by more than its threshold, as for a stored Newton matrix.
    """

    def __init__(self, model):
        _, jnp = jax_modules()
        self.nz, self.ns = model.nz, model.ns
        self.r = max(stencil_radius(model), 1)
        period = 2 * self.r + 1
        n = model.n_unknowns
        cell = np.repeat(np.arange(self.nz), self.ns)
        seeds = np.zeros((n, period))
        seeds[np.arange(n), cell % period] = 1.0
        self._seeds = jnp.asarray(seeds)
        self._jvp = compiled(model, "jvp_batch_separable")
        self._w = model.sizes.w
        self._w_device = jnp.asarray(self._w)
        # J_sep[(i, j), (i + d, j)] goes to bands[d + 2, i, j]; lane ns is the cell-sum operator D L
        self._bands = np.zeros((2 * banded.HALF_WIDTH + 1, self.nz, self.ns + 1))
        self._scatter = []
        for d in range(-self.r, self.r + 1):
            src = cell + d
            k = np.nonzero((src >= 0) & (src < self.nz))[0]
            self._scatter.append((d, k, src[k] % period))
        if model.has_diffusion and self.nz > 1:
            diffusion = model.D / model.grid.dz**2
            lane = self._bands[:, :, self.ns]
            lane[banded.HALF_WIDTH - 1, 1:] = diffusion
            lane[banded.HALF_WIDTH + 1, :-1] = diffusion
            lane[banded.HALF_WIDTH] = -(lane[banded.HALF_WIDTH - 1] + lane[banded.HALF_WIDTH + 1])
        self.n_setups = 0
        self.n_pivoted = 0  # factorisations that fell back to LAPACK

    def setup(self, y):
        """Evaluate ``J_sep`` at ``y``."""
        compressed = np.asarray(self._jvp(y, self._seeds))
        sep = np.zeros((self._bands.shape[0], self.nz * self.ns))
        for d, k, colour in self._scatter:
            sep[banded.HALF_WIDTH + d, k] = compressed[k, colour]
        self._bands[:, :, : self.ns] = sep.reshape(-1, self.nz, self.ns)
        self.n_setups += 1

    def factor(self, gamma):
        """LU-factor ``P`` and the cell-sum operator ``I - gamma D L`` (see :meth:`solve`)."""
        p = -gamma * self._bands
        p[banded.HALF_WIDTH] += 1.0
        factors = banded.factor(p)
        if banded.stable(factors, p):
            self._factors, self._pivoted = factors, None
        else:
            self._factors, self._pivoted = None, banded.lapack_factor(p)
            self.n_pivoted += 1

    def solve(self, rvec):
        """Apply ``P^-1``, then give each cell's sum ``S = sum_j w_j z_ij`` its exact value.

        With the consistent flux the advective fluxes of all classes sum to
        zero at every face for every state, so the cell sums obey pure
        diffusion, ``dS/dt = D L S`` (``L`` the discrete Neumann Laplacian),
        and ``(I - gamma J) z = r`` implies ``(I - gamma D L) S(z) = S(r)``.
        ``J_sep`` misses this (freezing the face means breaks the zero sum),
        so the sums of the banded solution are replaced by the solution of
        that tridiagonal system, subtracting the same amount from every class
        of a cell.  The correction sums to zero over the column, so each class
        keeps the column sum of ``r``, as ``P`` does; the preconditioned
        operator is the identity on the sum mode, and GMRES's corrections keep
        the partition of unity and every class's mass to round-off.
        """
        if self._pivoted is None:
            return np.asarray(_apply_kernel()(self._factors, rvec, self._w_device))
        rz = rvec.reshape(self.nz, self.ns)
        x = banded.lapack_solve(self._pivoted, np.concatenate([rz, (rz @ self._w)[:, None]], axis=1))
        return _with_exact_sums(x, self._w, np).reshape(-1)


class CVODEAdapter(Integrator):
    """CVODE adapters: ``cvode`` (band), ``cvode-sparse``, ``cvode-gmres``.

    Options
    -------
    rtol, atol : float
        Tolerances (default 1e-6, 1e-9).
    lmm : {"BDF", "Adams"}
        Linear multistep family, default BDF.
    max_steps : int
        Internal steps allowed over the whole run (default 1 000 000); the
        per-call cap of SUNDIALS (500) never applies because the adapter steps
        one step at a time.
    krylov_dim : int
        GMRES basis size for ``cvode-gmres`` (default 10).
    """

    names = ("cvode", "cvode-sparse", "cvode-gmres")
    defaults = {"rtol": 1e-6, "atol": 1e-9, "lmm": "BDF", "max_steps": 1_000_000, "krylov_dim": 10}

    def __init__(self, model, method, **options):
        super().__init__(model, method, **options)
        if self.options["lmm"] not in ("BDF", "Adams"):
            raise ValueError(f"option 'lmm' must be 'BDF' or 'Adams', got {self.options['lmm']!r}")

    def integrate(self, phi0, t_eval, t_end, *, steady_tol=None, progress=None):
        import sksundae as sun

        model, stats = self.model, empty_stats()
        y0 = np.asarray(phi0, dtype=float).reshape(-1)
        start = time.perf_counter()
        f = compiled(model)
        stats["compile_time"] += warm(f, y0)
        rhs_np = lambda y: np.asarray(f(y))  # noqa: E731

        def rhsfn(t, y, yp):
            stats["rhs_evals"] += 1
            yp[:] = rhs_np(y)

        opts = dict(method=self.options["lmm"], rtol=self.options["rtol"], atol=self.options["atol"],
                    max_num_steps=100_000)
        if self.method == "cvode":
            band = half_bandwidth(model)
            opts.update(linsolver="band", lband=band, uband=band)
        elif self.method == "cvode-sparse":
            st = structure(model)
            jac = ColouredJacobian(model, st)
            stats["compile_time"] += warm(jac.csc_data, y0)

            def jacfn(t, y, yp, JJ):
                stats["jac_evals"] += 1
                stats["rhs_evals"] += jac.n_colours
                JJ[:] = jac.csc_data(y)

            opts.update(linsolver="sparse", sparsity=st.pattern, jacfn=jacfn)
        else:
            jvp = compiled(model, "jvp")
            stats["compile_time"] += warm(jvp, y0, y0)
            pre = SeparablePreconditioner(model)
            stats["compile_time"] += warm(pre.setup, y0)

            def jvsolve(t, y, yp, v, Jv):
                stats["linear_solves"] += 1
                Jv[:] = np.asarray(jvp(y, v))

            def psetup(t, y, yp, jok, jnew, gamma):
                if not jok:  # otherwise the stored J_sep is refactored with the new gamma
                    pre.setup(y)
                    stats["jac_evals"] += 1
                    stats["rhs_evals"] += 2 * pre.r + 1
                jnew[0] = int(not jok)
                pre.factor(gamma)

            def psolve(t, y, yp, rvec, zvec, gamma, delta, lr):
                zvec[:] = pre.solve(rvec)

            opts.update(linsolver="gmres", krylov_dim=self.options["krylov_dim"],
                        jactimes=sun.cvode.CVODEJacTimes(None, jvsolve),
                        precond=sun.cvode.CVODEPrecond(psetup, psolve))
        if steady_tol is not None:
            opts.update(eventsfn=steady_event(model, rhs_np, steady_tol, stats), num_events=1)
        solver = sun.cvode.CVODE(rhsfn, **opts)
        stats["rejected_steps"] = None  # not exposed by scikit-sundae
        if self.method != "cvode-gmres":
            stats["linear_solves"] = None  # not exposed for direct solvers
        return drive(solver, self.method, (y0,), t_eval, t_end, stats, n_state=y0.size,
                     max_steps=self.options["max_steps"], progress=progress,
                     has_event=steady_tol is not None, start=start, count_jacobians=self.method == "cvode")
