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

import time

import numpy as np
from scipy.linalg.lapack import dgbtrf, dgbtrs, dgttrf, dgttrs

from .._jacobian import ColouredJacobian, half_bandwidth, stencil_radius, structure
from .._jax import compiled, jax_modules, warm
from ._base import Integrator, empty_stats
from ._stepping import drive, steady_event


class SeparablePreconditioner:
    """``P = I - gamma J_sep`` factored as one banded system in size-major order.

    ``J_sep`` (sizes decoupled) is exact from ``2r + 1`` coloured JVPs
    (:meth:`setup`); :meth:`factor` forms and LU-factors ``P`` for a
    ``gamma`` (LAPACK ``gbtrf``), and :meth:`solve` applies ``P^-1``.
    CVODE refactors through the set-up callback whenever ``gamma`` has changed
    by more than its threshold, as for a stored Newton matrix.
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
        # size-major position of z-major index k = i*ns + j is j*nz + i
        self._to_sm = (np.tile(np.arange(self.ns), self.nz) * self.nz + cell)
        self._w = model.sizes.w
        self._diffusion = model.D / model.grid.dz**2 if model.has_diffusion else 0.0
        rows, cols, picks, band_rows = [], [], [], []
        for d in range(-self.r, self.r + 1):
            src = cell + d
            ok = (src >= 0) & (src < self.nz)
            k = np.nonzero(ok)[0]
            rows.append(k)
            picks.append(src[k] % period)
            cols.append(self._to_sm[k] + d)  # size-major column of (src, j)
            band_rows.append(np.full(k.size, self.r - d))
        self._rows = np.concatenate(rows)
        self._picks = np.concatenate(picks)
        self._cols = np.concatenate(cols)
        self._band_rows = np.concatenate(band_rows)
        self._ab = np.zeros((period, n))
        self.n_setups = 0

    def setup(self, y):
        """Evaluate ``J_sep`` at ``y``."""
        compressed = np.asarray(self._jvp(y, self._seeds))
        self._ab[:] = 0.0
        self._ab[self._band_rows, self._cols] = compressed[self._rows, self._picks]
        self.n_setups += 1

    def factor(self, gamma):
        """LU-factor ``P`` and the cell-sum operator ``I - gamma D L`` (see :meth:`solve`)."""
        r = self.r
        ab = np.zeros((3 * r + 1, self._ab.shape[1]))
        ab[r:] = -gamma * self._ab
        ab[2 * r] += 1.0
        # a singular P (gbtrf info > 0) gives non-finite solves, and CVODE's linear solve fails
        self._lu, self._piv, _ = dgbtrf(ab, r, r, overwrite_ab=True)
        k = gamma * self._diffusion
        diag = np.full(self.nz, 1.0 + 2.0 * k)
        diag[[0, -1]] = 1.0 + k
        if self.nz == 1:
            diag[:] = 1.0
        off = np.full(self.nz - 1, -k)
        self._sum_lu = dgttrf(off, diag, off.copy())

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
        rz = rvec.reshape(self.nz, self.ns)
        z, _ = dgbtrs(self._lu, self.r, self.r, rz.T.reshape(-1), self._piv)
        z = z.reshape(self.ns, self.nz).T
        dl, d, du, du2, ipiv, _ = self._sum_lu
        sums, _ = dgttrs(dl, d, du, du2, ipiv, rz @ self._w)
        z = z - ((z @ self._w - sums) / self._w.sum())[:, None]
        return z.reshape(-1)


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
