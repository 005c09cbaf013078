"""The size-separable preconditioner ``P = I - gamma J_sep`` of ``cvode-gmres``.

``J_sep`` is the Jacobian of the model's tendency with the coupling between
sizes frozen (:meth:`~polyseg_mol.Model.decoupled_tendency`): one
pentadiagonal system in ``z`` per size class, exact from ``2r + 1``
coloured JVPs (JAX) or approximated by as many coloured one-sided
differences (numpy, or one compiled pass of them).  The cell sums ``S = sum_j w_j phi_j`` are then given the
value of the exact Newton correction, which the frozen coupling misses (see
:meth:`SeparablePreconditioner.solve`).
"""

from __future__ import annotations

import functools

import numpy as np

from ..model import _numba
from ..model._jax import compiled, jax_modules
from ..model._numba import installed as numba_installed
from ..model._operators import divergence
from . import _banded as banded

ROOT_EPS = float(np.sqrt(np.finfo(float).eps))
_separable_ready = False  # whether the compiled J_sep set-up ran in this process

#: unknowns from which the numpy back end sets up, factors and solves ``P`` by the compiled loops (numba)
#: instead of numpy differences and LAPACK: one cvode-gmres run of the main scene's kind then saves what
#: importing numba and loading the loops from the disk cache cost a fresh process (the break-even that
#: comparisons/bench_kernels.py prints); the numba back end always uses them
COMPILED_FROM_UNKNOWNS = 50_000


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

    On any other back end (``"numpy"``, ``"numba"``) ``J_sep`` comes from
    coloured one-sided differences of the face fluxes, and ``P`` is factored
    and solved by LAPACK, or by compiled loops (``compiled_loops``, numba,
    kept in its disk cache): a one-pass set-up of the same differences
    (:mod:`polyseg_mol.linalg._separable_numba`, for the models the numba RHS
    computes) and the unpivoted elimination with the cell-sum correction
    (:func:`~polyseg_mol.linalg._banded.numba_factor`,
    :func:`~polyseg_mol.linalg._banded.numba_solve`), into buffers made once.
    By default the ``numba`` back end uses them, and ``numpy`` from
    :data:`COMPILED_FROM_UNKNOWNS` unknowns, where they repay their loading;
    :meth:`compile` loads them.  These differences make a slightly weaker
    preconditioner than the AD values, so cvode-gmres may take a few more
    steps: the limited reconstruction is not differentiable where
    neighbouring cells are equal, and there no difference quotient is the
    derivative AD takes.

    ``evals_per_setup`` counts one :meth:`setup` in RHS-call equivalents.
    """

    def __init__(self, model, backend: str = "jax", compiled_loops: bool | None = None):
        self.backend = backend
        self.nz, self.ns = model.nz, model.ns
        self.r = max(model.radius, 1)
        period = 2 * self.r + 1
        n = model.n_unknowns
        colour = np.repeat(np.arange(self.nz) % period, self.ns)
        self._w = model.sizes.w
        if backend == "jax":
            _, jnp = jax_modules()
            seeds = np.zeros((n, period))
            seeds[np.arange(n), colour] = 1.0
            self._seeds, self._w_device = jnp.asarray(seeds), jnp.asarray(self._w)
            self._jvp = compiled(model, "jvp_batch_decoupled")
            self.evals_per_setup = period
        else:
            self._seeds = colour[None, :] == np.arange(period)[:, None]  # one boolean row per colour
            self._jvp = _difference_quotients(model)
            self.evals_per_setup = period + 1
        if compiled_loops is None:
            compiled_loops = backend == "numba" or n >= COMPILED_FROM_UNKNOWNS
        #: whether P is factored and solved by the compiled loops (else the scans, or LAPACK)
        self.compiled_loops = bool(compiled_loops) and backend != "jax" and numba_installed()
        #: ranges the compiled solve splits its work into for numba's threads (1: one thread)
        self.chunks = 1
        if self.compiled_loops:
            self._lu = np.empty((self.nz + 2, banded.FACTOR_ROWS, self.ns + 1))  # numba_factor's
            self._work = np.empty((self.nz + 4, self.ns + 1))  # numba_solve's scratch
            if n >= _numba.PARALLEL_FROM_UNKNOWNS:  # the RHS kernel's switch, read at each set-up
                import numba

                self.chunks = numba.get_num_threads()
        # J_sep[(i, j), (i + d, j)] goes to bands[d + 2, i, j]; lane ns is the cell-sum operator.
        # Band d of cell i is column (i + d) % period of the cell's rows of J_sep seeds.
        self._bands = np.zeros((2 * banded.HALF_WIDTH + 1, self.nz, self.ns + 1))
        self._scatter = []
        for d in range(-self.r, self.r + 1):
            i = np.arange(max(0, -d), min(self.nz, self.nz - d))
            self._scatter.append((d, i, (i + d) % period))
        diffusivity = sum(t.partition_diffusivity for t in model.terms)
        if diffusivity > 0 and self.nz > 1:
            rate = diffusivity / model.grid.dz**2
            lane = self._bands[:, :, self.ns]
            lane[banded.HALF_WIDTH - 1, 1:] = rate
            lane[banded.HALF_WIDTH + 1, :-1] = rate
            lane[banded.HALF_WIDTH] = -(lane[banded.HALF_WIDTH - 1] + lane[banded.HALF_WIDTH + 1])
        self.n_setups = 0
        self.n_pivoted = 0  # factorisations that fell back to LAPACK
        self._kernel_rhs = None  # the RHS kernel whose pieces give J_sep in one compiled pass
        if self.compiled_loops and model.terms:
            from ..model._numba import numba_rhs

            self._kernel_rhs = numba_rhs(model)

    @property
    def needs_compiling(self) -> bool:
        """Whether :meth:`compile` has work to do: compiled loops not yet loaded in this process."""
        return self.compiled_loops and not (banded.numba_ready(self.chunks > 1) and
                                            (self._kernel_rhs is None or _separable_ready))

    def compile(self, y):
        """Compile the compiled loops this preconditioner uses, or load them from numba's disk cache
        (a set-up at ``y`` for ``J_sep``'s): what a caller times as compilation, once per process."""
        global _separable_ready
        banded.numba_warm(self.chunks > 1)
        if self._kernel_rhs is not None:
            self.setup(y)
            self.n_setups -= 1
            _separable_ready = True

    def setup(self, y):
        """Evaluate ``J_sep`` at ``y``."""
        if self._kernel_rhs is not None:
            from ._separable_numba import separable_bands

            h = ROOT_EPS * max(1.0, float(np.max(np.abs(y))))
            separable_bands(self._kernel_rhs._state(y), h, self.r, self._bands, *self._kernel_rhs._args)
            self.n_setups += 1
            return
        compressed = np.asarray(self._jvp(y, self._seeds)).reshape(self.nz, self.ns, -1)
        for d, i, colour in self._scatter:
            self._bands[banded.HALF_WIDTH + d, i, : self.ns] = compressed[i, :, colour]
        self.n_setups += 1

    def factor(self, gamma):
        """LU-factor ``P`` and the cell-sum operator ``I - gamma D L`` (see :meth:`solve`)."""
        if self.compiled_loops:
            self._factors, ok = banded.numba_factor(self._bands, gamma, out=self._lu)
            if ok:
                self._pivoted = None
                return
        p = -gamma * self._bands
        p[banded.HALF_WIDTH] += 1.0
        if self.backend == "jax":
            factors = banded.factor(p)
            if banded.stable(factors, p):
                self._factors, self._pivoted = factors, None
                return
        if self.backend == "jax" or self.compiled_loops:
            self.n_pivoted += 1
        self._factors, self._pivoted = None, banded.lapack_factor(p)

    def solve(self, rvec, out=None):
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

        ``out``, a flat float64 array, receives the result when given (the
        compiled loops write it there directly); it is returned either way.
        """
        if self._pivoted is not None:
            rz = rvec.reshape(self.nz, self.ns)
            x = banded.lapack_solve(self._pivoted, np.concatenate([rz, (rz @ self._w)[:, None]], axis=1))
            z = _with_exact_sums(x, self._w, np).reshape(-1)
        elif self.backend == "jax":
            z = np.asarray(_apply_kernel()(self._factors, rvec, self._w_device))
        else:
            return banded.numba_solve(self._factors, rvec, self._w, self._work, out, self.chunks)
        if out is None:
            return z
        out[:] = z
        return out


    def solver(self):
        """``solve(rvec, out)``: :meth:`solve` into ``out`` for a caller that passes the same kinds of array
        every call (CVODE's: ``rvec`` read-only, ``out`` writable, both flat float64 of the state's size),
        so that the compiled loops are called without checking them again."""
        if not self.compiled_loops:
            return lambda rvec, out: self.solve(rvec, out=out)
        kernel, w, work = banded.numba_solver(self.chunks), banded.read_only(self._w), self._work

        def solve(rvec, out):
            if self._pivoted is None:
                kernel(rvec, w, self._factors, work, out)
            else:
                self.solve(rvec, out=out)
            return out

        return solve


def _difference_quotients(model):
    """``(y, seeds) -> J_sep seeds`` by one-sided differences of the numpy decoupled flux.

    The differences are taken of the face fluxes and their divergence formed
    afterwards, so that every column of ``J_sep`` sums to zero to round-off
    (the divergence form conserves each class's mass exactly) instead of to
    the ``eps / h`` of differencing the tendency itself.
    """
    shape = (model.nz, model.ns)
    dz = model.grid.dz

    def jvp_batch(y, seeds):
        """``seeds`` holds one seed per row (0/1, boolean); the result one column per seed."""
        out = np.zeros((y.size, seeds.shape[0]))
        if not model.terms:  # nothing moves: J_sep = 0
            return out
        at = y.reshape(shape)
        frozen = [t.frozen_flux(at, np) for t in model.terms]  # what depends on ``at`` alone, once

        def flux(u):
            return sum(f(u.reshape(shape)) for f in frozen)

        base = flux(y)
        h = ROOT_EPS * max(1.0, float(np.max(np.abs(y))))
        for c, seed in enumerate(seeds):
            out[:, c] = divergence((flux(y + h * seed) - base) / h, dz, np).reshape(-1)
        return out

    return jvp_batch
