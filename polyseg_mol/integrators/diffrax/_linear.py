"""Structure-aware lineax solvers for the Newton systems of the diffrax integrators.

By default diffrax materialises the ``N x N`` Jacobian with ``N`` forward
passes and LU-factorises it.  These solvers know the stencil (see
:mod:`polyseg_mol.linalg._jacobian`):

- :class:`BlockTridiagonal` (sizes coupled).  The iteration matrix
  ``M = I - gamma h J`` is read from ``(2r + 1) ns`` coloured products
  ``M s_c`` of the (already linearised) operator that diffrax passes -- a
  number independent of ``nz`` (``r`` = stencil radius).  Grouping ``r``
  cells (``m = r ns`` unknowns, z-major) per block makes ``M`` exactly block
  tridiagonal; block Thomas elimination (``lax.scan`` over ``nz / r``
  blocks, LU with partial pivoting of each ``m x m`` pivot block)
  factorises it once per step, and each chord iteration costs two sweeps of
  ``m x m`` triangular solves and mat-vecs.  Work per factorisation
  ``~ (14/3) r^2 nz ns^3``, memory ``~ 3 r nz ns^2``: linear in ``nz``, cubic
  in ``ns``.  The solve is exact, so the iteration converges as with a
  dense LU.
- :class:`SizeTridiagonal` (implicit terms that keep sizes apart, e.g.
  KenCarp4's diffusion): per size ``M`` is tridiagonal in ``z``, read from 3
  coloured products and solved with ``lax.linalg.tridiagonal_solve``
  batched over sizes, ``O(N)``.
- :class:`Dense`: the same coloured matrix in a dense LU, a cross-check.

This module imports jax, equinox and lineax; it is imported only when a
diffrax method runs.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
from jax.scipy.linalg import lu_factor, lu_solve

from ...model._jax import jax_modules
from . import _host

jax_modules()  # float64 on


_count_solve = _host.count("linear_solves")


def coloured_product(operator, colours, n_colours):
    """``M S`` for the seed matrix ``S`` of ``colours`` (one JVP per colour)."""
    n = colours.shape[0]

    def column(c):
        return operator.mv((colours == c).astype(jnp.float64))

    out = jax.lax.map(column, jnp.arange(n_colours), batch_size=n_colours if n < 50_000 else 8)
    return out.T  # (N, n_colours)


def checked(x):
    ok = jnp.all(jnp.isfinite(x))
    return x, lx.RESULTS.where(ok, lx.RESULTS.successful, lx.RESULTS.singular)


class _Base(lx.AbstractLinearSolver):
    nz: int = eqx.field(static=True)
    ns: int = eqx.field(static=True)
    token: object = None  # the run's host-callback token when solves are counted

    def transpose(self, state, options):
        raise NotImplementedError("the diffrax adapter does not differentiate its solves")

    def conj(self, state, options):
        return state, options

    def assume_full_rank(self):
        return True

    def _counted(self, x):
        if self.token is not None:
            jax.debug.callback(_count_solve, self.token)
        return x


class SizeTridiagonal(_Base):
    """``M`` tridiagonal in z for every size (diffusion only), z-major layout."""

    def init(self, operator, options):
        nz, ns = self.nz, self.ns
        cell = jnp.repeat(jnp.arange(nz), ns)
        comp = coloured_product(operator, cell % 3, 3).reshape(nz, ns, 3)
        i = jnp.arange(nz)
        pick = lambda d: jnp.take_along_axis(  # noqa: E731
            comp, ((i + d) % 3)[:, None, None], axis=2)[..., 0]
        d = pick(0).T  # (ns, nz)
        dl = jnp.where(i[None, :] > 0, pick(-1).T, 0.0)
        du = jnp.where(i[None, :] < nz - 1, pick(1).T, 0.0)
        return dl, d, du

    def compute(self, state, vector, options):
        dl, d, du = state
        b = vector.reshape(self.nz, self.ns).T[..., None]
        x = jax.lax.linalg.tridiagonal_solve(dl, d, du, b)[..., 0].T.reshape(-1)
        x, res = checked(self._counted(x))
        return x, res, {}


class BlockTridiagonal(_Base):
    """``M`` block tridiagonal with blocks of ``r`` cells x ``ns`` sizes (z-major)."""

    r: int = eqx.field(static=True, default=2)

    def blocks(self, operator):
        """Sub-, main and super-diagonal blocks, each (nz / r, r ns, r ns)."""
        nz, ns, r = self.nz, self.ns, self.r
        period = 2 * r + 1
        nb = -(-nz // r)
        m = r * ns
        cell = jnp.repeat(jnp.arange(nz), ns)
        size = jnp.tile(jnp.arange(ns), nz)
        comp = coloured_product(operator, (cell % period) * ns + size, period * ns)
        # One gather: entry (row cell i, size j; column cell c, size k) of M is
        # comp[i ns + j, (c mod period) ns + k] where |c - i| <= r.
        shape = (nb, 3, r, ns, r, ns)  # block, block column, p, j, p', k
        blk, q, p, j, pc, k = (jax.lax.broadcasted_iota(jnp.int32, shape, a) for a in range(6))
        i = blk * r + p
        c = (blk + q - 1) * r + pc
        inside = (i < nz) & (c >= 0) & (c < nz) & (jnp.abs(c - i) <= r)
        flat = jnp.where(inside, (i * ns + j) * (period * ns) + (c % period) * ns + k, 0)
        vals = jnp.where(inside, comp.reshape(-1)[flat], 0.0)
        vals = jnp.where((i >= nz) & (c == i) & (j == k), 1.0, vals)  # padding cells: identity
        blocks = vals.reshape(nb, 3, m, m)
        return blocks[:, 0], blocks[:, 1], blocks[:, 2]

    def init(self, operator, options):
        lower, diag, upper = self.blocks(operator)
        m = diag.shape[1]

        def forward(e_prev, blk):
            low, dia, up = blk
            piv = lu_factor(dia - low @ e_prev)
            e = lu_solve(piv, up)
            return e, (piv, e)

        _, (pivots, e) = jax.lax.scan(forward, jnp.zeros((m, m)), (lower, diag, upper))
        return pivots, e, lower

    def compute(self, state, vector, options):
        (lu, piv), e, lower = state
        nz, ns, r = self.nz, self.ns, self.r
        nb, m = lu.shape[0], r * ns
        b = jnp.concatenate([vector, jnp.zeros(nb * m - nz * ns)]).reshape(nb, m)

        def fwd(y_prev, blk):
            lu_b, piv_b, low, rhs = blk
            y = lu_solve((lu_b, piv_b), rhs - low @ y_prev)
            return y, y

        _, y = jax.lax.scan(fwd, jnp.zeros(m), (lu, piv, lower, b))

        def back(x_next, blk):
            y_b, e_b = blk
            x = y_b - e_b @ x_next
            return x, x

        _, x = jax.lax.scan(back, jnp.zeros(m), (y, e), reverse=True)
        x, res = checked(self._counted(x.reshape(-1)[: nz * ns]))
        return x, res, {}


class Dense(BlockTridiagonal):
    """The same coloured matrix scattered into a dense one: LU with partial pivoting."""

    def init(self, operator, options):
        lower, diag, upper = self.blocks(operator)
        nb, m = diag.shape[0], diag.shape[1]
        b = jnp.arange(nb)
        full = jnp.zeros((nb, m, nb, m))
        full = full.at[b, :, b, :].set(diag)
        full = full.at[b[1:], :, b[:-1], :].set(lower[1:])
        full = full.at[b[:-1], :, b[1:], :].set(upper[:-1])
        n = self.nz * self.ns
        return lu_factor(full.reshape(nb * m, nb * m)[:n, :n])

    def compute(self, state, vector, options):
        x, res = checked(self._counted(lu_solve(state, vector)))
        return x, res, {}
