"""The integrator contract, the registry of methods, and the one integration loop's inputs.

An integrator class

1. names its method (``name``), says what it is (``description``) and
   whether it controls its error (``adaptive``: then it takes ``rtol`` and
   ``atol``); defining ``name`` on a subclass registers it in
   :data:`~polyseg_mol.METHODS`;
2. declares its ``options`` (:mod:`._options`); the constructor validates
   them and, through :meth:`Integrator.unsupported`, whether the method can
   serve the model at all, before any work;
3. implements the stepping contract that :func:`._loop.integrate` drives:
   :meth:`~Integrator.start` (set up; compilations inside
   ``run.compiling()``), :meth:`~Integrator.advance` (one or more steps
   towards ``t_end``, returning the number of steps taken, raising
   :class:`._loop.StepFailure` on failure) and :meth:`~Integrator.state_at`
   (the state at a time inside what the last ``advance`` covered);
   optionally :meth:`~Integrator.criterion` and
   :meth:`~Integrator.crossing` for the steady-state stop.

The loop owns the outputs, the steady-state stop, ``max_steps``, the NaN
and Inf check, progress, the statistics and :class:`~polyseg_mol.SolverError`;
it sets ``self.run`` (:class:`._loop.Run`) and ``self.t_end`` before ``start``.
"""

from __future__ import annotations

import abc
import types
from typing import ClassVar

import numpy as np

from ..model._diagnostics import steady_criterion
from ._options import Option

_REGISTRY: dict[str, type[Integrator]] = {}

#: Read-only view of the registered methods, name -> integrator class.
METHODS = types.MappingProxyType(_REGISTRY)


def get_integrator(method) -> type[Integrator]:
    """The integrator class serving ``method``; a ``ValueError`` lists the valid names."""
    try:
        return METHODS[method]
    except (KeyError, TypeError):
        raise ValueError(f"method: unknown method {method!r}; choose one of {', '.join(METHODS)}") from None


def define(base, name, description, **attributes) -> type[Integrator]:
    """The registered subclass of ``base`` serving method ``name`` (e.g. ``tvd-ssprk3`` -> ``TvdSsprk3``)."""
    class_name = "".join(part.capitalize() for part in name.split("-"))
    return type(class_name, (base,), {"__module__": base.__module__, "__qualname__": class_name,
                                      "name": name, "description": description, **attributes})


class Integrator(abc.ABC):
    """Base class of the integrators: one instance integrates one run."""

    #: method name (subclasses that define it are registered)
    name: ClassVar[str]
    #: one line for ``polyseg methods``
    description: ClassVar[str]
    #: True when the method controls its error (it takes rtol and atol)
    adaptive: ClassVar[bool] = False
    #: declared options
    options: ClassVar[tuple[Option, ...]] = ()
    #: array library of the RHS, "numpy" or "jax" (set in ``start`` where an option picks it)
    backend: ClassVar[str] = "numpy"
    #: True when the method passes the time to a numpy RHS, as a manufactured scene's forcing needs
    takes_forcing: ClassVar[bool] = False

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if "name" in cls.__dict__:
            if cls.name in _REGISTRY:
                raise ValueError(f"method {cls.name!r} is registered twice")
            _REGISTRY[cls.name] = cls

    def __init__(self, model, **options):
        declared = {o.name: o for o in self.options}
        unknown = sorted(set(options) - set(declared))
        if unknown:
            raise ValueError(f"option {unknown[0]!r} is not understood by method {self.name!r}; "
                             f"allowed options: {', '.join(declared) or 'none'}")
        self.settings = {name: o.default for name, o in declared.items()}
        self.settings.update({k: declared[k].validate(v, self.name) for k, v in options.items()})
        reason = self.unsupported(model, self.settings) or self._forcing_unsupported(model)
        if reason:
            raise ValueError(f"method {self.name!r} cannot solve this model: {reason}")
        self.model = model
        self.shape = (model.nz, model.ns)
        self.t = self.t_old = self.t_end = 0.0
        self.y = None

    @classmethod
    def defaults(cls) -> dict:
        """Option name -> default."""
        return {o.name: o.default for o in cls.options}

    @classmethod
    def unsupported(cls, model, settings) -> str | None:
        """Why this method cannot serve ``model`` with ``settings``, or None."""
        return None

    def _forcing_unsupported(self, model) -> str | None:
        if model.forcing is None or (self.takes_forcing and self.settings.get("backend") != "jax"):
            return None
        takers = [name for name, cls in METHODS.items() if cls.takes_forcing]
        return ("a manufactured scene's source depends on time and this method evaluates an autonomous "
                f"RHS{' on jax' if self.takes_forcing else ''}; use one of {', '.join(takers)} (numpy backend)")

    def integrate(self, phi0, t_eval, t_end, *, steady_tol=None, progress=None):
        """Integrate from 0 to ``t_end``; a :class:`._loop.RawSolution`."""
        from ._loop import integrate

        return integrate(self, phi0, t_eval, t_end, steady_tol=steady_tol, progress=progress)

    # -- the stepping contract ----------------------------------------------------
    @abc.abstractmethod
    def start(self, phi0, t_eval, t_end, steady_tol, run) -> None:
        """Set up the run from the flat state ``phi0``; sets ``self.y``."""

    @abc.abstractmethod
    def advance(self, t_next, budget) -> int:
        """Step towards ``t_end``; ``t_next`` is the next output time (adapters that
        land on outputs stop there), ``budget`` the steps left.  Updates ``self.t``,
        ``self.t_old`` (the start of the last internal step) and ``self.y``;
        returns the number of steps taken."""

    @abc.abstractmethod
    def state_at(self, t) -> np.ndarray:
        """The flat state at ``t`` in ``[self.t_old, self.t]`` or at an output time landed on."""

    def last_step(self) -> float | None:
        """The size of the last internal step, or None where it is not known or did not advance t."""
        return self.t - self.t_old if self.t > self.t_old else None

    def rhs(self, y, t=None) -> np.ndarray:
        """The flat RHS at time ``t`` as numpy (counted by the loop)."""
        return self.model.flat_tendency(y, t)

    def criterion(self) -> float:
        """``int int |dphi/dt| dz ds`` at ``self.y``."""
        value = float(steady_criterion(self.model, self.run.rhs(self.y).reshape(self.shape)))
        self._criterion_seen = (self.t, value)
        return value

    def criterion_seen(self) -> float | None:
        """The criterion at ``self.t`` if the step already evaluated it, else None (no new work)."""
        seen = getattr(self, "_criterion_seen", None)
        return seen[1] if seen is not None and seen[0] == self.t else None

    def crossing(self, tol) -> float | None:
        """The time in the last step at which the criterion fell to ``tol``, or None.

        By default the criterion is evaluated at the step's end and the
        crossing located by Brent's method on the dense output.
        """
        if self.criterion() > tol:
            return None
        from scipy.optimize import brentq

        g = lambda t: steady_criterion(  # noqa: E731
            self.model, self.run.rhs(self.state_at(t)).reshape(self.shape)) - tol
        if g(self.t_old) <= 0:
            return self.t_old
        return brentq(g, self.t_old, self.t, xtol=1e-13 * max(1.0, self.t), rtol=4 * np.finfo(float).eps)
