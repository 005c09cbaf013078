"""Manufactured solutions: a chosen smooth ``phi_e(z, s, t)`` made exact by a source and wall fluxes.

A solution of the library keeps the partition of unity by construction,
``phi_j = exp(theta_j) / sum_k w_k exp(theta_k)``, with logits
``theta_j = sigma_j h(z, t)`` in the classes' centred sizes
``sigma_j = (s_j - mean s) / (max s - min s)``:

- ``"rocking"``: ``h = 2 cos(pi z) cos(2 t)``, the mixture rocking between
  normal and inverse grading;
- ``"drift"``: ``h = 3 (z - 1/2) - sin(pi z + t)``, with a gradient at both
  walls, so that the diffusive wall fluxes do not vanish;
- ``"breathing"``: ``h = 2 sin(2 t)``, uniform in height: every limiter
  reconstructs it exactly, so a run's error is its time-stepping error alone.

Its continuous flux ``F`` is the sum of the model's terms' declared
:meth:`~polyseg_mol.model._term.Term.continuous_flux` (``phi v - D dphi/dz``
for segregation and diffusion, ``v`` the velocity of eq. 3.2 under the
scene's profile) of ``phi_e`` and its slope, which JAX differentiates.  A
model with a term that declares no continuous flux has no manufactured
solution: :meth:`Forcing.of` refuses it.  The finite-
volume equation of the cell averages is exact for ``phi_e`` when each cell
gets the source

    S_i(t) = d/dt avg_i phi_e + (F(z_{i+1/2}) - F(z_{i-1/2})) / dz

and the walls carry ``F(0, t)`` and ``F(1, t)`` instead of no flux.  Cell
averages are 8-point Gauss-Legendre sums per cell (exact to round-off for
these entire functions on cells of ``dz <= 0.1``).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from ..errors import SceneError

GAUSS_POINTS = 8


def _centred_sizes(s, xp):
    span = float(np.max(s) - np.min(s))
    return xp.zeros_like(s) if span == 0 else (s - float(np.mean(s))) / span


def _logit_rocking(z, t, xp):
    return 2.0 * xp.cos(math.pi * z) * xp.cos(2.0 * t)


def _logit_drift(z, t, xp):
    return 3.0 * (z - 0.5) - xp.sin(math.pi * z + t)


def _logit_breathing(z, t, xp):
    return 2.0 * xp.sin(2.0 * t) * xp.ones_like(z)


#: name -> height-time profile ``h(z, t)`` of the logits
SOLUTIONS = {"rocking": _logit_rocking, "drift": _logit_drift, "breathing": _logit_breathing}


def softmax_profile(h):
    """``phi(z, t, s, w, xp)`` with logits ``sigma_j h(z, t)``, normalised to ``sum_j w_j phi_j = 1``."""
    def phi(z, t, s, w, xp):
        theta = h(z, t, xp)[..., None] * _centred_sizes(s, xp)
        theta = theta - xp.max(theta, axis=-1, keepdims=True)
        e = xp.exp(theta)
        return e / (e @ w)[..., None]

    return phi


def solution_averages(name, nz, s, w, t, xp=np):
    """Exact cell averages over ``nz`` cells of the library solution ``name`` at time ``t``, (nz, ns)."""
    nodes, weights = np.polynomial.legendre.leggauss(GAUSS_POINTS)
    dz = 1.0 / nz
    z = (np.arange(nz)[:, None] + 0.5 * (nodes + 1.0)) * dz
    s, w = np.asarray(s), np.asarray(w)
    return xp.tensordot(solution_function(name)(xp.asarray(z), t, s, w, xp), 0.5 * weights, axes=([1], [0]))


@dataclass(frozen=True)
class Forcing:
    """The source and wall fluxes that make a manufactured solution exact on ``nz`` cells.

    Value-equal and hashable (a field of :class:`~polyseg_mol.Model`).

    Attributes
    ----------
    name : str
        The library solution (:data:`SOLUTIONS`).
    nz : int
    s, w : tuple of float
        The classes' sizes and weights.
    terms : tuple of Term
        The model's terms, whose continuous fluxes the source balances.
    """

    name: str
    nz: int
    s: tuple[float, ...]
    w: tuple[float, ...]
    terms: tuple = ()

    @classmethod
    def of(cls, name: str, sizes, nz: int, terms) -> Forcing:
        """The forcing of solution ``name`` for a model of ``terms`` on ``nz`` cells.

        Raises
        ------
        SceneError
            If a term declares no continuous flux (:attr:`~polyseg_mol.model._term.Term.manufactured`).
        """
        for term in terms:
            if not term.manufactured:
                raise SceneError(f"verification.manufactured: the term {term.name!r} declares no continuous "
                                 "flux (Term.manufactured is false), so no source can make a manufactured "
                                 "solution exact for it; remove the term or the manufactured solution")
        return cls(name=name, nz=nz, s=tuple(sizes.sizes), w=tuple(sizes.weights), terms=tuple(terms))

    @property
    def solution(self):
        return solution_function(self.name)

    def cell_averages(self, t, xp=np):
        """Exact cell averages of ``phi_e`` at time ``t``, shape (nz, ns)."""
        return solution_averages(self.name, self.nz, self.s, self.w, t, xp)

    def continuous_flux(self, z, t, jax, jnp):
        """The summed term fluxes of ``phi_e`` at heights ``z`` (shape (n,)) and time ``t``, (n, ns)."""
        s, w = np.asarray(self.s), np.asarray(self.w)
        phi_of_z = lambda zz: self.solution(zz, t, s, w, jnp)  # noqa: E731
        phi, dphi_dz = jax.jvp(phi_of_z, (z,), (jnp.ones_like(z),))
        fluxes = [term.continuous_flux(phi, dphi_dz, z, jnp) for term in self.terms]
        return sum(fluxes[1:], fluxes[0]) if fluxes else jnp.zeros_like(phi)

    def source_and_walls(self, t):
        """``(S, F_walls)``: the cell sources (nz, ns) and the fluxes through z = 0 and 1 (2, ns)."""
        source, walls = _compiled(self)(float(t))
        return np.asarray(source), np.asarray(walls)

    def volume_change(self, t) -> np.ndarray:
        """``int_0^t`` of the sources plus the net wall inflow, per class, shape (len(t), ns).

        By the construction of the source this integral is exactly the change
        of ``int phi_e dz``, which is how it is evaluated (no quadrature in t).
        """
        initial = self.cell_averages(0.0).mean(axis=0)
        return np.stack([self.cell_averages(float(ti)).mean(axis=0) - initial for ti in np.atleast_1d(t)])

    def tendency(self, t) -> np.ndarray:
        """What the source and the wall fluxes add to ``dphi/dt`` at time ``t``, (nz, ns)."""
        source, walls = self.source_and_walls(t)
        out = source.copy()
        out[0] += walls[0] * self.nz
        out[-1] -= walls[1] * self.nz
        return out


@functools.lru_cache(maxsize=32)
def _compiled(forcing: Forcing):
    """The jitted ``t -> (S, F_walls)`` of ``forcing``, one per value (models differing only in
    their limiter share it)."""
    from ..model._jax import jax_modules

    jax, jnp = jax_modules()
    faces = jnp.linspace(0.0, 1.0, forcing.nz + 1)

    def source_and_walls(t):
        averages = lambda tt: forcing.cell_averages(tt, jnp)  # noqa: E731
        d_dt = jax.jvp(averages, (t,), (jnp.ones_like(t),))[1]
        flux = forcing.continuous_flux(faces, t, jax, jnp)
        return d_dt + (flux[1:] - flux[:-1]) * forcing.nz, flux[jnp.array([0, -1])]

    return jax.jit(source_and_walls)


@functools.cache
def solution_function(name):
    """``phi_e(z, t, s, w, xp)`` of the library solution ``name``."""
    return softmax_profile(SOLUTIONS[name])
