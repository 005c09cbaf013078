"""The lane-parallel pentadiagonal LU of :mod:`polyseg_mol.linalg._banded` as loops compiled by numba.

The elimination of the JAX scans, one pass over the rows with every lane
of a row in the inner loop and no array made per row.  Factors are one
``(nz + 2, 5, lanes)`` array: row ``i + 2`` holds ``l1, l2, 1/u0, u1, u2``
of row ``i``, and the two rows in front are the identity's (``1/u0 = 1``,
the rest 0), so that every row reads its two predecessors without a
branch.  The solve's work array ``(nz + 4, lanes)`` has two zero rows at
either end for the same reason; the forward and the backward sweep share
it.

IEEE arithmetic as numpy's (no ``fastmath``) with numpy's error model
(a zero pivot gives ``inf``, which the stability check rejects), except the
sums over a row's classes (:func:`wdot`), which may be reassociated so that
they vectorise: a serial sum's latency would otherwise dominate the solve.

Importing this module imports numba, with its disk cache pointed at the
package's directory first (:func:`polyseg_mol.model._numba.disk_cache`);
:mod:`polyseg_mol.linalg._banded` imports it only when a compiled kernel is
first asked for.
"""

from __future__ import annotations

import numba
import numpy as np

from ..model._numba_setup import disk_cache

#: whether the kernels are kept in numba's on-disk cache
CACHE = disk_cache()

jit = numba.njit(cache=CACHE, error_model="numpy", nogil=True)
parallel_jit = numba.njit(cache=CACHE, error_model="numpy", nogil=True, parallel=True)


@jit
def factor_kernel(bands, gamma, f, max_multiplier, min_pivot):
    """Factor ``I - gamma bands`` of every lane into ``f``; whether the LU showed no breakdown and no
    growth (the test of :func:`polyseg_mol.linalg._banded.stable`, made on the way)."""
    nz, lanes = bands.shape[1], bands.shape[2]
    f[:2] = 0.0
    f[:2, 2] = 1.0
    scale = 0.0
    smallest = np.inf
    ok = True
    for i in range(nz):
        p2, p1, q = f[i], f[i + 1], f[i + 2]
        for j in range(lanes):
            c = 1.0 - gamma * bands[2, i, j]
            l2 = -gamma * bands[0, i, j] * p2[2, j]
            l1 = (-gamma * bands[1, i, j] - l2 * p2[3, j]) * p1[2, j]
            u0 = c - l2 * p2[4, j] - l1 * p1[3, j]
            q[0, j] = l1
            q[1, j] = l2
            q[2, j] = 1.0 / u0
            q[3, j] = -gamma * bands[3, i, j] - l1 * p1[4, j]
            q[4, j] = -gamma * bands[4, i, j]
            scale = max(scale, abs(c))
            smallest = min(smallest, abs(u0))
            # comparisons written so that a NaN fails them
            ok = ok and np.isfinite(u0) and abs(l1) <= max_multiplier and abs(l2) <= max_multiplier
    return ok and smallest >= min_pivot * max(scale, np.finfo(np.float64).tiny)


@numba.njit(cache=CACHE, nogil=True, fastmath={"reassoc", "nsz"})
def wdot(a, b, n):
    """``sum_j a_j b_j`` over ``j < n``, reassociated so that it vectorises."""
    s = 0.0
    for j in range(n):
        s += a[j] * b[j]
    return s


@jit
def _prepare(w, f, work):
    """``(nz, lanes, ns, sum_j w_j)`` of a solve, and ``work``'s two zero rows at either end."""
    nz, lanes = f.shape[0] - 2, f.shape[2]
    ns = lanes - 1
    wsum = 0.0
    for j in range(ns):
        wsum += w[j]
    work[:2] = 0.0
    work[nz + 2:] = 0.0
    return nz, lanes, ns, wsum


@jit
def solve_kernel(r, w, f, work, out):
    """Solve every lane of ``f``'s system for the flat ``r`` (``k = i*ns + j``) into the flat ``out``.

    Lane ``ns`` (the last) solves for the cell sums ``sum_j w_j r_ij``, and
    each row of the result is shifted so that its ``w``-sum is that lane's
    solution (the cell-sum correction of the preconditioner).
    """
    nz, lanes, ns, wsum = _prepare(w, f, work)
    for i in range(nz):
        fi, ym1, ym2, y = f[i + 2], work[i + 1], work[i], work[i + 2]
        ri = r[i * ns:(i + 1) * ns]
        for j in range(ns):
            y[j] = ri[j] - fi[0, j] * ym1[j] - fi[1, j] * ym2[j]
        y[ns] = wdot(w, ri, ns) - fi[0, ns] * ym1[ns] - fi[1, ns] * ym2[ns]
    for i in range(nz - 1, -1, -1):
        fi, xp1, xp2, x = f[i + 2], work[i + 3], work[i + 4], work[i + 2]
        for j in range(lanes):
            x[j] = (x[j] - fi[3, j] * xp1[j] - fi[4, j] * xp2[j]) * fi[2, j]
        shift = (wdot(x, w, ns) - x[ns]) / wsum
        o = out[i * ns:(i + 1) * ns]
        for j in range(ns):
            o[j] = x[j] - shift


@jit
def _sweep_lanes(r, f, work, j0, j1):
    """The forward and backward sweeps of lanes ``j0 .. j1 - 1`` into ``work``'s rows ``2 .. nz + 1``: the
    right-hand sides of the classes read from ``r``, the cell-sum lane's from ``work`` (column ``ns``)."""
    nz, ns = f.shape[0] - 2, f.shape[2] - 1
    j1c = min(j1, ns)
    for i in range(nz):
        fi, ym1, ym2, y = f[i + 2], work[i + 1], work[i], work[i + 2]
        ri = r[i * ns:(i + 1) * ns]
        for j in range(j0, j1c):
            y[j] = ri[j] - fi[0, j] * ym1[j] - fi[1, j] * ym2[j]
        if j1 > ns:
            y[ns] = y[ns] - fi[0, ns] * ym1[ns] - fi[1, ns] * ym2[ns]
    for i in range(nz - 1, -1, -1):
        fi, xp1, xp2, x = f[i + 2], work[i + 3], work[i + 4], work[i + 2]
        for j in range(j0, j1):
            x[j] = (x[j] - fi[3, j] * xp1[j] - fi[4, j] * xp2[j]) * fi[2, j]


@parallel_jit
def solve_kernel_parallel(r, w, f, work, out, chunks):
    """:func:`solve_kernel` with the work split into ``chunks`` ranges for numba's threads: the cells'
    sums, the sweeps of each range of lanes, and the shifted rows are three passes, each split between
    the threads (the same operations on each entry)."""
    nz, lanes, ns, wsum = _prepare(w, f, work)
    for c in numba.prange(chunks):
        for i in range(c * nz // chunks, (c + 1) * nz // chunks):
            work[i + 2, ns] = wdot(w, r[i * ns:(i + 1) * ns], ns)
    for c in numba.prange(chunks):
        _sweep_lanes(r, f, work, c * lanes // chunks, (c + 1) * lanes // chunks)
    for c in numba.prange(chunks):
        for i in range(c * nz // chunks, (c + 1) * nz // chunks):
            x = work[i + 2]
            shift = (wdot(x, w, ns) - x[ns]) / wsum
            o = out[i * ns:(i + 1) * ns]
            for j in range(ns):
                o[j] = x[j] - shift
