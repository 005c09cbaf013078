"""Pentadiagonal systems in many independent lanes: LU without pivoting as JAX scans.

Lane ``j`` of ``(nz, lanes)`` arrays is the system

    sum_d bands[d + 2, i, j] x[i + d, j] = r[i, j],   d = -2 .. 2,

entries reaching past either end being zero.  One ``lax.scan`` over ``i``
eliminates every lane at once, ``nz`` vector steps where LAPACK's banded
solver (``gbtrs``) takes ``nz * lanes`` scalar steps, each with a BLAS call.

Without pivoting the elimination is stable for column diagonally dominant
matrices, which ``I - gamma J`` is for a conservative upwind operator ``J``;
limited reconstructions and diffusion can break the dominance slightly, so
:func:`stable` checks the pivots and multipliers, and callers fall back to
LAPACK's partially pivoted ``gbtrf``/``gbtrs`` (:func:`lapack_factor`,
:func:`lapack_solve`) when it fails.

The numpy back end runs the same elimination as compiled loops
(:func:`numba_factor`, :func:`numba_solve`; the numba kernels of
:mod:`polyseg_mol.linalg._banded_numba`, kept in numba's disk cache): one pass
over the rows, every lane of a row in the inner loop, no array made per row,
and the stability check of :func:`stable` made on the way.  Its factors hold
the reciprocal pivots, so it agrees with the scans to round-off rather than
bit for bit.
"""

from __future__ import annotations

import functools

import numpy as np

HALF_WIDTH = 2
MAX_MULTIPLIER = 1e3  # |l| beyond this counts as growth: pivot instead
MIN_PIVOT = 1e-10  # |u_ii| below this times the largest diagonal entry counts as breakdown


@functools.cache
def _kernels():
    from ..model._jax import jax_modules

    jax, jnp = jax_modules()

    def factor(bands):
        def step(carry, row):
            u0m2, u1m2, u2m2, u0m1, u1m1, u2m1 = carry
            a, b, c, d, e = row
            l2 = a / u0m2
            l1 = (b - l2 * u1m2) / u0m1
            u0 = c - l2 * u2m2 - l1 * u1m1
            u1 = d - l1 * u2m1
            return (u0m1, u1m1, u2m1, u0, u1, e), (l1, l2, u0, u1, e)

        one, zero = jnp.ones_like(bands[0, 0]), jnp.zeros_like(bands[0, 0])
        return jax.lax.scan(step, (one, zero, zero, one, zero, zero), tuple(bands))[1]

    def solve(factors, r):
        l1, l2, u0, u1, u2 = factors

        def forward(carry, row):
            ym1, ym2 = carry
            l1i, l2i, ri = row
            y = ri - l1i * ym1 - l2i * ym2
            return (y, ym1), y

        def backward(carry, row):
            xp1, xp2 = carry
            u0i, u1i, u2i, yi = row
            x = (yi - u1i * xp1 - u2i * xp2) / u0i
            return (x, xp1), x

        zero = jnp.zeros_like(r[0])
        y = jax.lax.scan(forward, (zero, zero), (l1, l2, r))[1]
        return jax.lax.scan(backward, (zero, zero), (u0, u1, u2, y), reverse=True)[1]

    return jax.jit(factor), solve


def factor(bands):
    """``(l1, l2, u0, u1, u2)``: the unpivoted LU of every lane, each ``(nz, lanes)``."""
    return _kernels()[0](bands)


def solve(factors, r):
    """Solve every lane with :func:`factor`'s result; traceable inside ``jax.jit``."""
    return _kernels()[1](factors, r)


def stable(factors, bands) -> bool:
    """True when the unpivoted LU showed no breakdown and no growth."""
    l1, l2, u0 = (np.asarray(f) for f in factors[:3])
    scale = max(float(np.max(np.abs(bands[HALF_WIDTH]))), np.finfo(float).tiny)
    with np.errstate(invalid="ignore"):
        return bool(np.all(np.isfinite(u0)) and np.min(np.abs(u0)) >= MIN_PIVOT * scale
                    and np.all(np.abs(l1) <= MAX_MULTIPLIER) and np.all(np.abs(l2) <= MAX_MULTIPLIER))


def lapack_factor(bands):
    """Partially pivoted LU (``gbtrf``) of all lanes as one banded matrix, lane after lane."""
    from scipy.linalg.lapack import dgbtrf

    k = HALF_WIDTH
    nz, lanes = bands.shape[1:]
    ab = np.zeros((3 * k + 1, lanes, nz))
    for d in range(-k, k + 1):  # A[i, i + d] sits in row 2k - d, column i + d
        vals = bands[d + k].T
        if d >= 0:
            ab[2 * k - d, :, d:] = vals[:, : nz - d]
        else:
            ab[2 * k - d, :, : nz + d] = vals[:, -d:]
    lu, piv, _ = dgbtrf(ab.reshape(3 * k + 1, -1), k, k, overwrite_ab=True)
    return lu, piv


