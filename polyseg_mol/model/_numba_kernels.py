"""The right-hand side of eq. 3.2 as loops compiled by numba: the kernels.

The same arithmetic as the array-namespace reference
(:mod:`~polyseg_mol.model._operators`, :mod:`~polyseg_mol.model._limiters`,
:mod:`~polyseg_mol.model._terms`), operation for operation where the
reference's operation is elementwise, written as one pass over the faces:
each face's limited reconstruction, upwind choice, face means, velocity and
flux are computed from the four cells around it into work vectors of one
face's classes, and the divergence of the face below a cell is taken at
once, so no array of the faces' size is made.  Only the sums over classes,
which the reference forms by BLAS matrix products, may round differently:
they are summed in the order of OpenBLAS's x86-64 kernels (fused
multiply-adds, :mod:`~polyseg_mol.model._numba_primitives`), which reproduces most of them bit for bit
there, and the upwind split of the consistent flux, a discontinuous choice
where a face's mean equals a class's ``s / rho*``, splits alike.

Every number of a model is an argument (``C``, ``D``, the sizes, weights,
densities, the order of ``s / rho*``, the shear profile's face table, and
the codes of limiter, flux and profile), so one compiled kernel serves every
scene.  Compiled without ``fastmath`` (IEEE arithmetic, as numpy's) and with
numpy's error model (a division by zero gives ``inf`` or ``nan``, as in the
reference).  numba's disk cache (:data:`CACHE`) is keyed by this file's time
stamp only: a change of a constant read from another module (``R_CLIP``,
``TINY_FACE_MASS``, the codes) needs this file touched or the cache
cleared.

Importing this module imports numba; the package imports it only when a
model is first evaluated on the ``numba`` backend.
"""

from __future__ import annotations

import numba
import numpy as np

from ._numba_primitives import CACHE, _dot, _nanmax, _reconstruct, fma, inline, jit
from ._numba_setup import FLUX_CODES, SHEAR_CODES
from ._shear import Bagnold
from ._terms import TINY_FACE_MASS

__all__ = ["BAGNOLD", "CACHE", "CONSISTENT", "_reconstruct", "_split", "difference_quotient",
           "difference_quotient_parallel", "shu_osher_step", "tendency", "tendency_parallel"]

CONSISTENT = FLUX_CODES["consistent"]
BAGNOLD = SHEAR_CODES[Bagnold]


# -- the segregation flux (polyseg_mol.model._terms.Segregation) -------------------------------------


@jit
def _cell_moments_range(phi, i0, i1, ws, wr, cell_s, cell_r):
    """``sum_j w_j s_j phi_ij`` and ``sum_j w_j rho_j phi_ij`` (``wr = w`` without densities) of cells
    ``i0 .. i1 - 1``."""
    for i in range(i0, i1):
        row = phi[i]
        cell_s[i] = _dot(row, ws)
        cell_r[i] = _dot(row, wr)


@inline
def _split(minus, plus, kappa, order, wk0, wk1):
    """The first class (in the order of ``kappa``) that rises: ``Segregation._rising_consistently``.

    The moments of the split sum the classes' terms in the reference's order; the first sum over the
    classes, a matrix product there, accumulates with fused multiply-adds as BLAS does, so that a face
    whose mean equals a class's ``kappa`` (a tie between two consistent splits) splits alike.
    """
    ns = minus.size
    base0 = 0.0
    base1 = 0.0
    for k in range(ns):
        m = minus[order[k]]
        base0 = fma(m, wk0[k], base0)
        base1 = fma(m, wk1[k], base1)
    cum0 = 0.0
    cum1 = 0.0
    for k in range(ns):
        jk = order[k]
        diff = plus[jk] - minus[jk]
        st0 = diff * wk0[k]
        st1 = diff * wk1[k]
        cum0 += st0
        cum1 += st1
        if (base0 + cum0 - st0) - kappa[k] * (base1 + cum1 - st1) <= 0:
            return k
    return ns


