"""The integrator base class and the registry of method names.

:class:`Integrator` is the contract every method implements (the package
docstring of :mod:`polyseg_mol.integrators` walks through it); defining
``name`` on a subclass registers it in :data:`METHODS`.
"""

from __future__ import annotations

import abc
import importlib
import threading
from typing import ClassVar

import numpy as np

from .._registry import Registry
from ..model._diagnostics import steady_criterion
from ._options import Option

#: The modules that define the package's own methods, in the order ``polyseg methods`` lists them.
SHIPPED = ("._tvd", "._tvd_jax", ".sundials._cvode", ".sundials._ida", "._scipy", ".diffrax._integrator")
_LOADING = threading.RLock()


class _Methods(Registry):
    """The registry of methods that imports the modules of the shipped ones when it is first read.

    Defining a class registers it (:meth:`add` imports nothing); any read
    (look-up, iteration, length, membership) first imports :data:`SHIPPED`,
    so that every method is listed however the package was entered, and
    orders the shipped methods as :data:`SHIPPED` does whichever of their
    modules was imported first (methods defined elsewhere follow, in the
    order they were defined).  A thread that reads the registry while
    another imports the modules waits for it; a read from inside those
    imports sees the methods registered so far.
    """

    _complete = False
    _importing = False

    def _load(self) -> None:
        if self._complete:
            return
        with _LOADING:
            if self._complete or self._importing:
                return
            self._importing = True
            package = __name__.rpartition(".")[0]
            try:
                for module in SHIPPED:
                    importlib.import_module(module, package)
            finally:
                self._importing = False
            rank = {package + module: i for i, module in enumerate(SHIPPED)}
            ordered = sorted(list(self._classes.items()), key=lambda item: rank.get(item[1].__module__, len(rank)))
            for name, cls in ordered:  # in place: a class another thread registers meanwhile is kept
                del self._classes[name]
                self._classes[name] = cls
            self._complete = True

    def __getitem__(self, name) -> type:
        self._load()
        return self._classes[name]

    def __iter__(self):
        self._load()
        return iter(self._classes)

    def __len__(self) -> int:
        self._load()
        return len(self._classes)

    def __contains__(self, name) -> bool:
        self._load()
        return name in self._classes

    def __repr__(self) -> str:
        self._load()
        return super().__repr__()

    def lookup(self, name) -> type:
        self._load()
        return super().lookup(name)


#: The registered methods, name -> integrator class (read-only; see :mod:`polyseg_mol._registry`).
#: The first read imports the shipped methods' modules.
METHODS = _Methods("method", "method")


def get_integrator(method) -> type[Integrator]:
    """The integrator class registered as ``method``.

    Parameters
    ----------
    method : str
        A key of :data:`METHODS`.

    Returns
    -------
    type[Integrator]

    Raises
    ------
    ValueError
        ``method`` is not registered; the message lists the valid names.
    """
    return METHODS.lookup(method)


def unregister(name: str) -> type[Integrator]:
    """Remove the method ``name`` defined outside this package from :data:`METHODS`; return its class.

    Defining a class with a ``name`` registers it; defining it again in the
    same module (a notebook cell run again) replaces it, and a different
    class of a taken name is refused.  A method defined in a test or a
    notebook is removed with this when it is done with, so that it no longer
    appears among the methods.  The package's own methods cannot be removed.

    Raises
    ------
    ValueError
        ``name`` is not registered, or is one of the package's own methods.
    """
    return METHODS.remove(name, protected=__name__.split(".")[0])


def _undeclared(cls) -> str | None:
    """What a method class must declare and does not: the loop reads these of every method."""
    if not isinstance(cls.name, str) or not cls.name:
        return "a non-empty string name"
    if not isinstance(getattr(cls, "description", None), str):
        return "a description (one line for polyseg methods)"
    declared = {o.name for o in cls.options}
    needed = ["max_steps", *(("rtol", "atol") if cls.adaptive else ())]
    absent = [n for n in needed if n not in declared]
    return f"the option{'s' if len(absent) > 1 else ''} {', '.join(absent)}" if absent else None


