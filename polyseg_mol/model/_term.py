"""The term contract and the table of terms a model is assembled from.

A term is one flux of eq. 3.2 (or an extension) through the interior faces.
Every concrete subclass with a ``name`` registers itself in :data:`TERMS`;
:func:`build_terms` asks each registered class to build itself from a scene's
:class:`~polyseg_mol.model._physics.Physics` (:meth:`Term.from_physics`
returns None when the scene does not require it), so a model never names
its term classes.

What the rest of the package needs from a term it reads from what the term
declares, never from its class:

- :attr:`Term.manufactured` and :meth:`Term.continuous_flux`: the flux of a
  point-value profile, summed by the manufactured forcing;
- :attr:`Term.steady_closed_form`: whether :func:`polyseg_mol.exact.steady_state`
  covers it;
- :attr:`Term.carries_means` and the face-means methods: the DAE form of
  method ``ida`` carries a size-coupling term's face means as unknowns;
- :attr:`Term.reconstruction` and :attr:`Term.diffusivity`: what the failure
  analysis of the integrators says about sharp fronts.
"""

from __future__ import annotations

import abc
from typing import ClassVar

from .._registry import Registry

#: name -> term class, in the order of registration (the order of a model's terms)
TERMS = Registry("term", "physics.terms")


class Term(abc.ABC):
    """One term of eq. 3.2 as a flux through the ``nz - 1`` interior faces.

    Attributes
    ----------
    name : str
        The term's name in :data:`TERMS` (and in ``physics.terms`` when
        :attr:`slot` is true).
    slot : bool
        Whether a scene switches the term on through ``physics.terms.<name>``
        (true for terms added to the package's two; the segregation and
        diffusion terms take ``physics.C`` and ``physics.D`` instead).
    parameter_names : tuple of str
        The parameters ``physics.terms.<name>`` must give (all of them, numbers).
    radius : int
        Cells on each side of a face that its flux reads.
    couples_sizes : bool
        Whether the flux of one class depends on the other classes.
    linear : bool
        Whether the flux is linear in ``phi`` (the implicit side of an IMEX split).
    partition_diffusivity : float
        The diffusivity of the cell sums ``S = sum_j w_j phi_j`` under this
        term: ``D`` for diffusion, 0 for a flux whose classes sum to zero.
    diffusivity : float
        The diffusivity the term gives every class (fronts stay sharp without one).
    reconstruction : str or None
        The limiter of the term's upwinded face values, None if it reconstructs none.
    manufactured : bool
        Whether :meth:`continuous_flux` is defined, so that a manufactured
        solution can be made exact for a model with this term.
    steady_closed_form : bool
        Whether the exact steady state of :mod:`polyseg_mol.exact` accounts for
        this term (zero net flux of segregation against diffusion).
    carries_means : bool
        For a size-coupling term: whether it couples the sizes only through
        face means that it declares, which the DAE form of method ``ida``
        carries as algebraic unknowns (:mod:`polyseg_mol.linalg._dae`).  Such
        a term provides ``n_means`` (how many means), ``mean_properties``
        (the per-class properties ``p_q`` whose means ``sum_j w_j p_qj a_fj /
        sum_j w_j a_fj`` they are), ``means_of_faces`` (true when the means
        are those of the face values ``a_f``, false when they are the average
        of the two cells' means), ``split_composition(phi, xp) -> (a_f,
        cell_means)`` (the face values, each class's depending on that class
        alone, and the cells' means), ``flux_given_means(a_f, means, xp)``
        (the flux, each face's reading that face's means only) and
        ``face_means(phi, xp) -> (a_f, means)`` (the consistent means of a
        state).
    """

    name: ClassVar[str]
    slot: ClassVar[bool] = True
    parameter_names: ClassVar[tuple[str, ...]] = ()
    manufactured: ClassVar[bool] = False
    steady_closed_form: ClassVar[bool] = False
    carries_means: ClassVar[bool] = False
    radius: int
    couples_sizes: bool
    linear: bool
    partition_diffusivity: float = 0.0
    diffusivity: float = 0.0
    reconstruction: str | None = None

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if "name" in cls.__dict__:
            TERMS.add(cls)  # a module imported again replaces its own class

    @classmethod
    @abc.abstractmethod
    def from_physics(cls, physics, grid) -> Term | None:
        """The term of a scene's ``physics`` on ``grid``, or None when the scene does not require it."""

    @abc.abstractmethod
    def flux_and_rate(self, phi, xp):
        """The face flux ``(nz - 1, ns)`` and the rate ``1/dt`` it allows an explicit step."""

    def flux(self, phi, xp):
        """The face flux, shape ``(nz - 1, ns)``."""
        return self.flux_and_rate(phi, xp)[0]

    @abc.abstractmethod
    def separated_rate(self) -> float:
        """The largest rate of :meth:`flux_and_rate` over non-negative states whose face
        means lie within the classes' sizes and densities (reached as a mixture separates)."""

    def decoupled_flux(self, phi, at, xp):
        """The flux with the coupling between sizes frozen at the state ``at``.

        Its Jacobian at ``phi = at`` is the size-separable part of the
        flux's Jacobian.  Terms that do not couple sizes return :meth:`flux`.
        """
        return self.flux(phi, xp)

    def frozen_flux(self, at, xp):
        """``phi -> decoupled_flux(phi, at, xp)``, what depends on ``at`` alone evaluated once
        (the difference quotients of the numpy preconditioner call it for many ``phi``)."""
        return lambda phi: self.decoupled_flux(phi, at, xp)

    def continuous_flux(self, phi, dphi_dz, z, xp):
        """The term's flux (n, ns) of point values ``phi`` (n, ns) with slopes ``dphi_dz`` at heights ``z`` (n,).

        Written against ``xp`` (jax.numpy: the manufactured forcing
        differentiates it).  Defined where :attr:`manufactured` is true.
        """
        raise NotImplementedError(f"term {self.name!r} declares no continuous flux")

    # -- programs with the parameters as arguments -----------------------------
    def structure(self) -> tuple:
        """What a compiled program of this term depends on besides :meth:`parameters`."""
        return (type(self).__name__,)

    def parameters(self) -> dict:
        """The term's numbers that compiled programs take as arguments (float64 arrays)."""
        return {}

    def bind(self, values: dict, sizes, xp) -> Term:
        """This term with :meth:`parameters` replaced by ``values`` and its classes by ``sizes``.

        ``values`` may be traced JAX arrays (``xp`` is then jax.numpy): the
        bound term is what a program shared by every model of one
        :meth:`structure` traces.
        """
        return self


def build_terms(physics, grid) -> tuple[Term, ...]:
    """The terms ``physics`` requires on ``grid``: every registered term that builds itself."""
    built = (cls.from_physics(physics, grid) for cls in TERMS.values())
    return tuple(term for term in built if term is not None)


def slot_term(name: str) -> type[Term]:
    """The term class a scene may switch on as ``physics.terms.<name>``.

    Raises
    ------
    ValueError
        If no such term is registered (the message lists those that are).
    """
    cls = TERMS.get(name)
    if cls is None or not cls.slot:
        valid = [key for key, c in TERMS.items() if c.slot]
        raise ValueError(f"physics.terms: unknown term {name!r}; registered terms a scene can switch on: "
                         f"{', '.join(valid) if valid else 'none'}")
    return cls
