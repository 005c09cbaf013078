"""The discrete model a scene requires: grid, size classes and physics terms.

"Model only what a scene requires": the model asks every registered term
(:data:`~polyseg_mol.model._term.TERMS`) to build itself from the scene's
:class:`~polyseg_mol.model._physics.Physics`, so a segregation term exists only
when the classes differ in size or density, a diffusion term only when D > 0,
and an extra term only when the scene names it in ``physics.terms``.
"""

from __future__ import annotations

import functools
import threading
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np

from ._forcing import Forcing
from ._grid import Grid, SizeClasses
from ._mixture import initial_phi
from ._operators import divergence
from ._physics import Physics
from ._shear import Bagnold, ShearProfile
from ._terms import Diffusion, Segregation, Term, build_terms


class ProgramCache:
    """Compiled programs and side tables of one model, by purpose: bounded and thread-safe.

    ``get(key, build)`` returns the entry for ``key``, calling ``build()`` the
    first time; the least recently used entry goes when more than ``maxsize``
    are held.
    """

    def __init__(self, maxsize: int = 24):
        self.maxsize = maxsize
        self._entries: OrderedDict = OrderedDict()
        self._used: set = set()
        self._lock = threading.RLock()
        self.builds = 0

    def get(self, key, build):
        with self._lock:
            if key in self._entries:
                self._entries.move_to_end(key)
                return self._entries[key]
            value = build()
            self.builds += 1
            self._entries[key] = value
            while len(self._entries) > self.maxsize:
                self._entries.popitem(last=False)
            return value

    def __contains__(self, key) -> bool:
        with self._lock:
            return key in self._entries

    def first_use(self, key) -> bool:
        """True the first time ``key`` is asked about (e.g. a jitted function's first call)."""
        with self._lock:
            if key in self._used:
                return False
            self._used.add(key)
            return True

    def __len__(self) -> int:
        return len(self._entries)


