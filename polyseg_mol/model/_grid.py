"""The (z, s) grid: finite-volume cells in height and grainsize classes."""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np


def _frozen(values) -> np.ndarray:
    a = np.asarray(values, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class Grid:
    """``nz`` equal finite-volume cells on ``z`` in [0, 1] (base to surface).

    Attributes
    ----------
    nz : int
        Number of cells.
    dz : float
        Cell height ``1 / nz``.
    centres : ndarray, shape (nz,)
        Cell centres ``(i + 1/2) dz``.
    faces : ndarray, shape (nz + 1,)
        Cell faces ``i dz``, walls included.
    """

    nz: int

    @property
    def dz(self) -> float:
        return 1.0 / self.nz

    @functools.cached_property
    def centres(self) -> np.ndarray:
        return _frozen((np.arange(self.nz) + 0.5) * self.dz)

    @functools.cached_property
    def faces(self) -> np.ndarray:
        return _frozen(np.linspace(0.0, 1.0, self.nz + 1))


@dataclass(frozen=True)
class SizeClasses:
    """Grainsize classes ``s_j`` with quadrature weights ``w_j``.

    ``phi`` is a density in ``s``: the volume fraction of class ``j`` in a cell
    is ``phi_j w_j``, and the partition of unity reads ``sum_j phi_j w_j = 1``.
    Continuous bins on ``[s_min, s_max]`` have midpoints ``s_j`` and
    ``w_j = ds``; discrete sizes (bimixtures, multicomponent mixtures, paper
    eqs. 4.3 and 4.5) have ``w_j = 1`` so that ``phi_j`` is the volume
    fraction ``Phi_j``.  Value-equal and hashable; ``s`` and ``w`` are
    read-only arrays.
    """

    sizes: tuple[float, ...]
    weights: tuple[float, ...]
    discrete: bool

    @classmethod
    def bins(cls, s_min: float, s_max: float, ns: int) -> SizeClasses:
        edges = np.linspace(s_min, s_max, ns + 1)
        return cls(sizes=tuple(0.5 * (edges[1:] + edges[:-1])), weights=tuple(np.diff(edges)),
                   discrete=False)

    @classmethod
    def values(cls, values) -> SizeClasses:
        s = tuple(float(v) for v in values)
        return cls(sizes=s, weights=(1.0,) * len(s), discrete=True)

    @functools.cached_property
    def s(self) -> np.ndarray:
        return _frozen(self.sizes)

    @functools.cached_property
    def w(self) -> np.ndarray:
        return _frozen(self.weights)

    @property
    def ns(self) -> int:
        return len(self.sizes)

    def bind(self, s, w) -> SizeClasses:
        """These classes with ``s`` and ``w`` replaced by ``s`` and ``w`` (e.g. traced JAX arrays).

        The copy is for tracing a program whose parameters are arguments
        (:meth:`polyseg_mol.model._model.Model.bind`); its ``sizes`` and
        ``weights`` tuples still hold the values it was made from.
        """
        bound = SizeClasses(sizes=self.sizes, weights=self.weights, discrete=self.discrete)
        bound.__dict__.update(s=s, w=w)  # the cached properties' slots
        return bound