@inline
def _compose(minus, plus, inverse, first, w, ws):
    """The consistent face composition into ``minus`` (class ``j`` from below where it is at or after the
    split ``first`` in the order of ``kappa``) and its moments ``(sum w phi_f, sum w s phi_f)``, summed as
    :func:`_dot` sums, in the same pass."""
    m = minus.size
    m1 = m & -4
    a0 = 0.0
    a1 = 0.0
    a2 = 0.0
    a3 = 0.0
    b0 = 0.0
    b1 = 0.0
    b2 = 0.0
    b3 = 0.0
    for k in range(0, m1, 4):
        c0 = minus[k] if inverse[k] >= first else plus[k]
        c1 = minus[k + 1] if inverse[k + 1] >= first else plus[k + 1]
        c2 = minus[k + 2] if inverse[k + 2] >= first else plus[k + 2]
        c3 = minus[k + 3] if inverse[k + 3] >= first else plus[k + 3]
        minus[k], minus[k + 1], minus[k + 2], minus[k + 3] = c0, c1, c2, c3
        a0 = fma(c0, w[k], a0)
        a1 = fma(c1, w[k + 1], a1)
        a2 = fma(c2, w[k + 2], a2)
        a3 = fma(c3, w[k + 3], a3)
        b0 = fma(c0, ws[k], b0)
        b1 = fma(c1, ws[k + 1], b1)
        b2 = fma(c2, ws[k + 2], b2)
        b3 = fma(c3, ws[k + 3], b3)
    for k in range(m1, m):
        minus[k] = minus[k] if inverse[k] >= first else plus[k]
    mf = (a0 + a2) + (a1 + a3)
    smf = (b0 + b2) + (b1 + b3)
    tail = m - m1
    if tail == 1:
        mf = fma(minus[m1], w[m1], mf)
        smf = fma(minus[m1], ws[m1], smf)
    elif tail == 2:
        mf = mf + fma(minus[m1], w[m1], minus[m1 + 1] * w[m1 + 1])
        smf = smf + fma(minus[m1], ws[m1], minus[m1 + 1] * ws[m1 + 1])
    elif tail == 3:
        mf = mf + fma(minus[m1 + 2], w[m1 + 2], fma(minus[m1], w[m1], minus[m1 + 1] * w[m1 + 1]))
        smf = smf + fma(minus[m1 + 2], ws[m1 + 2], fma(minus[m1], ws[m1], minus[m1 + 1] * ws[m1 + 1]))
    return mf, smf


@inline
def _segregation_face(phi, f, lim, flux_kind, shear, C, table, s, w, ws, wr, rho, has_rho, kappa, order,
                      inverse, wk0, wk1, cell_s, cell_r, minus, plus, vel, out, coef, has_diff):
    """The segregation flux of every class through face ``f`` (between cells ``f`` and ``f + 1``) into
    ``out`` (:meth:`~polyseg_mol.model._terms.Segregation.flux`), the diffusion flux ``coef (phi_{f+1} -
    phi_f)`` added where ``has_diff``; returns the face's largest ``|v|``.

    ``cell_s`` and ``cell_r`` hold the cells' size and density moments (the volume moment without
    densities); ``minus``, ``plus`` and ``vel`` are work vectors of the classes.
    """
    ns = phi.shape[1]
    _reconstruct(phi, f, lim, minus, plus)
    sbar_c = 0.5 * (cell_s[f] + cell_s[f + 1])
    rhobar_c = 0.5 * (cell_r[f] + cell_r[f + 1])
    sbar, rhobar = sbar_c, rhobar_c
    if flux_kind == CONSISTENT:  # the upwinded face composition, into minus, and its means
        mf, smf = _compose(minus, plus, inverse, _split(minus, plus, kappa, order, wk0, wk1), w, ws)
        rmf = _dot(minus, wr) if has_rho else mf
        if mf > TINY_FACE_MASS:
            sbar, rhobar = smf / mf, rmf / mf
    else:  # each class upwinded by the velocity of the cells' means
        fac = C * table[f] / sbar_c if shear == BAGNOLD else C
        if has_rho:
            for j in range(ns):
                minus[j] = minus[j] if fac * (s[j] / sbar_c - rho[j] / rhobar_c) > 0 else plus[j]
        else:
            for j in range(ns):
                minus[j] = minus[j] if fac * (s[j] / sbar_c - 1.0) > 0 else plus[j]
    fac = C * table[f] / sbar if shear == BAGNOLD else C
    g = f + 1
    if has_rho:
        if has_diff:
            for j in range(ns):
                vel[j] = fac * (s[j] / sbar - rho[j] / rhobar)
                out[j] = minus[j] * vel[j] + coef * (phi[g, j] - phi[f, j])
        else:
            for j in range(ns):
                vel[j] = fac * (s[j] / sbar - rho[j] / rhobar)
                out[j] = minus[j] * vel[j]
        vmax = 0.0
        for j in range(ns):
            vmax = _nanmax(abs(vel[j]), vmax)
        return vmax
    if has_diff:
        for j in range(ns):
            out[j] = minus[j] * (fac * (s[j] / sbar - 1.0)) + coef * (phi[g, j] - phi[f, j])
    else:
        for j in range(ns):
            out[j] = minus[j] * (fac * (s[j] / sbar - 1.0))
    # without densities v is monotonic in s, so the largest |v| is the smallest or the largest class's
    smallest, largest = order[0], order[ns - 1]
    return _nanmax(abs(fac * (s[smallest] / sbar - 1.0)), abs(fac * (s[largest] / sbar - 1.0)))


