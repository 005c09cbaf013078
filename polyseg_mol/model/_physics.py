"""The physics of a scene, decided in one place: sizes, densities, rates, shear profile, extra terms.

Every reader of a scene's physics (the model's terms, the manufactured
forcing, the exact references and their compatibility checks) takes it from
a :class:`Physics`, so each decision ("the densities differ", "the classes
segregate", which profile, which extra terms) is taken here only.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from ._grid import SizeClasses
from ._mixture import size_classes
from ._shear import Bagnold, ShearProfile, shear_profile


@dataclass(frozen=True)
class Physics:
    """The physical problem of a scene and the numerics its terms need: frozen, value-equal, hashable.

    Attributes
    ----------
    sizes : SizeClasses
    density : tuple of float or None
        Intrinsic density per class, None when all are equal (no buoyancy).
    C, D : float
        Segregation rate and diffusion coefficient.
    shear : ShearProfile
        The shear-rate profile (:mod:`polyseg_mol.model._shear`).
    K : float
        The shear prefactor ``(tan(theta) - mu_c) sqrt(3/2 cos(theta)) / k``
        of eq. 2.19, or 1 without a rheology; it scales the shear-rate and
        velocity diagnostics only.
    limiter : str
        Reconstruction limiter of the upwinded fluxes (``numerics.limiter``).
    flux : {"consistent", "paper"}
        Face flux of the segregation term (``numerics.flux``).
    terms : tuple of (str, tuple of (str, float))
        The extra terms the scene switches on (``physics.terms``), by name
        with their parameters, both sorted by name.
    """

    sizes: SizeClasses
    density: tuple[float, ...] | None = None
    C: float = 0.0
    D: float = 0.0
    shear: ShearProfile = Bagnold()
    K: float = 1.0
    limiter: str = "superbee"
    flux: str = "consistent"
    terms: tuple[tuple[str, tuple[tuple[str, float], ...]], ...] = ()

    @classmethod
    def of(cls, scene) -> Physics:
        """The physics of ``scene`` (read by attributes: any object with a scene's fields)."""
        density = None
        if scene.density is not None and len(set(scene.density)) > 1:
            density = tuple(float(d) for d in scene.density)
        K = 1.0
        if scene.theta is not None:
            th = math.radians(scene.theta)
            K = (math.tan(th) - scene.mu_c) * math.sqrt(1.5 * math.cos(th)) / scene.k
        return cls(sizes=size_classes(scene), density=density, C=float(scene.C), D=float(scene.D),
                   shear=shear_profile(scene.shear), K=K, limiter=scene.limiter, flux=scene.flux,
                   terms=tuple(scene.terms))

    # -- derived quantities ----------------------------------------------------
    @property
    def s(self) -> np.ndarray:
        return self.sizes.s

    @property
    def w(self) -> np.ndarray:
        return self.sizes.w

    @functools.cached_property
    def rho(self) -> np.ndarray | None:
        """The densities as an array, or None when all are equal."""
        return None if self.density is None else np.asarray(self.density, dtype=float)

    @property
    def kappa(self) -> np.ndarray:
        """``s / rho*``: classes rise where it exceeds the local mean."""
        return self.s if self.rho is None else self.s / self.rho

    @property
    def segregates(self) -> bool:
        """Whether the classes segregate: ``C > 0`` and they differ in size or density."""
        return self.C > 0 and (self.sizes.ns > 1 or self.density is not None)

    @property
    def diffuses(self) -> bool:
        return self.D > 0

    def term_parameters(self, name: str) -> dict | None:
        """The parameters the scene gives the extra term ``name``, or None when it does not switch it on."""
        return next((dict(params) for key, params in self.terms if key == name), None)

    @property
    def problem(self) -> tuple:
        """What fixes the continuous problem: everything but the numerics (limiter, flux) and ``K``.

        Two runs whose physics have equal problems solve the same equations
        (what :func:`polyseg_mol.exact.error` requires of a run and its reference).
        """
        return (self.sizes.sizes, self.sizes.weights, self.density, self.C, self.D, self.shear, self.terms)

    def restricted(self, keep: np.ndarray) -> Physics:
        """This physics on the classes where ``keep`` is true (e.g. those present in a state)."""
        keep = np.asarray(keep, dtype=bool)
        sizes = SizeClasses(sizes=tuple(np.asarray(self.sizes.sizes)[keep].tolist()),
                            weights=tuple(np.asarray(self.sizes.weights)[keep].tolist()), discrete=self.sizes.discrete)
        density = None if self.density is None else tuple(np.asarray(self.density)[keep].tolist())
        return Physics(sizes=sizes, density=density, C=self.C, D=self.D, shear=self.shear, K=self.K,
                       limiter=self.limiter, flux=self.flux, terms=self.terms)
