"""The face primitives of the compiled RHS (:mod:`polyseg_mol.model._numba_kernels`): sums, limiters,
the limited reconstruction.

Each is the elementwise arithmetic of its array-namespace reference
(:mod:`~polyseg_mol.model._operators`, :mod:`~polyseg_mol.model._limiters`),
on one face's classes.  The sums over classes follow OpenBLAS's x86-64
kernels (fused multiply-adds), which the reference's matrix products call.
numba's disk cache keys a kernel by its own file's time stamp: an edit here
needs :mod:`~polyseg_mol.model._numba_kernels` touched (or the cache
cleared), since the kernels there hold these functions inlined.
"""

from __future__ import annotations

import numba
from numba import types
from numba.extending import intrinsic

from ._numba_setup import disk_cache
from ._operators import R_CLIP

#: whether the kernels are kept in numba's on-disk cache (:func:`polyseg_mol.model._numba.disk_cache`)
CACHE = disk_cache()

jit = numba.njit(cache=CACHE, fastmath=False, error_model="numpy")
inline = numba.njit(cache=CACHE, fastmath=False, error_model="numpy", inline="always")


@intrinsic
def fma(typingctx, a, b, c):
    """``a * b + c`` rounded once (LLVM's ``fma``), as BLAS products accumulate on machines with FMA."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        return builder.fma(*args)

    return sig, codegen


@jit
def _dot(a, x):
    """``sum_k a_k x_k`` in four interleaved fused multiply-add chains, as OpenBLAS's ``dgemv`` kernel for
    x86-64 (Haswell and later) sums the reference's matrix-vector products; a remainder of one to three
    terms is added last."""
    m = a.size
    m1 = m & -4
    a0 = 0.0
    a1 = 0.0
    a2 = 0.0
    a3 = 0.0
    for k in range(0, m1, 4):
        a0 = fma(a[k], x[k], a0)
        a1 = fma(a[k + 1], x[k + 1], a1)
        a2 = fma(a[k + 2], x[k + 2], a2)
        a3 = fma(a[k + 3], x[k + 3], a3)
    y = (a0 + a2) + (a1 + a3)
    tail = m - m1
    if tail == 1:
        y = fma(a[m1], x[m1], y)
    elif tail == 2:
        y = y + fma(a[m1], x[m1], a[m1 + 1] * x[m1 + 1])
    elif tail == 3:
        y = y + fma(a[m1 + 2], x[m1 + 2], fma(a[m1], x[m1], a[m1 + 1] * x[m1 + 1]))
    return y


@jit
def _nanmax(a, b):
    """``max(a, b)`` propagating NaN as ``np.max`` does."""
    if a > b or a != a:
        return a
    return b


@jit
def _max(a, b):
    """``np.maximum`` of two floats that are not NaN (a NaN state stays NaN through ``phi`` itself)."""
    return a if a > b else b


@jit
def _min(a, b):
    """``np.minimum`` of two floats that are not NaN."""
    return a if a < b else b


# -- the limiters (polyseg_mol.model._limiters), one small function each ---------------------------


@jit
def _superbee(r):
    return _max(0.0, _max(_min(2.0 * r, 1.0), _min(r, 2.0)))


@jit
def _minmod(r):
    return _max(0.0, _min(r, 1.0))


@jit
def _vanleer(r):
    a = abs(r)
    return (r + a) / (1.0 + a)


@jit
def _mc(r):
    return _max(0.0, _min(_min(2.0 * r, 0.5 * (1.0 + r)), 2.0))


@jit
def _koren(r):
    return _max(0.0, _min(_min(2.0 * r, (1.0 + 2.0 * r) / 3.0), 2.0))


@jit
def _vanalbada(r):
    rp = _max(r, 0.0)
    return (rp * rp + rp) / (rp * rp + 1.0)


@jit
def _ratio(num, den):
    """``r = num / den``, clipped to ``|r| <= R_CLIP`` and 0 where ``den == 0``
    (:func:`~polyseg_mol.model._operators.limited_increment`)."""
    safe = 1.0 if den == 0 else den
    bound = R_CLIP * abs(safe)
    return _min(_max(num, -bound), bound) / safe


@inline
def _reconstruct(phi, f, code, minus, plus):
    """The limited values at face ``f`` from below (``minus``) and above (``plus``), the state continued by
    its edge values beyond the walls: :func:`~polyseg_mol.model._operators.reconstruct`.

    One loop per limiter (codes of :data:`polyseg_mol.model._numba.LIMITER_CODES`), each simple enough
    for the compiler to vectorise; the increment is ``psi(r) * den / 2``.
    """
    nz, ns = phi.shape
    lo, hi = max(f - 1, 0), min(f + 2, nz - 1)
    g = f + 1
    if code == 0:
        for j in range(ns):
            d = phi[g, j] - phi[f, j]
            minus[j] = phi[f, j] + 0.5 * _superbee(_ratio(phi[f, j] - phi[lo, j], d)) * d
            plus[j] = phi[g, j] - 0.5 * _superbee(_ratio(phi[hi, j] - phi[g, j], d)) * d
    elif code == 1:
        for j in range(ns):
            d = phi[g, j] - phi[f, j]
            minus[j] = phi[f, j] + 0.5 * _minmod(_ratio(phi[f, j] - phi[lo, j], d)) * d
            plus[j] = phi[g, j] - 0.5 * _minmod(_ratio(phi[hi, j] - phi[g, j], d)) * d
    elif code == 2:
        for j in range(ns):
            d = phi[g, j] - phi[f, j]
            minus[j] = phi[f, j] + 0.5 * _vanleer(_ratio(phi[f, j] - phi[lo, j], d)) * d
            plus[j] = phi[g, j] - 0.5 * _vanleer(_ratio(phi[hi, j] - phi[g, j], d)) * d
    elif code == 3:
        for j in range(ns):
            d = phi[g, j] - phi[f, j]
            minus[j] = phi[f, j] + 0.5 * _mc(_ratio(phi[f, j] - phi[lo, j], d)) * d
            plus[j] = phi[g, j] - 0.5 * _mc(_ratio(phi[hi, j] - phi[g, j], d)) * d
    elif code == 4:
        for j in range(ns):
            d = phi[g, j] - phi[f, j]
            minus[j] = phi[f, j] + 0.5 * _koren(_ratio(phi[f, j] - phi[lo, j], d)) * d
            plus[j] = phi[g, j] - 0.5 * _koren(_ratio(phi[hi, j] - phi[g, j], d)) * d
    elif code == 5:
        for j in range(ns):
            d = phi[g, j] - phi[f, j]
            minus[j] = phi[f, j] + 0.5 * _vanalbada(_ratio(phi[f, j] - phi[lo, j], d)) * d
            plus[j] = phi[g, j] - 0.5 * _vanalbada(_ratio(phi[hi, j] - phi[g, j], d)) * d
    else:  # upwind: psi = 0
        for j in range(ns):
            d = phi[g, j] - phi[f, j]
            minus[j] = phi[f, j] + 0.5 * 0.0 * d
            plus[j] = phi[g, j] - 0.5 * 0.0 * d
