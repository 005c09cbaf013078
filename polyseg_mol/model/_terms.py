"""The physics terms of eq. 3.2, each in flux form at the interior faces.

A :class:`~polyseg_mol.Model` holds a tuple of terms; its tendency is the
divergence of the sum of their fluxes.  Everything that integrates the model
reads the terms: the explicit step bound sums their :meth:`Term.flux_and_rate`
rates, the Jacobian structure takes the largest :attr:`Term.radius` and
whether any term :attr:`Term.couples_sizes`, the IMEX split puts the
:attr:`Term.linear` terms on the implicit side, the DAE form carries the face
means of the size-coupling term as unknowns, and the GMRES preconditioner
differentiates :meth:`Term.decoupled_flux`.  Adding a term is one subclass of
:class:`~polyseg_mol.model._term.Term` (the contract and the table of terms).

Face flux of the segregation term
---------------------------------
The segregation velocity of class ``j`` at a face is (eqs. 2.21, 3.1)

    v_j = C sqrt(1 - z) / sbar (s_j / sbar - rho_j / rhobar).

Its sign picks the upwind limited reconstruction of ``phi_j``.  With the
``paper`` flux, ``sbar`` and ``rhobar`` are the means of the two adjacent
cells and each size is upwinded on its own; the sizes' fluxes then no longer
sum to zero and the partition of unity drifts.  The ``consistent`` flux
recomputes ``sbar`` and ``rhobar`` from the upwinded face composition itself,
``sbar_f = sum w s phi_f / sum w phi_f``, which makes
``sum_j w_j phi_f,j v_j = 0`` at every face to round-off.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import numpy as np

from ._grid import Grid, SizeClasses
from ._limiters import get_limiter
from ._operators import prefix_sum, reconstruct
from ._shear import Bagnold, ShearProfile
from ._term import TERMS, Term, build_terms

__all__ = ["TERMS", "TINY_FACE_MASS", "Diffusion", "Segregation", "Term", "build_terms"]

TINY_FACE_MASS = 1e-300


@dataclass(frozen=True)
class Segregation(Term):
    """Limited upwind segregation flux ``C phi (gammadot/K) (s/sbar - rho*/rhobar)``, with
    ``gammadot/K = sqrt(1-z)/sbar`` (Bagnold, eq. 3.2) or 1 (uniform shear).

    Attributes
    ----------
    grid, sizes
    C : float
        Segregation rate.
    density : tuple of float or None
        Intrinsic density per class; None when all are equal (no buoyancy).
    limiter : str
    flux_kind : {"consistent", "paper"}
    shear : {"bagnold", "uniform"}
        Shear-rate profile: the velocity's factor ``gammadot / K`` is
        ``sqrt(1 - z) / sbar`` or 1 (:mod:`polyseg_mol.model._shear`).
    """

    grid: Grid
    sizes: SizeClasses
    C: float
    density: tuple[float, ...] | None
    limiter: str
    flux_kind: str
    shear: ShearProfile = Bagnold()

    name = "segregation"
    slot = False
    manufactured = True
    steady_closed_form = True
    carries_means = True
    couples_sizes = True
    linear = False

    @classmethod
    def from_physics(cls, physics, grid) -> Segregation | None:
        """Segregation when ``C > 0`` and the classes differ in size or density."""
        if not physics.segregates:
            return None
        return cls(grid=grid, sizes=physics.sizes, C=physics.C, density=physics.density,
                   limiter=physics.limiter, flux_kind=physics.flux, shear=physics.shear)

    @property
    def radius(self) -> int:
        return 1 if self.limiter == "upwind" else 2

    @property
    def reconstruction(self) -> str:
        return self.limiter

    @property
    def n_means(self) -> int:
        """Face means the velocity reads: ``sbar_f``, and ``rhobar_f`` with densities."""
        return 1 if self.density is None else 2

    # -- static tables ---------------------------------------------------------
    @functools.cached_property
    def limiter_fn(self):
        return get_limiter(self.limiter)

    @functools.cached_property
    def rho(self) -> np.ndarray | None:
        return None if self.density is None else np.asarray(self.density, dtype=float)

    @functools.cached_property
    def depth(self):
        """The shear profile's table of the nz - 1 interior faces (``sqrt(1 - z)`` for Bagnold's)."""
        return self.shear.face_table(self.grid.faces[1:-1])

    @functools.cached_property
    def _kappa_tables(self):
        """Order, values, inverse order, sortedness and weights of ``kappa = s / rho*``."""
        s = self.sizes.s
        return self._kappa_values(np.argsort(s if self.rho is None else s / self.rho, kind="stable"), np)

    def _kappa_values(self, order, xp):
        """:attr:`_kappa_tables` for the given order of the classes by ``kappa``."""
        s, w, rho = self.sizes.s, self.sizes.w, self.rho
        key = s if rho is None else s / rho
        weights = xp.stack([w * s, w if rho is None else w * rho])[:, order]
        if xp is np:
            weights = np.ascontiguousarray(weights)  # C order: the broadcasts below run along rows
        return (order, key[order], np.argsort(order, kind="stable"),
                bool(np.all(order == np.arange(self.sizes.ns))), weights)

    # -- programs with the parameters as arguments -----------------------------
    def structure(self) -> tuple:
        return ("Segregation", self.limiter, self.flux_kind, self.shear, self.density is None,
                tuple(self._kappa_tables[0].tolist()))

    def parameters(self) -> dict:
        return {"C": np.float64(self.C)} | ({} if self.rho is None else {"rho": self.rho})

    def bind(self, values, sizes, xp) -> Segregation:
        bound = dataclasses.replace(self, sizes=sizes, C=values["C"])
        bound.__dict__["rho"] = values.get("rho")  # the cached properties' slots
        bound.__dict__["_kappa_tables"] = bound._kappa_values(self._kappa_tables[0], xp)
        return bound

    # -- the flux --------------------------------------------------------------
    def moments(self, phi, xp):
        """Volume, size and density moments ``sum_j w_j phi_j (1, s_j, rho_j)``.

        Without a density term the density moment is returned as the volume
        moment, so that ``rhobar / rho*`` cancels to the exact 1 of eq. 3.2.
        """
        w = self.sizes.w
        m = phi @ w
        sm = phi @ (w * self.sizes.s)
        rm = phi @ (w * self.rho) if self.rho is not None else m
        return m, sm, rm

    def velocity(self, sbar_f, rhobar_f, xp):
        """Segregation velocity of every class at the interior faces, (nz - 1, ns)."""
        rel = self.sizes.s / sbar_f[:, None]
        if self.rho is not None:
            rel = rel - self.rho / rhobar_f[:, None]
        else:
            rel = rel - 1.0
        return self.shear.scaled_factor(self.C, self.depth, sbar_f, xp) * rel

    def _rising_consistently(self, minus, plus, xp):
        """Which classes rise through each face, consistently with the face mean.

        Class ``j`` rises when ``kappa_j = s_j / rho_j`` exceeds the face's
        ``kappa_f = sbar_f / rhobar_f``, and ``kappa_f`` is the mean of ``kappa``
        over the face composition, which itself takes rising classes from below
        (``minus``) and sinking ones from above (``plus``).  With classes sorted
        by ``kappa``, a split ``J`` (classes ``< J`` sink) is consistent when
        ``kappa_f`` lies in ``[kappa_{J-1}, kappa_J]``; ``N(J) - kappa M(J)`` is
        continuous and decreasing along the splits, so the first ``J`` with
        ``N(J) <= kappa_J M(J)`` is consistent.  Every class is then upwinded in
        the direction of its own final velocity, which keeps ``phi >= 0``.
        """
        order, kappa, inverse, sorted_already, weights = self._kappa_tables
        ns = self.sizes.ns
        mi, pl = (minus, plus) if sorted_already else (minus[:, order], plus[:, order])
        # N(J), M(J): classes k < J taken from above (plus), k >= J from below (minus), as
        # sum_k minus_k + sum_{k<J} (plus_k - minus_k): one prefix sum for both moments
        step = (pl - mi)[None] * weights[:, None, :]
        moments = (mi @ weights.T).T[:, :, None] + prefix_sum(step, xp) - step
        consistent = moments[0] - kappa * moments[1] <= 0
        first = xp.where(xp.any(consistent, axis=1), xp.argmax(consistent, axis=1), ns)
        rising_sorted = xp.arange(ns)[None, :] >= first[:, None]
        return rising_sorted if sorted_already else rising_sorted[:, inverse]

    def composition(self, phi, xp):
        """Upwinded limited face values and the cell-averaged face means.

        Returns ``(phi_f, sbar_c, rhobar_c)``.  ``phi_f`` (nz - 1, ns) takes each
        class from the side its velocity points away from: with the ``paper``
        flux that velocity uses the cell-averaged means ``sbar_c``, ``rhobar_c``
        of the two adjacent cells; with the ``consistent`` flux it uses the means
        of the face composition itself.  Each ``phi_f[:, j]`` depends on class
        ``j`` alone (the choice of side is piecewise constant), which keeps the
        Jacobian's size coupling in the face means.
        """
        _, sm, rm = self.moments(phi, xp)
        sbar_c = 0.5 * (sm[:-1] + sm[1:])
        rhobar_c = 0.5 * (rm[:-1] + rm[1:])
        minus, plus = reconstruct(phi, self.limiter_fn, xp)
        if self.flux_kind == "consistent":
            rising = self._rising_consistently(minus, plus, xp)
        else:
            rising = self.velocity(sbar_c, rhobar_c, xp) > 0
        return xp.where(rising, minus, plus), sbar_c, rhobar_c

    def means(self, phi_f, sbar_c, rhobar_c, xp):
        """Face mean size and density used by the velocity of the chosen flux.

        ``consistent``: the means of the face composition itself (falling back to
        the cell averages where the face carries no material); ``paper``: the cell
        averages.
        """
        if self.flux_kind != "consistent":
            return sbar_c, rhobar_c
        mf, smf, rmf = self.moments(phi_f, xp)
        ok = mf > TINY_FACE_MASS
        safe = xp.where(ok, mf, 1.0)
        return xp.where(ok, smf / safe, sbar_c), xp.where(ok, rmf / safe, rhobar_c)

    def face_state(self, phi, xp):
        """``(phi_f, sbar_f, rhobar_f)``: face composition and the means of the velocity."""
        phi_f, sbar_c, rhobar_c = self.composition(phi, xp)
        return (phi_f, *self.means(phi_f, sbar_c, rhobar_c, xp))

    def face_velocity(self, phi, xp):
        """Segregation velocity of every class at the interior faces of state ``phi``."""
        _, sbar_f, rhobar_f = self.face_state(phi, xp)
        return self.velocity(sbar_f, rhobar_f, xp)

    def flux_and_rate(self, phi, xp):
        phi_f, sbar_f, rhobar_f = self.face_state(phi, xp)
        v = self.velocity(sbar_f, rhobar_f, xp)
        return phi_f * v, xp.max(xp.abs(v)) / self.grid.dz

    def flux(self, phi, xp):
        phi_f, sbar_f, rhobar_f = self.face_state(phi, xp)
        return phi_f * self.velocity(sbar_f, rhobar_f, xp)

    def separated_rate(self) -> float:
        """``C max sqrt(1 - z) / s_min * max|s / sbar - rho / rhobar| / dz``, the means at their
        extremes: a trace of the coarsest grains in a layer of the finest (the lightest in the
        heaviest) moves fastest.  With the ``paper`` flux the means drift with the partition, so
        runs can exceed it."""
        s = self.sizes.s
        rho = np.ones(1) if self.rho is None else self.rho
        rel = max(s.max() / s.min() - rho.min() / rho.max(), rho.max() / rho.min() - s.min() / s.max())
        shear = self.shear.largest_factor(self.depth, s.min())
        return self.C * shear * rel / self.grid.dz

    def decoupled_flux(self, phi, at, xp):
        _, sbar_f, rhobar_f = self.face_state(at, xp)
        phi_f, _, _ = self.composition(phi, xp)
        return phi_f * self.velocity(sbar_f, rhobar_f, xp)

    def frozen_flux(self, at, xp):
        _, sbar_f, rhobar_f = self.face_state(at, xp)
        v = self.velocity(sbar_f, rhobar_f, xp)
        return lambda phi: self.composition(phi, xp)[0] * v

    # -- the manufactured flux ----------------------------------------------------
    def continuous_flux(self, phi, dphi_dz, z, xp):
        s, w, rho = self.sizes.s, self.sizes.w, self.rho
        sbar = phi @ (w * s)
        rel = s / sbar[:, None] - (1.0 if rho is None else rho / (phi @ (w * rho))[:, None])
        g = self.shear.continuous_factor(z, sbar, xp)
        return self.C * phi * g[:, None] * rel

    # -- the face means the DAE form carries -------------------------------------------
    @property
    def mean_properties(self) -> tuple:
        """Per-class properties whose face means the velocity reads: ``s`` (and ``rho*``)."""
        return (self.sizes.s,) if self.rho is None else (self.sizes.s, self.rho)

    @property
    def means_of_faces(self) -> bool:
        """Whether the means are those of the face composition (``consistent``), not of the cells."""
        return self.flux_kind == "consistent"

    def split_composition(self, phi, xp):
        """``(phi_f, cell_means)``: the upwinded face values and the cell-averaged face means."""
        phi_f, sbar_c, rhobar_c = self.composition(phi, xp)
        return phi_f, (sbar_c,) if self.rho is None else (sbar_c, rhobar_c)

    def flux_given_means(self, phi_f, means, xp):
        """The flux of the face values ``phi_f`` with the face means ``means`` given."""
        return phi_f * self.velocity(means[0], means[1] if len(means) == 2 else None, xp)

    def face_means(self, phi, xp):
        """``(phi_f, means)``: face values and the means the velocity reads at state ``phi``."""
        phi_f, sbar_f, rhobar_f = self.face_state(phi, xp)
        return phi_f, (sbar_f,) if self.rho is None else (sbar_f, rhobar_f)


@dataclass(frozen=True)
class Diffusion(Term):
    """Central second-order diffusion ``D d2phi/dz2``: flux ``-D dphi/dz``."""

    grid: Grid
    D: float

    name = "diffusion"
    slot = False
    manufactured = True
    steady_closed_form = True
    radius = 1
    couples_sizes = False
    linear = True

    @classmethod
    def from_physics(cls, physics, grid) -> Diffusion | None:
        """Diffusion when ``D > 0``."""
        return cls(grid=grid, D=physics.D) if physics.diffuses else None

    @property
    def partition_diffusivity(self) -> float:
        return self.D

    @property
    def diffusivity(self) -> float:
        return self.D

    def continuous_flux(self, phi, dphi_dz, z, xp):
        return -self.D * dphi_dz

    def flux_and_rate(self, phi, xp):
        dz = self.grid.dz
        return -self.D / dz * (phi[1:] - phi[:-1]), 2.0 * self.D / dz**2

    def separated_rate(self) -> float:
        return 2.0 * self.D / self.grid.dz**2

    def parameters(self) -> dict:
        return {"D": np.float64(self.D)}

    def bind(self, values, sizes, xp) -> Diffusion:
        return dataclasses.replace(self, D=values["D"])
