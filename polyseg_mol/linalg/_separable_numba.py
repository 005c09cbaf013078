"""``J_sep`` of the preconditioner by coloured one-sided differences, as one pass compiled by numba.

The same differences as the numpy set-up of
:class:`~polyseg_mol.linalg._preconditioner.SeparablePreconditioner`: the state
``y + h seed_c`` perturbs every cell of colour ``c`` (``i % (2r + 1) == c``),
the face fluxes with the coupling between sizes frozen at ``y`` (the
velocity of ``y``'s face means) are differenced, ``(F(y + h seed_c) -
F(y)) / h``, and their divergence is taken afterwards.  A face reads four
cells, so only the colours among them change its flux; the pass computes,
face by face, the face composition of ``y`` and of each perturbed stencil
with the RHS kernel's reconstruction and upwind split
(:mod:`polyseg_mol.model._numba_kernels`), and writes each cell's bands
from the differences at its two faces.  No array of the state's size is
made.

numba's disk cache checks this file's time stamp only: an edit to the
RHS kernel's module alone leaves a stale compiled set-up in the cache
(clearing that cache, or touching this file, rebuilds it).

Its values equal the numpy set-up's to round-off: every elementwise
operation is the reference's, only the sums over classes (the moments)
may round differently, and a difference quotient divides those by ``h``.
"""

from __future__ import annotations

import numba
import numpy as np

from ..model._numba_kernels import BAGNOLD, CACHE, CONSISTENT, _reconstruct, _split
from ..model._terms import TINY_FACE_MASS

jit = numba.njit(cache=CACHE, fastmath=False, error_model="numpy")


@jit
def _composition(loc, f, lim, flux_kind, shear, C, table, s, ws, wr, has_rho, rho, kappa, order, inverse, wk0,
                 wk1, minus, plus):
    """The upwinded face composition (into ``minus``) of the four stencil rows ``loc`` of face ``f``:
    :meth:`~polyseg_mol.model._terms.Segregation.composition` at one face; returns the cells' mean
    size and density ``(sbar_c, rhobar_c)`` (the volume moment for the density without densities)."""
    ns = loc.shape[1]
    _reconstruct(loc, 1, lim, minus, plus)
    sm0 = 0.0
    sm1 = 0.0
    rm0 = 0.0
    rm1 = 0.0
    for j in range(ns):
        sm0 += loc[1, j] * ws[j]
        sm1 += loc[2, j] * ws[j]
        rm0 += loc[1, j] * wr[j]
        rm1 += loc[2, j] * wr[j]
    sbar_c = 0.5 * (sm0 + sm1)
    rhobar_c = 0.5 * (rm0 + rm1)
    if flux_kind == CONSISTENT:
        first = _split(minus, plus, kappa, order, wk0, wk1)
        for j in range(ns):
            minus[j] = minus[j] if inverse[j] >= first else plus[j]
    else:
        fac = C * table[f] / sbar_c if shear == BAGNOLD else C
        for j in range(ns):
            rel = s[j] / sbar_c - (rho[j] / rhobar_c if has_rho else 1.0)
            minus[j] = minus[j] if fac * rel > 0 else plus[j]
    return sbar_c, rhobar_c


@jit
def _velocity(phi_f, sbar_c, rhobar_c, f, flux_kind, shear, C, table, s, w, ws, wr, has_rho, rho, vel):
    """The segregation velocity at face ``f`` of the face composition ``phi_f`` (into ``vel``):
    :meth:`~polyseg_mol.model._terms.Segregation.means` and ``velocity``."""
    ns = phi_f.size
    sbar, rhobar = sbar_c, rhobar_c
    if flux_kind == CONSISTENT:
        mf = 0.0
        smf = 0.0
        rmf = 0.0
        for j in range(ns):
            mf += phi_f[j] * w[j]
            smf += phi_f[j] * ws[j]
            rmf += phi_f[j] * wr[j]
        if mf > TINY_FACE_MASS:
            sbar, rhobar = smf / mf, rmf / mf
    fac = C * table[f] / sbar if shear == BAGNOLD else C
    for j in range(ns):
        vel[j] = fac * (s[j] / sbar - (rho[j] / rhobar if has_rho else 1.0))


@jit
def separable_bands(phi, h, radius, bands, codes, C, D, dz, table, s, w, ws, wr, rho, kappa, order, inverse,
                    wk0, wk1):
    """Write ``J_sep`` of the state ``phi`` (nz, ns) into ``bands[:, :, :ns]`` (``bands[d + 2, i, j]`` =
    ``J_sep[(i, j), (i + d, j)]``), by differences of step ``h``; ``radius`` is the model's stencil
    radius, the colours ``2 radius + 1``.  The other arguments are the RHS kernel's
    (:class:`~polyseg_mol.model._numba.NumbaRHS`)."""
    nz, ns = phi.shape
    period = 2 * radius + 1
    lim, flux_kind, shear = codes[0], codes[1], codes[2]
    has_seg, has_diff, has_rho = codes[3] != 0, codes[4] != 0, codes[5] != 0
    coef = -D / dz
    minus, plus, vel, base = np.empty(ns), np.empty(ns), np.empty(ns), np.empty(ns)
    loc = np.empty((4, ns))
    prev, cur = np.zeros((period, ns)), np.zeros((period, ns))  # flux differences per colour, faces i - 1, i
    cells = np.empty(4, np.int64)
    for i in range(nz):
        cur[:] = 0.0
        if i < nz - 1:  # face i, between cells i and i + 1; the surface's wall flux is 0
            f = i
            cells[0], cells[1], cells[2], cells[3] = max(f - 1, 0), f, f + 1, min(f + 2, nz - 1)
            for c in range(-1, period):  # -1: y itself, the base of the differences
                touched = c < 0
                for m in range(4):
                    touched = touched or cells[m] % period == c
                if not touched:
                    continue
                for m in range(4):  # the stencil of y + h seed_c
                    row, dest = phi[cells[m]], loc[m]
                    step = h if cells[m] % period == c else 0.0
                    for j in range(ns):
                        dest[j] = row[j] + step
                d = base if c < 0 else cur[c]
                if has_seg:
                    sbar_c, rhobar_c = _composition(loc, f, lim, flux_kind, shear, C, table, s, ws, wr, has_rho,
                                                    rho, kappa, order, inverse, wk0, wk1, minus, plus)
                    if c < 0:  # the velocity frozen at y
                        _velocity(minus, sbar_c, rhobar_c, f, flux_kind, shear, C, table, s, w, ws, wr, has_rho,
                                  rho, vel)
                    for j in range(ns):
                        d[j] = minus[j] * vel[j]
                else:
                    d[:] = 0.0
                if has_diff:
                    for j in range(ns):
                        d[j] = d[j] + coef * (loc[2, j] - loc[1, j])
                if c >= 0:
                    for j in range(ns):
                        d[j] = (d[j] - base[j]) / h
        for dd in range(-radius, radius + 1):
            k = i + dd
            if 0 <= k < nz:
                up, lo, out = cur[k % period], prev[k % period], bands[dd + 2, i]
                for j in range(ns):
                    out[j] = -(up[j] - lo[j]) / dz
        prev, cur = cur, prev
