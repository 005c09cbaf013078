"""Jacobian structure of the one RHS: sparsity from the stencil, colouring, exact values.

With cells ordered z-major and sizes interleaved (``k = i*ns + j``), the flux
at face ``i + 1/2`` reads cells ``i - r + 1 .. i + r``, ``r`` the largest
radius of the model's terms (2 for limited reconstructions, 1 for
first-order upwind or diffusion alone), so row ``i`` of the RHS reads cells
``i - r .. i + r``.  A term that couples sizes (segregation, through the face
mean size) couples every size in those cells; diffusion keeps sizes apart.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def half_bandwidth(model) -> int:
    """Lower (= upper) half-bandwidth of the Jacobian in the z-major layout."""
    return model.radius * model.ns + (model.ns - 1 if model.couples_sizes else 0)


@dataclass(frozen=True)
class Structure:
    """Sparsity, bandwidths and a column colouring of the RHS Jacobian."""

    pattern: object  # boolean scipy.sparse.csc_matrix (N, N)
    lband: int
    uband: int
    colours: np.ndarray  # (N,) colour of each column
    n_colours: int

    @property
    def nnz(self) -> int:
        return self.pattern.nnz


def structure(model) -> Structure:
    """Derive the Jacobian structure of ``model`` from its stencil (no probing)."""
    nz, ns = model.nz, model.ns
    r = model.radius
    coupled = model.couples_sizes
    n = nz * ns
    cell = np.repeat(np.arange(nz), ns)
    size = np.tile(np.arange(ns), nz)
    rows, cols = [], []
    for offset in range(-r, r + 1):
        src = cell + offset
        ok = (src >= 0) & (src < nz)
        if coupled:
            k = np.nonzero(ok)[0]
            rr = np.repeat(k, ns)
            cc = (np.repeat(src[k], ns) * ns + np.tile(np.arange(ns), k.size))
        else:
            rr = np.nonzero(ok)[0]
            cc = src[rr] * ns + size[rr]
        rows.append(rr)
        cols.append(cc)
    if r == 0:
        rows, cols = [np.arange(n)], [np.arange(n)]
    rows = np.concatenate(rows)
    cols = np.concatenate(cols)
    import scipy.sparse as sp

    pattern = sp.csc_matrix((np.ones(rows.size, dtype=bool), (rows, cols)), shape=(n, n))
    pattern.sum_duplicates()
    pattern.sort_indices()
    band = half_bandwidth(model)
    period = 2 * r + 1
    if coupled:
        colours = (cell % period) * ns + size
        n_colours = period * ns
    else:
        colours = cell % period
        n_colours = period
    return Structure(pattern=pattern, lband=band, uband=band, colours=colours, n_colours=n_colours)


def is_valid_colouring(pattern, colours: np.ndarray) -> bool:
    """True when no two columns of one colour share a row of the sparse ``pattern``."""
    import scipy.sparse as sp

    csr = sp.csr_matrix(pattern)
    for i in range(csr.shape[0]):
        c = colours[csr.indices[csr.indptr[i]:csr.indptr[i + 1]]]
        if np.unique(c).size != c.size:
            return False
    return True


def seed_matrix(struct: Structure) -> np.ndarray:
    """``S[k, c] = 1`` where column ``k`` has colour ``c``, shape (N, n_colours)."""
    n = struct.colours.size
    seeds = np.zeros((n, struct.n_colours))
    seeds[np.arange(n), struct.colours] = 1.0
    return seeds


class ColouredJacobian:
    """Exact Jacobian values of the RHS by forward-mode AD with graph colouring.

    One batched JVP with ``n_colours`` seed vectors gives the compressed
    Jacobian ``J S``; its entries are scattered to the CSC layout of
    ``struct.pattern``.
    """

    def __init__(self, model, struct: Structure | None = None):
        from ..model._jax import compiled, jax_modules

        _, jnp = jax_modules()
        self.struct = struct or structure(model)
        self._jvp_batch = compiled(model, "jvp_batch")
        self._seeds = jnp.asarray(seed_matrix(self.struct))
        p = self.struct.pattern
        self._rows = p.indices
        self._cols = np.repeat(np.arange(p.shape[1]), np.diff(p.indptr))
        self._pick = self.struct.colours[self._cols]
        self.n_evals = 0

    @property
    def n_colours(self) -> int:
        return self.struct.n_colours

    def csc_data(self, y) -> np.ndarray:
        """Jacobian values at ``y`` in the CSC order of ``struct.pattern``."""
        compressed = np.asarray(self._jvp_batch(y, self._seeds))
        self.n_evals += 1
        return compressed[self._rows, self._pick]

    def csc(self, y):
        """The Jacobian at ``y`` as a ``scipy.sparse.csc_matrix``."""
        import scipy.sparse as sp

        p = self.struct.pattern
        return sp.csc_matrix((self.csc_data(y), p.indices, p.indptr), shape=p.shape)
