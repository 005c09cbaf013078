"""The integrators: one contract, one registry of method names, one integration loop.

:data:`METHODS` maps every method name to its class (read-only; its first
use imports the modules of the shipped methods, which registers them,
family by family, in the order ``polyseg methods`` lists them; nothing
here is imported before a name of this package is asked for);
:func:`get_integrator` looks one up.
:func:`polyseg_mol.solve` builds the model of a scene, instantiates the
method's class with the model and the options, and calls
:meth:`Integrator.integrate`, which hands the instance to the one
integration loop.

Writing an integrator
---------------------
A method is a subclass of :class:`Integrator`, defined anywhere (inside
this package or not):

1. **Name it.**  ``name`` (the key in :data:`METHODS`; setting it on a class
   registers the class: defining it again in the same module replaces it, a
   different class under a taken name is refused) and ``description`` (one
   line for ``polyseg methods``).  A base class for a family leaves ``name``
   unset and is not registered.
2. **Declare what it can do**, as class attributes that the loop, the
   failure analysis and callers read (never the name): ``adaptive`` (it
   controls its error; it then declares ``rtol`` and ``atol``), ``newton``
   (it solves implicit stages by Newton's method), ``takes_forcing`` (it
   passes the time to a numpy RHS, as a manufactured scene's forcing
   needs), ``compiled`` (its stages or time loop run as a compiled JAX
   program), ``exact_jacobian`` and ``backend``.  All default to the
   plain case: fixed-step, explicit, numpy.
3. **Declare its options** as a tuple of :class:`Option` (:class:`Real`,
   :class:`Integer`, :class:`Choice`, :class:`Flag`; :func:`tolerances`
   and :func:`max_steps` give the common ones).  Every method declares
   ``max_steps`` (and an adaptive one ``rtol`` and ``atol``): a class
   without them is refused when it is defined.  The constructor validates
   the values, then asks
   :meth:`Integrator.unsupported` whether the method can serve the model;
   both fail with a ``ValueError`` before any work.
4. **Implement the stepping contract** that the loop drives:
   :meth:`~Integrator.start` (set up from the initial state; sets
   ``self.y``), :meth:`~Integrator.advance` (one or more steps towards
   ``self.t_end``, no further than the next output time if the method
   lands on outputs; updates ``self.t``, ``self.t_old`` and ``self.y``;
   returns the steps taken; raises :class:`StepFailure` with a reason and
   a suggestion when it cannot go on, ``from`` the back end's exception
   where one was raised) and :meth:`~Integrator.state_at`
   (the state at a time inside the last step).  Override
   :meth:`~Integrator.criterion`, :meth:`~Integrator.crossing` or
   :meth:`~Integrator.last_step` where the method knows them more cheaply
   than the defaults.

The loop sets ``self.run`` (a :class:`Run`) and ``self.t_end`` before
``start``.  It owns everything else: the outputs, the steady-state stop,
``max_steps``, the NaN and Inf check, stagnation of adaptive methods,
numpy's floating-point errors (counted, not warned about one by one),
progress, the statistics (:data:`STAT_KEYS`; an integrator adds its own
counts to ``run.stats`` and wraps one-off costs such as compilation in
``run.compiling(label)``) and the :class:`~polyseg_mol.SolverError` that
carries them.  It returns a :class:`RawSolution`.  A method defined outside
the package is removed from the registry with :func:`unregister`.

:data:`BACKENDS` lists the values of the ``backend`` option of the methods
that can evaluate their RHS with numpy or JAX.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from .._lazy import lazy

__all__ = ["BACKENDS", "METHODS", "STAT_KEYS", "Choice", "Flag", "Integer", "Integrator", "Option", "RawSolution",
           "Real", "Run", "StepFailure", "get_integrator", "max_steps", "tolerances", "unregister"]

__getattr__, __dir__ = lazy(__name__, {
    "BACKENDS": "._backend",
    "METHODS": "._base", "Integrator": "._base", "get_integrator": "._base", "unregister": "._base",
    "StepFailure": "._failures",
    "STAT_KEYS": "._loop", "RawSolution": "._loop", "Run": "._loop",
    **dict.fromkeys(["Choice", "Flag", "Integer", "Option", "Real", "max_steps", "tolerances"], "._options"),
})

if TYPE_CHECKING:
    from ._backend import BACKENDS
    from ._base import METHODS, Integrator, get_integrator, unregister
    from ._failures import StepFailure
    from ._loop import STAT_KEYS, RawSolution, Run
    from ._options import Choice, Flag, Integer, Option, Real, max_steps, tolerances