@dataclass(frozen=True)
class Model:
    """Static data of one semi-discretised problem: value-equal and hashable.

    Attributes
    ----------
    grid : Grid
    sizes : SizeClasses
    terms : tuple of Term
        The physics terms; the tendency is the divergence of their summed fluxes.
    shear_prefactor : float
        ``(tan(theta) - mu_c) sqrt(3/2 cos(theta)) / k``, or 1 (:attr:`Physics.K`).
    shear : ShearProfile
        Shear-rate profile (:mod:`polyseg_mol.model._shear`).
    forcing : Forcing or None
        The source and wall fluxes of a manufactured scene
        (:mod:`polyseg_mol.model._forcing`), the only time-dependent
        part of a tendency; None for every other scene.
    programs : ProgramCache
        Compiled programs and tables of this model (not part of its value).
        Programs that take the model's :meth:`parameters` as arguments live
        in :attr:`shape_programs`, shared by every model of one
        :attr:`skeleton`.
    """

    grid: Grid
    sizes: SizeClasses
    terms: tuple[Term, ...]
    shear_prefactor: float = 1.0
    shear: ShearProfile = Bagnold()
    forcing: Forcing | None = None
    programs: ProgramCache = field(default_factory=ProgramCache, compare=False, repr=False)

    @classmethod
    def from_scene(cls, scene) -> Model:
        """The model of ``scene``; equal scenes give the same (shared) model instance.

        Raises
        ------
        SceneError
            If the scene is manufactured and one of its terms declares no
            continuous flux (:attr:`Term.manufactured`).
        """
        return cls.from_physics(Physics.of(scene), scene.nz, scene.manufactured)

    @classmethod
    def from_physics(cls, physics: Physics, nz: int, manufactured: str | None = None) -> Model:
        """The model of ``physics`` on ``nz`` cells, forced to the manufactured solution named, if any."""
        grid = Grid(nz)
        terms = build_terms(physics, grid)
        forcing = None if manufactured is None else Forcing.of(manufactured, physics.sizes, nz, terms)
        return _shared(cls(grid=grid, sizes=physics.sizes, terms=terms, shear_prefactor=physics.K,
                           shear=physics.shear, forcing=forcing))

    # -- sizes and terms -------------------------------------------------------
    @property
    def nz(self) -> int:
        return self.grid.nz

    @property
    def ns(self) -> int:
        return self.sizes.ns

    @property
    def n_unknowns(self) -> int:
        return self.nz * self.ns

    def term(self, kind: type[Term] | str) -> Term | None:
        """The model's term of class ``kind`` (or registered under the name ``kind``), or None."""
        if isinstance(kind, str):
            return next((t for t in self.terms if t.name == kind), None)
        return next((t for t in self.terms if isinstance(t, kind)), None)

    @property
    def segregation(self) -> Segregation | None:
        return self.term(Segregation)

    @property
    def has_segregation(self) -> bool:
        return self.segregation is not None

    @property
    def has_diffusion(self) -> bool:
        return self.term(Diffusion) is not None

    @property
    def density(self) -> np.ndarray | None:
        """Intrinsic density per class when the densities differ (and the classes segregate), else None."""
        seg = self.segregation
        return None if seg is None else seg.rho

    @property
    def radius(self) -> int:
        """Cells on each side of a cell that its tendency reads."""
        return max((t.radius for t in self.terms), default=0)

    @property
    def couples_sizes(self) -> bool:
        return any(t.couples_sizes for t in self.terms)

    # -- programs with the parameters as arguments -------------------------------
    @functools.cached_property
    def skeleton(self) -> tuple:
        """What a compiled program of the model depends on besides its :meth:`parameters`.

        Models that differ only in ``C``, ``D``, the sizes, the weights or the
        densities (in the same order of ``s / rho``) have equal skeletons.  A
        manufactured scene's forcing is not a parameter: such a model is its
        own skeleton.
        """
        if self.forcing is not None:
            return ("model", self)
        return (self.nz, self.ns, self.shear, tuple(t.structure() for t in self.terms))

    def parameters(self) -> dict:
        """The numbers compiled programs take as arguments: ``s``, ``w`` and each term's."""
        return {"s": self.sizes.s, "w": self.sizes.w, "terms": tuple(t.parameters() for t in self.terms)}

    def bind(self, values: dict, xp) -> Model:
        """This model with its :meth:`parameters` replaced by ``values`` (traced JAX arrays).

        The program a :attr:`shape_programs` entry compiles traces the bound
        model, so it runs every model of the skeleton on their own values.
        """
        sizes = self.sizes.bind(values["s"], values["w"])
        terms = tuple(t.bind(v, sizes, xp) for t, v in zip(self.terms, values["terms"], strict=True))
        return Model(grid=self.grid, sizes=sizes, terms=terms, shear_prefactor=self.shear_prefactor,
                     shear=self.shear)

    @property
    def shape_programs(self) -> ProgramCache:
        """Compiled programs of every model with this :attr:`skeleton`, parameters as arguments."""
        return _shape_programs(self.skeleton)

    # -- the right-hand side -----------------------------------------------------
    def tendency_and_rate(self, phi, xp, terms=None, t=None):
        """``dphi/dt`` (nz, ns) of ``terms`` (default all) at time ``t`` and the explicit step rate.

        The rate is the sum of the terms' rates, e.g. ``max|v|/dz + 2D/dz^2``:
        an explicit step of size ``cfl / rate`` is stable.
        """
        pairs = [term.flux_and_rate(phi, xp) for term in (self.terms if terms is None else terms)]
        return self._forced(self._divergence(phi, [f for f, _ in pairs], xp), terms, t), sum(
            (r for _, r in pairs), 0.0)

    def separated_rate(self) -> float:
        """The explicit step rate of a fully separated state: the sum of the terms'
        :meth:`~polyseg_mol.model._terms.Term.separated_rate`, an estimate of the largest rate a run reaches."""
        return float(sum(term.separated_rate() for term in self.terms))

    def tendency(self, phi, xp=np, terms=None, t=None):
        """``dphi/dt`` of shape (nz, ns) at time ``t``: the one right-hand side of eq. 3.2.

        ``t`` matters only for a manufactured scene's forcing (numpy only),
        which is added when all terms are asked for (``terms=None``).
        """
        fluxes = [term.flux(phi, xp) for term in (self.terms if terms is None else terms)]
        return self._forced(self._divergence(phi, fluxes, xp), terms, t)

    def _forced(self, dphi, terms, t):
        if self.forcing is None or terms is not None:
            return dphi
        if t is None:
            raise ValueError("t: a manufactured scene's tendency depends on time; pass t")
        return dphi + self.forcing.tendency(t)

    def decoupled_tendency(self, phi, at, xp):
        """The tendency with the coupling between sizes frozen at the state ``at``."""
        return self._divergence(phi, [t.decoupled_flux(phi, at, xp) for t in self.terms], xp)

    def _divergence(self, phi, fluxes, xp):
        if not fluxes:
            return xp.zeros_like(phi)
        return divergence(sum(fluxes[1:], fluxes[0]), self.grid.dz, xp)

    def flat_rhs(self, xp=np):
        """``f(y)`` on the flat state ``y`` (z-major, ``k = i*ns + j``), without forcing."""
        shape = (self.nz, self.ns)
        return lambda y: self.tendency(xp.reshape(y, shape), xp, self.terms).reshape(-1)

    def flat_tendency(self, y, t=None):
        """The numpy tendency of the flat state ``y`` at time ``t``, flat."""
        return self.tendency(y.reshape(self.nz, self.ns), np, t=t).reshape(-1)

    # -- cell diagnostics (numpy) -------------------------------------------
    def mean_size(self, phi: np.ndarray) -> np.ndarray:
        """``sbar = sum_j phi_j w_j s_j`` per cell; ``phi`` has shape (..., nz, ns)."""
        return phi @ (self.sizes.w * self.sizes.s)

    def partition(self, phi: np.ndarray) -> np.ndarray:
        """``sum_j phi_j w_j`` per cell (1 exactly in the continuous model)."""
        return phi @ self.sizes.w

    def shear_rate(self, phi: np.ndarray) -> np.ndarray:
        """Shear rate at cell centres: ``K`` times the profile's ``gammadot / K``, e.g. ``sqrt(1 - z) / sbar``
        (eq. 2.20)."""
        return self.shear_prefactor * self.shear.shear_rate(self.grid.centres, self.mean_size(phi))

    def velocity(self, phi: np.ndarray) -> np.ndarray:
        """Downslope velocity ``u(z) = int_0^z gammadot dz'`` at cell centres.

        Integrated exactly for the piecewise-constant ``sbar`` of the cells.
        """
        return self.shear_prefactor * self.shear.downslope_velocity(self.grid.faces, self.grid.centres,
                                                                    self.mean_size(phi))

    def mass(self, phi: np.ndarray) -> np.ndarray:
        """Volume of each size class, ``w_j dz sum_i phi_ij``, shape (..., ns)."""
        return phi.sum(axis=-2) * self.sizes.w * self.grid.dz


@functools.lru_cache(maxsize=128)
def _shared(model: Model) -> Model:
    """The first-built instance equal to ``model``, so equal scenes share compiled programs."""
    return model


@functools.lru_cache(maxsize=32)
def _shape_programs(skeleton) -> ProgramCache:
    return ProgramCache()


def model_and_initial_state(scene):
    """The :class:`Model` of a scene and its initial ``phi`` (nz, ns)."""
    return Model.from_scene(scene), initial_phi(scene)