# -- the tendency --------------------------------------------------------------------------------------


@jit
def _cells(phi, i0, i1, out, codes, C, D, dz, table, s, w, ws, wr, rho, kappa, order, inverse, wk0, wk1,
           cell_s, cell_r, work):
    """The tendency of cells ``i0 .. i1 - 1`` into ``out``; returns the largest ``|v|`` of their faces.

    ``codes`` holds (limiter, flux, shear, has segregation, has diffusion, has densities); ``work``
    (5, ns) holds work vectors.  The flux through the face below cell ``i0`` is computed here too, so
    that ranges of cells are independent of each other.
    """
    nz, ns = phi.shape
    lim, flux_kind, shear = codes[0], codes[1], codes[2]
    has_seg, has_diff, has_rho = codes[3] != 0, codes[4] != 0, codes[5] != 0
    coef = -D / dz
    minus, plus, vel = work[2], work[3], work[4]
    p, c = 0, 1  # rows of work holding the fluxes of the face below (p) and above (c) the cell
    work[p, :] = 0.0  # the base's wall flux
    vmax = 0.0
    for i in range(max(i0 - 1, 0), i1):
        if i < nz - 1:  # face i, between cells i and i + 1
            if has_seg:
                vmax = _nanmax(_segregation_face(phi, i, lim, flux_kind, shear, C, table, s, w, ws, wr, rho,
                                                 has_rho, kappa, order, inverse, wk0, wk1, cell_s, cell_r,
                                                 minus, plus, vel, work[c], coef, has_diff), vmax)
            elif has_diff:
                for j in range(ns):
                    work[c, j] = coef * (phi[i + 1, j] - phi[i, j])
            else:
                work[c, :] = 0.0
        else:  # the surface's wall flux
            work[c, :] = 0.0
        if i >= i0:
            for j in range(ns):
                out[i, j] = -(work[c, j] - work[p, j]) / dz
        p, c = c, p
    return vmax


@jit
def tendency(phi, out, codes, C, D, dz, table, s, w, ws, wr, rho, kappa, order, inverse, wk0, wk1):
    """``dphi/dt`` of ``phi`` (nz, ns) into ``out`` (nz, ns); returns the largest ``|v|`` of the
    segregation velocity over the faces (0 without segregation), one pass over the faces.

    ``table`` is the shear profile's face table (any array for the uniform profile); ``s``, ``w``,
    ``ws = w s``, ``wr = w rho*`` (``w`` without densities) and ``rho`` (ones without densities) are per
    class; ``kappa``, ``order``, ``inverse``, ``wk0``, ``wk1`` are the segregation term's tables of the
    classes in the order of ``s / rho*``.
    """
    nz, ns = phi.shape
    cell_s = np.empty(nz)
    cell_r = np.empty(nz)
    if codes[3] != 0:
        _cell_moments_range(phi, 0, nz, ws, wr, cell_s, cell_r)
    return _cells(phi, 0, nz, out, codes, C, D, dz, table, s, w, ws, wr, rho, kappa, order, inverse, wk0, wk1,
                  cell_s, cell_r, np.empty((5, ns)))