def lapack_solve(lu_piv, r):
    """Solve ``(nz, lanes)`` right-hand sides with :func:`lapack_factor`'s result."""
    from scipy.linalg.lapack import dgbtrs

    lu, piv = lu_piv
    x, _ = dgbtrs(lu, HALF_WIDTH, HALF_WIDTH, r.T.reshape(-1), piv)
    return x.reshape(r.shape[1], r.shape[0]).T


# -- compiled loops (numba) for the numpy back end: the kernels are in ._banded_numba --------------

FACTOR_ROWS = 5  # rows of a factor array: l1, l2, 1/u0, u1, u2


@functools.cache
def numba_kernels():
    from . import _banded_numba  # imports numba

    return _banded_numba.factor_kernel, _banded_numba.solve_kernel, _banded_numba.solve_kernel_parallel


def numba_factor(bands, gamma, out=None):
    """``(factors, ok)``: the unpivoted LU of ``I - gamma bands`` in every lane, compiled.

    ``bands`` is ``(5, nz, lanes)`` as in :func:`factor`; ``out`` an array of
    :func:`numba_factor`'s earlier result to reuse.  ``ok`` is :func:`stable`'s
    verdict on these factors; where it is False the factors must not be used.
    """
    nz, lanes = bands.shape[1:]
    f = np.empty((nz + 2, FACTOR_ROWS, lanes)) if out is None else _checked(out, (nz + 2, FACTOR_ROWS, lanes), "out")
    ok = numba_kernels()[0](np.ascontiguousarray(bands, dtype=float), float(gamma), f, MAX_MULTIPLIER, MIN_PIVOT)
    return f, bool(ok)


def numba_solve(factors, r, w, work=None, out=None, chunks=1):
    """``x`` of :func:`numba_factor`'s system for the flat right-hand side ``r`` (``k = i*ns + j``).

    The last of the ``lanes = ns + 1`` lanes solves for the cell sums
    ``S_i = sum_j w_j r_ij``, and each cell's classes of the result are shifted
    by one amount so that their ``w``-sum is that solution (the cell-sum
    correction of :meth:`~polyseg_mol.linalg._preconditioner.SeparablePreconditioner.solve`).
    ``work`` is scratch of shape ``(nz + 4, lanes)``, ``out`` the flat result;
    both are made when not given.  ``chunks > 1`` splits the work between
    numba's threads (the same numbers).
    """
    nz, lanes = factors.shape[0] - 2, factors.shape[2]
    n = nz * (lanes - 1)
    work = np.empty((nz + 4, lanes)) if work is None else _checked(work, (nz + 4, lanes), "work")
    out = np.empty(n) if out is None else _checked(out, (n,), "out")
    r, w = read_only(r), read_only(w)
    if r.shape != (n,) or w.shape != (lanes - 1,):
        raise ValueError(f"r, w: shapes {r.shape}, {w.shape}; the factors need ({n},), ({lanes - 1},)")
    numba_solver(chunks)(r, w, factors, work, out)
    return out


def numba_solver(chunks: int = 1):
    """The compiled solve ``(r, w, factors, work, out)`` behind :func:`numba_solve`, without its checks: the
    serial kernel, or with ``chunks > 1`` the one split into that many ranges for numba's threads."""
    _, serial, parallel = numba_kernels()
    if chunks > 1:
        return lambda r, w, factors, work, out: parallel(r, w, factors, work, out, chunks)
    return serial


def _checked(a, shape, name):
    """``a`` when it is a C-contiguous float64 array of ``shape`` (the kernels check no bounds)."""
    if not (isinstance(a, np.ndarray) and a.shape == shape and a.dtype == np.float64 and a.flags.c_contiguous
            and a.flags.writeable):
        raise ValueError(f"{name}: needs a writable C-contiguous float64 array of shape {shape}")
    return a


def read_only(a):
    """``a`` as a read-only contiguous float64 array: CVODE's right-hand sides are read-only, and one
    argument type means one compiled kernel."""
    a = np.ascontiguousarray(a, dtype=float)
    if a.flags.writeable:
        a = a.view()
        a.flags.writeable = False
    return a


_warmed = set()  # the chunked (True) or serial (False) solves numba_warm has run in this process


def numba_ready(parallel: bool = False) -> bool:
    """Whether :func:`numba_warm` has run for ``parallel`` in this process (without importing numba)."""
    return parallel in _warmed


def numba_warm(parallel: bool = False) -> None:
    """Compile :func:`numba_factor`'s and :func:`numba_solve`'s kernels (its solve split between threads
    where ``parallel``), or load them from numba's disk cache, once per process: a caller times this as
    compilation."""
    if parallel in _warmed:
        return
    bands = np.zeros((2 * HALF_WIDTH + 1, 3, 2))
    factors, _ = numba_factor(bands, 0.5)
    numba_solve(factors, np.ones(3), np.ones(1), chunks=2 if parallel else 1)
    _warmed.add(parallel)
