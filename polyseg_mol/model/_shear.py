"""Shear-rate profiles ``gammadot(z) / K``, one class each: Bagnold's (paper eq. 2.20) and a uniform one.

The segregation velocity is ``C (gammadot / K) (s / sbar - rho* / rhobar)``
for every profile (paper eq. 3.2 has the Bagnold profile), so a profile fixes
the velocity's height factor and the diagnostics shear rate and downslope
velocity:

- :class:`Bagnold` (``"bagnold"``): ``gammadot = K sqrt(1 - z) / sbar``, the
  flowing layer of the paper (default);
- :class:`Uniform` (``"uniform"``): ``gammadot = K``, an imposed constant
  shear rate as in simple shear cells and in the bidisperse theories of Gray
  & Thornton (2005) and Gray & Chugunov (2006).  For a bimixture the small
  grains' flux is then ``C Phi_a Phi_b (s_a - s_b) / sbar``.

A new profile is one subclass of :class:`ShearProfile` with a ``name``: it
registers itself in :data:`PROFILES`, and ``physics.shear`` accepts its name.
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .._registry import Registry

#: name -> profile class, in the order of definition
#: name -> profile class, in the order of definition (read-only)
PROFILES = Registry("shear profile", "physics.shear")


@dataclass(frozen=True)
class ShearProfile(abc.ABC):
    """A shear-rate profile ``gammadot / K`` as a function of height and mean size.

    Instances are value-equal and hashable (fields of terms and models, parts
    of compiled programs' skeletons).  Every method is written against an
    array namespace where it says ``xp`` (numpy or jax.numpy, traced by JAX).

    Attributes
    ----------
    name : str
        The profile's ``physics.shear`` name.
    constant : bool
        Whether ``gammadot / K`` is 1 everywhere (independent of height and
        mean size), as the closed-form Riemann solutions need.
    """

    name: ClassVar[str]
    constant: ClassVar[bool] = False

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if "name" in cls.__dict__:
            PROFILES.add(cls)

    def __str__(self) -> str:
        return self.name

    @abc.abstractmethod
    def face_table(self, z: np.ndarray):
        """Static data of the faces at heights ``z`` that :meth:`scaled_factor` reads (built once per grid)."""

    @abc.abstractmethod
    def scaled_factor(self, scale, table, sbar, xp):
        """``scale * gammadot / K`` at the faces of ``table`` for face mean sizes ``sbar`` (nf,), broadcastable
        against the (nf, ns) velocities."""

    @abc.abstractmethod
    def largest_factor(self, table, s_min: float) -> float:
        """The largest ``gammadot / K`` over the faces of ``table`` and mean sizes of at least ``s_min``."""

    @abc.abstractmethod
    def continuous_factor(self, z, sbar, xp):
        """``gammadot / K`` at heights ``z`` (n,) for the point-value mean sizes ``sbar`` (n,)."""

    @abc.abstractmethod
    def factor_and_slope(self, z: float, sbar: float) -> tuple[float, float]:
        """``gammadot / K`` and its derivative by ``sbar`` at one height (the steady-state shooting)."""

    @abc.abstractmethod
    def shear_rate(self, z: np.ndarray, sbar: np.ndarray) -> np.ndarray:
        """``gammadot / K`` at heights ``z`` (nz,) for cell mean sizes ``sbar`` (..., nz)."""

    @abc.abstractmethod
    def downslope_velocity(self, faces: np.ndarray, centres: np.ndarray, sbar: np.ndarray) -> np.ndarray:
        """``int_0^z gammadot / K dz'`` at the cell centres, exact for ``sbar`` constant in each cell."""


@dataclass(frozen=True)
class Bagnold(ShearProfile):
    """``gammadot = K sqrt(1 - z) / sbar`` (paper eq. 2.20): the flowing layer's rheology."""

    name = "bagnold"

    def face_table(self, z):
        return np.sqrt(1.0 - z)

    def scaled_factor(self, scale, table, sbar, xp):
        return (scale * table / sbar)[:, None]

    def largest_factor(self, table, s_min):
        return float(table.max(initial=0.0)) / s_min

    def continuous_factor(self, z, sbar, xp):
        return xp.sqrt(xp.clip(1.0 - z, 0.0, None)) / sbar

    def factor_and_slope(self, z, sbar):
        g = math.sqrt(max(1.0 - z, 0.0)) / sbar
        return g, -g / sbar

    def shear_rate(self, z, sbar):
        return np.sqrt(1.0 - z) / sbar

    def downslope_velocity(self, faces, centres, sbar):
        depth = lambda z: (1.0 - z) ** 1.5  # noqa: E731
        full = (2.0 / 3.0) * (depth(faces[:-1]) - depth(faces[1:])) / sbar
        half = (2.0 / 3.0) * (depth(faces[:-1]) - depth(centres)) / sbar
        return np.cumsum(full, axis=-1) - full + half


@dataclass(frozen=True)
class Uniform(ShearProfile):
    """``gammadot = K``: an imposed constant shear rate."""

    name = "uniform"
    constant = True

    def face_table(self, z):
        return None

    def scaled_factor(self, scale, table, sbar, xp):
        return scale

    def largest_factor(self, table, s_min):
        return 1.0

    def continuous_factor(self, z, sbar, xp):
        return xp.ones_like(z)

    def factor_and_slope(self, z, sbar):
        return 1.0, 0.0

    def shear_rate(self, z, sbar):
        return np.ones_like(sbar)

    def downslope_velocity(self, faces, centres, sbar):
        return np.broadcast_to(centres, sbar.shape).copy()


def shear_profile(name: str) -> ShearProfile:
    """The profile registered as ``name``.

    Raises
    ------
    ValueError
        If no profile has that name (the message lists those that do).
    """
    return PROFILES.lookup(name)()
