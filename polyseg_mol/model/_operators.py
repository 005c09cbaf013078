"""Finite-volume primitives of eq. 3.2: limited reconstruction, divergence, prefix sums.

Every function is pure and written against an array namespace ``xp`` (numpy
or jax.numpy): no in-place writes and no Python loops over cells, so the one
right-hand side runs on both.  Arrays ``phi`` have shape ``(nz, ns)``; face
arrays have shape ``(nz - 1, ns)`` for the interior faces, the walls carrying
no flux (eq. 4.2).  The physics that uses them is in :mod:`polyseg_mol.model._terms`.
"""

from __future__ import annotations

R_CLIP = 1e12  # |r| beyond which every limiter is on its plateau


def limited_increment(num, den, limiter, xp):
    """``psi(num / den) * den / 2``, zero where ``den == 0``, without dividing by zero."""
    safe = xp.where(den == 0, 1.0, den)
    bound = R_CLIP * xp.abs(safe)
    r = xp.clip(num, -bound, bound) / safe
    return 0.5 * limiter(r, xp) * den


def reconstruct(phi, limiter, xp):
    """Limited upwind face values at the interior faces.

    Returns ``(phi_minus, phi_plus)``: the value extrapolated from the cell
    below the face (upwind for rising grains) and from the cell above
    (upwind for sinking grains).  Beyond the walls the state is continued by
    its edge values, so reconstructions next to a wall are first order.
    """
    padded = xp.concatenate([phi[:1], phi, phi[-1:]], axis=0)
    d = padded[1:] - padded[:-1]
    minus = phi[:-1] + limited_increment(d[:-2], d[1:-1], limiter, xp)
    plus = phi[1:] - limited_increment(d[2:], d[1:-1], limiter, xp)
    return minus, plus


def divergence(interior_flux, dz, xp):
    """``-(F_{i+1/2} - F_{i-1/2}) / dz`` with zero flux through both walls."""
    wall = xp.zeros((1,) + tuple(interior_flux.shape[1:]))
    full = xp.concatenate([wall, interior_flux, wall], axis=0)
    return -(full[1:] - full[:-1]) / dz


#: Cumulative sums along the last axis, by array namespace; a backend whose
#: ``cumsum`` is slow registers a faster one (see :func:`polyseg_mol.model._jax.jax_modules`).
PREFIX_SUMS: dict = {}


def prefix_sum(a, xp):
    """Cumulative sum of ``a`` along its last axis, by the namespace's registered method."""
    method = PREFIX_SUMS.get(xp)
    return xp.cumsum(a, axis=-1) if method is None else method(a)
