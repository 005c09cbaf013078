"""The size-separable preconditioner ``P = I - gamma J_sep`` of ``cvode-gmres``.

``J_sep`` is the Jacobian of the model's tendency with the coupling between
sizes frozen (:meth:`~polyseg_mol.Model.decoupled_tendency`): one
pentadiagonal system in ``z`` per size class, exact from ``2r + 1``
coloured JVPs (JAX) or approximated by as many coloured one-sided
differences (numpy).  The cell sums ``S = sum_j w_j phi_j`` are then given the
value of the exact Newton correction, which the frozen coupling misses (see
:meth:`SeparablePreconditioner.solve`).
"""

from __future__ import annotations

import functools

import numpy as np

from ..model._jax import compiled, jax_modules
from ..model._operators import divergence
from . import _banded as banded

ROOT_EPS = float(np.sqrt(np.finfo(float).eps))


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

    :meth:`setup` evaluates ``J_sep``; :meth:`factor` LU-factors ``P`` for a
    ``gamma``, together with the cell-sum operator of :meth:`solve` as one
    more lane, by the unpivoted lane-parallel elimination of
    :mod:`polyseg_mol.linalg._banded` (LAPACK's pivoted ``gbtrf`` where that shows
    growth); :meth:`solve` applies ``P^-1``.  CVODE refactors through its
    set-up callback whenever ``gamma`` has changed by more than its
    threshold, as for a stored Newton matrix.

    With ``backend="numpy"`` nothing is compiled: ``J_sep`` comes from
    coloured differences of the numpy face fluxes and ``P`` is factored and
    solved by LAPACK.  These differences make a slightly weaker
    preconditioner than the AD values, so cvode-gmres may take a few more
    steps: the limited reconstruction is not differentiable where
    neighbouring cells are equal, and there no difference quotient is the
    derivative AD takes.

    ``evals_per_setup`` counts one :meth:`setup` in RHS-call equivalents.
    """

    def __init__(self, model, backend: str = "jax"):
        self.backend = backend
        self.nz, self.ns = model.nz, model.ns
        self.r = max(model.radius, 1)
        period = 2 * self.r + 1
        n = model.n_unknowns
        cell = np.repeat(np.arange(self.nz), self.ns)
        seeds = np.zeros((n, period))
        seeds[np.arange(n), cell % period] = 1.0
        self._w = model.sizes.w
        if backend == "jax":
            _, jnp = jax_modules()
            self._seeds, self._w_device = jnp.asarray(seeds), jnp.asarray(self._w)
            self._jvp = compiled(model, "jvp_batch_decoupled")
            self.evals_per_setup = period
        else:
            self._seeds = seeds
            self._jvp = _difference_quotients(model)
            self.evals_per_setup = period + 1
        # J_sep[(i, j), (i + d, j)] goes to bands[d + 2, i, j]; lane ns is the cell-sum operator
        self._bands = np.zeros((2 * banded.HALF_WIDTH + 1, self.nz, self.ns + 1))
        self._scatter = []
        for d in range(-self.r, self.r + 1):
            src = cell + d
            k = np.nonzero((src >= 0) & (src < self.nz))[0]
            self._scatter.append((d, k, src[k] % period))
        diffusivity = sum(t.partition_diffusivity for t in model.terms)
        if diffusivity > 0 and self.nz > 1:
            rate = diffusivity / model.grid.dz**2
            lane = self._bands[:, :, self.ns]
            lane[banded.HALF_WIDTH - 1, 1:] = rate
            lane[banded.HALF_WIDTH + 1, :-1] = rate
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
        if self.backend == "jax":
            factors = banded.factor(p)
            if banded.stable(factors, p):
                self._factors, self._pivoted = factors, None
                return
            self.n_pivoted += 1
        self._factors, self._pivoted = None, banded.lapack_factor(p)

    def solve(self, rvec):
        """Apply ``P^-1``, then give each cell's sum ``S = sum_j w_j z_ij`` its exact value.

        With the consistent flux the advective fluxes of all classes sum to
        zero at every face for every state, so the cell sums obey pure
        diffusion, ``dS/dt = D L S`` (``L`` the discrete Neumann Laplacian,
        ``D`` the sum of the terms' ``partition_diffusivity``), and
        ``(I - gamma J) z = r`` implies ``(I - gamma D L) S(z) = S(r)``.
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


def _difference_quotients(model):
    """``(y, seeds) -> J_sep seeds`` by one-sided differences of the numpy decoupled flux.

    The differences are taken of the face fluxes and their divergence formed
    afterwards, so that every column of ``J_sep`` sums to zero to round-off
    (the divergence form conserves each class's mass exactly) instead of to
    the ``eps / h`` of differencing the tendency itself.
    """
    shape = (model.nz, model.ns)
    dz = model.grid.dz

    def flux(u, at):
        return sum(t.decoupled_flux(u.reshape(shape), at, np) for t in model.terms)

    def jvp_batch(y, seeds):
        if not model.terms:  # nothing moves: J_sep = 0
            return np.zeros((y.size, seeds.shape[1]))
        at = y.reshape(shape)
        base = flux(y, at)
        h = ROOT_EPS * max(1.0, float(np.max(np.abs(y))))
        return np.stack([divergence((flux(y + h * seed, at) - base) / h, dz, np).reshape(-1)
                         for seed in seeds.T], axis=1)

    return jvp_batch
