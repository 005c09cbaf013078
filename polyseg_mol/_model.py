"""The discrete model a scene requires: grid, size classes and physics terms.

"Model only what a scene requires": a buoyancy term exists only when the
intrinsic densities differ, a diffusion operator only when D > 0, and no
segregation term for a single size class of uniform density.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from ._grid import Grid, SizeClasses
from ._limiters import get_limiter
from ._mixture import initial_phi, size_classes


@dataclass(frozen=True, eq=False)
class Model:
    """Static data of one semi-discretised problem.

    Attributes
    ----------
    grid : Grid
    sizes : SizeClasses
    C, D : float
        Segregation rate (0 when no segregation term is built) and diffusion.
    density : ndarray or None
        Intrinsic density per class; None when all are equal (no buoyancy).
    limiter : str
    flux : {"consistent", "paper"}
    shear_prefactor : float
        ``(tan(theta) - mu_c) sqrt(3/2 cos(theta)) / k``, or 1.
    """

    grid: Grid
    sizes: SizeClasses
    C: float
    D: float
    density: np.ndarray | None
    limiter: str
    flux: str
    shear_prefactor: float

    @classmethod
    def from_scene(cls, scene) -> Model:
        sizes = size_classes(scene)
        density = None
        if scene.density is not None and len(set(scene.density)) > 1:
            density = np.asarray(scene.density, dtype=float)
        C = scene.C if (sizes.ns > 1 or density is not None) else 0.0
        prefactor = 1.0
        if scene.theta is not None:
            th = math.radians(scene.theta)
            prefactor = (math.tan(th) - scene.mu_c) * math.sqrt(1.5 * math.cos(th)) / scene.k
        return cls(grid=Grid(scene.nz), sizes=sizes, C=C, D=scene.D, density=density,
                   limiter=scene.limiter, flux=scene.flux, shear_prefactor=prefactor)

    # -- sizes ----------------------------------------------------------------
    @property
    def nz(self) -> int:
        return self.grid.nz

    @property
    def ns(self) -> int:
        return self.sizes.ns

    @property
    def n_unknowns(self) -> int:
        return self.nz * self.ns

    @property
    def has_segregation(self) -> bool:
        return self.C > 0

    @property
    def has_diffusion(self) -> bool:
        return self.D > 0

    @property
    def limiter_fn(self):
        return get_limiter(self.limiter)

    @functools.cached_property
    def kappa_order(self) -> np.ndarray:
        """Permutation sorting the classes by ``kappa = s / rho*`` (``s`` without density)."""
        key = self.sizes.s if self.density is None else self.sizes.s / self.density
        return np.argsort(key, kind="stable")

    @functools.cached_property
    def kappa(self) -> np.ndarray:
        """``kappa = s / rho*`` of the classes, sorted."""
        key = self.sizes.s if self.density is None else self.sizes.s / self.density
        return key[self.kappa_order]

    @functools.cached_property
    def kappa_inverse(self) -> np.ndarray:
        return np.argsort(self.kappa_order, kind="stable")

    @functools.cached_property
    def kappa_sorted(self) -> bool:
        """True when the classes are already in ``kappa`` order (no permutation needed)."""
        return bool(np.all(self.kappa_order == np.arange(self.ns)))

    @functools.cached_property
    def kappa_weights(self) -> np.ndarray:
        """``w s`` and ``w rho*`` (``w`` without density) in ``kappa`` order, shape (2, ns)."""
        w = self.sizes.w
        den = w * self.density if self.density is not None else w
        return np.stack([w * self.sizes.s, den])[:, self.kappa_order]

    @property
    def sqrt_depth_faces(self) -> np.ndarray:
        """``sqrt(1 - z)`` at the nz - 1 interior faces."""
        return np.sqrt(1.0 - self.grid.faces[1:-1])

    # -- cell diagnostics (numpy) -------------------------------------------
    def mean_size(self, phi: np.ndarray) -> np.ndarray:
        """``sbar = sum_j phi_j w_j s_j`` per cell; ``phi`` has shape (..., nz, ns)."""
        return phi @ (self.sizes.w * self.sizes.s)

    def partition(self, phi: np.ndarray) -> np.ndarray:
        """``sum_j phi_j w_j`` per cell (1 exactly in the continuous model)."""
        return phi @ self.sizes.w

    def shear_rate(self, phi: np.ndarray) -> np.ndarray:
        """Shear rate at cell centres, eq. 2.20: ``K sqrt(1 - z) / sbar``."""
        return self.shear_prefactor * np.sqrt(1.0 - self.grid.centres) / self.mean_size(phi)

    def velocity(self, phi: np.ndarray) -> np.ndarray:
        """Downslope velocity ``u(z) = int_0^z gammadot dz'`` at cell centres.

        Integrated exactly for the piecewise-constant ``sbar`` of the cells.
        """
        faces, centres = self.grid.faces, self.grid.centres
        depth = lambda z: (1.0 - z) ** 1.5  # noqa: E731
        inv_sbar = self.shear_prefactor / self.mean_size(phi)
        full = (2.0 / 3.0) * (depth(faces[:-1]) - depth(faces[1:])) * inv_sbar
        half = (2.0 / 3.0) * (depth(faces[:-1]) - depth(centres)) * inv_sbar
        below = np.cumsum(full, axis=-1) - full
        return below + half

    def mass(self, phi: np.ndarray) -> np.ndarray:
        """Volume of each size class, ``w_j dz sum_i phi_ij``, shape (..., ns)."""
        return phi.sum(axis=-2) * self.sizes.w * self.grid.dz


def model_and_initial_state(scene):
    """The :class:`Model` of a scene and its initial ``phi`` (nz, ns)."""
    return Model.from_scene(scene), initial_phi(scene)