class Integrator(abc.ABC):
    """Base class of the integrators: one instance integrates one run of one model.

    A subclass that sets ``name`` is registered in :data:`METHODS`; one
    without (an abstract family, or a variant for a test) is not.  The
    constructor validates the options against :attr:`options` and asks
    :meth:`unsupported` whether the method can serve ``model``, both before
    any work.

    Parameters
    ----------
    model : Model
        The model whose tendency is integrated.
    **options
        Values of the declared :attr:`options`; the others take their defaults.

    Attributes
    ----------
    name : str
        Method name, the key in :data:`METHODS` (class attribute).
    description : str
        One line for ``polyseg methods`` (class attribute).
    options : tuple of Option
        Declared options; every method declares ``max_steps``, and an
        adaptive one ``rtol`` and ``atol`` (class attribute).
    adaptive : bool
        The method controls its local error and takes ``rtol`` and
        ``atol``; the loop then also watches it for stagnation.
    newton : bool
        The method solves implicit stages by Newton's method (or its chord
        variant); the failure analysis then looks for what misleads Newton.
    takes_forcing : bool
        The method passes the time to a numpy RHS, as the time-dependent
        forcing of a manufactured scene needs; the others refuse such a scene.
    compiled : bool
        The time loop or the stages run inside a program compiled by JAX,
        not step by step from Python.
    exact_jacobian : bool
        The Newton matrix is built from the exact Jacobian (automatic
        differentiation), not from difference quotients or an approximation.
    backend : str
        ``"numpy"``, ``"numba"`` or ``"jax"``: what evaluates the RHS; a method with
        a ``backend`` option sets it in :meth:`start`.
    state_range : tuple of float or None
        ``(smallest, largest)`` entry of the state after the last
        :meth:`advance` (NaN where one is not finite), where the stepper
        computed them on the way; None makes the loop compute them.
    settings : dict
        Option name -> value of this run (instance attribute).
    run : Run
        The run's statistics and compile timing, set by the loop before
        :meth:`start` (instance attribute).
    """

    name: ClassVar[str]
    description: ClassVar[str]
    options: ClassVar[tuple[Option, ...]] = ()
    adaptive: ClassVar[bool] = False
    newton: ClassVar[bool] = False
    takes_forcing: ClassVar[bool] = False
    compiled: ClassVar[bool] = False
    exact_jacobian: ClassVar[bool] = False
    backend: ClassVar[str] = "numpy"
    state_range: tuple[float, float] | None = None

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if "name" in cls.__dict__:
            missing = _undeclared(cls)
            if missing:
                raise ValueError(f"method {cls.name!r} must declare {missing}")
            METHODS.add(cls)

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
        self._criterion_seen = None

    @classmethod
    def defaults(cls) -> dict:
        """Option name -> default, of every declared option."""
        return {o.name: o.default for o in cls.options}

    @classmethod
    def unsupported(cls, model, settings) -> str | None:
        """Why this method cannot serve ``model`` with ``settings``, or None.

        Override to refuse a model before any work (the constructor raises a
        ``ValueError`` with the reason); by default every model is served.
        """
        return None

    def _forcing_unsupported(self, model) -> str | None:
        if model.forcing is None or (self.takes_forcing and self.settings.get("backend") != "jax"):
            return None
        takers = [name for name, cls in METHODS.items() if cls.takes_forcing]
        return ("a manufactured scene's source depends on time and this method evaluates an autonomous "
                f"RHS{' on jax' if self.takes_forcing else ''}; use one of {', '.join(takers)} (numpy backend)")

    def integrate(self, phi0, t_eval, t_end, *, steady_tol=None, progress=None):
        """Integrate from ``t = 0`` to ``t_end`` through the one integration loop.

        Parameters
        ----------
        phi0 : ndarray
            Initial state, ``(nz, ns)`` or flat.
        t_eval : array_like
            Output times, increasing, within ``[0, t_end]``.
        t_end : float
            End time.
        steady_tol : float, optional
            Stop where ``int int |dphi/dt| dz ds`` falls to this value.
        progress : callable, optional
            ``progress(t, dt)``, called after every call of :meth:`advance`.

        Returns
        -------
        RawSolution

        Raises
        ------
        SolverError
            The method could not reach ``t_end``.
        """
        from ._loop import integrate

        return integrate(self, phi0, t_eval, t_end, steady_tol=steady_tol, progress=progress)

    # -- the stepping contract ----------------------------------------------------
    @abc.abstractmethod
    def start(self, phi0, t_eval, t_end, steady_tol, run) -> None:
        """Set up the run; sets ``self.y`` to the flat initial state.

        Parameters
        ----------
        phi0 : ndarray
            Flat initial state (length ``nz * ns``), finite.
        t_eval : ndarray
            Output times (a method that computes them itself may use them).
        t_end : float
            End time (also ``self.t_end``).
        steady_tol : float or None
            The steady-state stop, or None.
        run : Run
            The run (also ``self.run``): count work in ``run.stats`` and wrap
            one-off costs (imports, compilation) in ``run.compiling(label)``.
        """

    @abc.abstractmethod
    def advance(self, t_next, budget) -> int:
        """Take one or more steps towards ``self.t_end``.

        Updates ``self.t``, ``self.t_old`` (the start of the last internal
        step) and ``self.y``.

        Parameters
        ----------
        t_next : float
            The next output time; a method that lands on outputs stops there.
        budget : int
            Steps left of ``max_steps``.

        Returns
        -------
        int
            The number of steps taken.

        Raises
        ------
        StepFailure
            The step failed; the loop turns it into a ``SolverError``.
        """

    @abc.abstractmethod
    def state_at(self, t) -> np.ndarray:
        """The flat state at ``t`` in ``[self.t_old, self.t]``, or at an output time landed on.

        Parameters
        ----------
        t : float

        Returns
        -------
        ndarray
            Flat state, length ``nz * ns``.
        """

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
        seen = self._criterion_seen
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