@numba.njit(cache=CACHE, fastmath=False, error_model="numpy", parallel=True)
def tendency_parallel(phi, out, codes, C, D, dz, table, s, w, ws, wr, rho, kappa, order, inverse, wk0, wk1,
                      chunks):
    """:func:`tendency` with the cells split into ``chunks`` ranges for numba's threads (the same numbers:
    each face's flux is computed alike)."""
    nz, ns = phi.shape
    chunks = min(chunks, nz)
    cell_s = np.empty(nz)
    cell_r = np.empty(nz)
    if codes[3] != 0:
        for c in numba.prange(chunks):
            _cell_moments_range(phi, c * nz // chunks, (c + 1) * nz // chunks, ws, wr, cell_s, cell_r)
    vmaxes = np.zeros(chunks)
    for c in numba.prange(chunks):
        vmaxes[c] = _cells(phi, c * nz // chunks, (c + 1) * nz // chunks, out, codes, C, D, dz, table, s, w, ws,
                           wr, rho, kappa, order, inverse, wk0, wk1, cell_s, cell_r, np.empty((5, ns)))
    vmax = 0.0
    for c in range(chunks):
        vmax = _nanmax(vmaxes[c], vmax)
    return vmax


# -- the Jacobian-vector product of cvode-gmres (polyseg_mol.integrators.sundials._cvode_linear) ---------

#: the relative perturbation of the difference quotient, sqrt(eps)
ROOT_EPS = float(np.sqrt(np.finfo(np.float64).eps))


@jit
def _perturbation(yy, vv):
    """``sigma = sqrt(eps) (1 + |y|) / |v|`` from ``|y|^2`` and ``|v|^2`` (0 where ``v = 0``)."""
    return 0.0 if vv == 0.0 else ROOT_EPS * (1.0 + np.sqrt(yy)) / np.sqrt(vv)


@jit
def _squares(y, v, k0, k1):
    """``(sum y_k^2, sum v_k^2)`` over ``k0 .. k1 - 1``, each in four interleaved chains."""
    y0 = y1 = y2 = y3 = 0.0
    v0 = v1 = v2 = v3 = 0.0
    k = k0
    while k + 4 <= k1:
        y0 = fma(y[k], y[k], y0)
        y1 = fma(y[k + 1], y[k + 1], y1)
        y2 = fma(y[k + 2], y[k + 2], y2)
        y3 = fma(y[k + 3], y[k + 3], y3)
        v0 = fma(v[k], v[k], v0)
        v1 = fma(v[k + 1], v[k + 1], v1)
        v2 = fma(v[k + 2], v[k + 2], v2)
        v3 = fma(v[k + 3], v[k + 3], v3)
        k += 4
    for m in range(k, k1):
        y0 = fma(y[m], y[m], y0)
        v0 = fma(v[m], v[m], v0)
    return (y0 + y2) + (y1 + y3), (v0 + v2) + (v1 + v3)


@jit
def difference_quotient(y, fy, v, out, u, codes, C, D, dz, table, s, w, ws, wr, rho, kappa, order, inverse, wk0,
                        wk1):
    """``(f(y + sigma v) - fy) / sigma`` into ``out``, all flat, ``fy`` the tendency of ``y``, with
    ``sigma = sqrt(eps) (1 + |y|) / |v|`` (2-norms; ``out = 0`` where ``v = 0``), in one call with the
    tendency on the kernel; ``u`` is a work array of the state's size.  Returns ``sigma``."""
    ns = s.size
    nz = y.size // ns
    yy, vv = _squares(y, v, 0, y.size)
    sigma = _perturbation(yy, vv)
    if sigma == 0.0:
        out[:] = 0.0
        return sigma
    for k in range(y.size):
        u[k] = v[k] * sigma + y[k]
    tendency(u.reshape((nz, ns)), out.reshape((nz, ns)), codes, C, D, dz, table, s, w, ws, wr, rho, kappa, order,
             inverse, wk0, wk1)
    for k in range(y.size):
        out[k] = (out[k] - fy[k]) / sigma
    return sigma


@numba.njit(cache=CACHE, fastmath=False, error_model="numpy", parallel=True)
def difference_quotient_parallel(y, fy, v, out, u, codes, C, D, dz, table, s, w, ws, wr, rho, kappa, order,
                                 inverse, wk0, wk1, chunks):
    """:func:`difference_quotient` with the state's entries and the cells split into ``chunks`` ranges
    for numba's threads (:func:`tendency_parallel`); the norms sum the ranges' partial sums in order."""
    ns = s.size
    nz = y.size // ns
    n = y.size
    parts = np.zeros((chunks, 2))
    for c in numba.prange(chunks):
        parts[c, 0], parts[c, 1] = _squares(y, v, c * n // chunks, (c + 1) * n // chunks)
    yy = vv = 0.0
    for c in range(chunks):
        yy += parts[c, 0]
        vv += parts[c, 1]
    sigma = _perturbation(yy, vv)
    if sigma == 0.0:
        out[:] = 0.0
        return sigma
    for c in numba.prange(chunks):
        for k in range(c * n // chunks, (c + 1) * n // chunks):
            u[k] = v[k] * sigma + y[k]
    tendency_parallel(u.reshape((nz, ns)), out.reshape((nz, ns)), codes, C, D, dz, table, s, w, ws, wr, rho, kappa,
                      order, inverse, wk0, wk1, chunks)
    for c in numba.prange(chunks):
        for k in range(c * n // chunks, (c + 1) * n // chunks):
            out[k] = (out[k] - fy[k]) / sigma
    return sigma


# -- one step of the explicit schemes (polyseg_mol.integrators._tvd) -------------------------------------


@jit
def shu_osher_step(phi, dphi, dt, stages, out, dout, u, du, codes, C, D, dz, table, s, w, ws, wr, rho, kappa,
                   order, inverse, wk0, wk1):
    """One step of an explicit scheme in Shu-Osher form into ``out``, its tendency into ``dout``; returns
    the largest ``|v|`` of that tendency (as :func:`tendency`) and the smallest and largest entry of
    ``out`` (both NaN where an entry is not finite).

    The first stage is ``u = phi + dt dphi`` (``dphi`` the tendency of ``phi``); each row ``(a, b)`` of
    ``stages`` then makes ``u = a phi + b (u + dt L(u))``, the last one into ``out``: the numpy
    expressions' operations in their order, with the stages' tendencies on the kernel, in one call.
    ``u`` and ``du`` are work arrays of the state's shape; ``dout`` may be ``dphi`` (read before it is
    written), ``out`` none of the others.
    """
    nz, ns = phi.shape
    n = stages.shape[0]
    first = out if n == 0 else u
    for i in range(nz):
        for j in range(ns):
            first[i, j] = phi[i, j] + dt * dphi[i, j]
    for k in range(n):
        tendency(u, du, codes, C, D, dz, table, s, w, ws, wr, rho, kappa, order, inverse, wk0, wk1)
        a, b = stages[k, 0], stages[k, 1]
        target = out if k == n - 1 else u
        for i in range(nz):
            for j in range(ns):
                target[i, j] = a * phi[i, j] + b * (u[i, j] + dt * du[i, j])
    lo = hi = out[0, 0]
    finite = True
    for i in range(nz):
        for j in range(ns):
            x = out[i, j]
            finite = finite and x - x == 0.0  # False for NaN and either infinity
            lo = min(lo, x)
            hi = max(hi, x)
    if not finite:
        lo = hi = np.nan
    return tendency(out, dout, codes, C, D, dz, table, s, w, ws, wr, rho, kappa, order, inverse, wk0, wk1), lo, hi
