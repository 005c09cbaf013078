"""Which implementation evaluates the RHS of a method that can use more than one.

A method that needs only the RHS (``cvode``, the ``scipy-*`` steppers, the
explicit ``tvd`` schemes) or the RHS and Jacobian-vector products
(``cvode-gmres``: difference quotients of the RHS, or JAX's forward mode)
can evaluate them with

- ``"numpy"``: the array-namespace reference, :meth:`Model.tendency`;
- ``"numba"``: the same arithmetic as compiled loops
  (:mod:`polyseg_mol.model._numba`), for the package's own terms, shear
  profiles and limiters and any scene without a manufactured forcing;
- ``"jax"``: the reference traced and compiled by JAX (not for the ``tvd``
  schemes, whose compiled form is the ``tvd-jax`` methods).

A compiled RHS is faster per call, but a fresh process first pays for
importing its library and for compiling or loading the kernel from the
disk cache (:mod:`polyseg_mol.cache`), which is more than a whole solve of a
small system costs.  ``backend="auto"`` therefore uses numpy below
:data:`NUMBA_FROM_UNKNOWNS` unknowns (:data:`STIFF_NUMBA_FROM_UNKNOWNS` for an
implicit solve) and numba from there on, where the kernel computes the
model; for a model it does not compute, numpy below
:data:`JAX_FROM_UNKNOWNS` unknowns and JAX from there on, and numpy for a
manufactured scene, whose forcing is evaluated with numpy.  ``"numpy"``,
``"numba"`` and ``"jax"`` force one (``"numba"`` is refused, with the reason,
for a model the kernel does not compute).  ``docs/integrators.md`` gives the
measurements behind the switches.  The choice and its reason are logged
(``INFO`` on the ``polyseg_mol.integrators._backend`` logger) when ``auto``
made it.
"""

from __future__ import annotations

import logging

from ..model._jax import compiled
from ..model._numba import kernels, numba_rhs
from ..model._numba import unsupported as numba_unsupported
from ._options import Choice

#: unknowns (nz * ns) from which ``backend="auto"`` uses the numba kernel where it computes the model.  A
#: fresh process first pays for numba (its import and set-up, the kernel loaded from the disk cache: about a
#: second); from here the RHS calls of an explicit run, or of the solves of a sweep, save more than that,
#: while one stiff solve in a fresh process breaks even at a few times this size (its compile-free time is
#: shorter at any size).  Per-call times: comparisons/bench_kernels.py; the first use was timed in fresh
#: processes, from a cold and a warm disk cache.
NUMBA_FROM_UNKNOWNS = 5_000

#: the same switch for one implicit solve (cvode, cvode-gmres, scipy-*), whose fewer RHS calls repay numba's
#: first use in a fresh process only on larger systems: cvode-gmres on the integrator benchmark's scene at
#: rtol 1e-5, each run a fresh process with a warm disk cache, was 8 % slower end to end on numba at
#: 8000 unknowns and 32 % faster at 20 000 (comparisons/bench_speed.py's child, with backend= forced)
STIFF_NUMBA_FROM_UNKNOWNS = 10_000

#: unknowns (nz * ns) from which ``backend="auto"`` compiles with JAX a model the numba kernel does not compute
JAX_FROM_UNKNOWNS = 100_000

#: values of the ``backend`` option
BACKENDS = ("auto", "numpy", "jax", "numba")

log = logging.getLogger(__name__)


def backend_option(choices: tuple[str, ...] = BACKENDS) -> Choice:
    """The ``backend`` option of a method that can evaluate its RHS in more than one way."""
    return Choice("backend", "auto", f"RHS on {', '.join(c for c in choices if c != 'auto')}; auto: numba from "
                  f"{NUMBA_FROM_UNKNOWNS} unknowns (explicit) or {STIFF_NUMBA_FROM_UNKNOWNS} (implicit) where it "
                  "computes the model, else numpy", choices=choices)


def resolve(model, requested: str, implicit: bool = False) -> str:
    """``"numpy"``, ``"numba"`` or ``"jax"`` for ``model``, given the ``backend`` option; ``auto`` uses
    numba from :data:`NUMBA_FROM_UNKNOWNS` unknowns, or :data:`STIFF_NUMBA_FROM_UNKNOWNS` for an
    ``implicit`` solve.

    Raises
    ------
    ValueError
        ``requested`` is ``"numba"`` and the kernel does not compute the
        model (the message says why: a term or shear profile defined
        outside the package, a manufactured forcing, numba not installed).
    """
    if requested == "numba":
        reason = numba_unsupported(model)
        if reason is not None:
            raise ValueError(f"option 'backend': 'numba' cannot evaluate this model's RHS: {reason}; "
                             "use backend='auto' or 'numpy'")
    if requested != "auto":
        log.debug("backend %r, as requested", requested)
        return requested
    if model.forcing is not None:
        log.info("backend='auto' chose numpy: a manufactured scene's forcing is evaluated with numpy")
        return "numpy"
    n = model.n_unknowns
    reason = numba_unsupported(model)
    if reason is None:
        name = "STIFF_NUMBA_FROM_UNKNOWNS" if implicit else "NUMBA_FROM_UNKNOWNS"
        numba_from = globals()[name]
        chosen = "numba" if n >= numba_from else "numpy"
        log.info("backend='auto' chose %s: %d unknowns (nz x ns) %s %s = %d", chosen, n,
                 ">=" if chosen == "numba" else "<", name, numba_from)
        return chosen
    chosen = "jax" if n >= JAX_FROM_UNKNOWNS else "numpy"
    log.info("backend='auto' chose %s: %d unknowns (nz x ns) %s JAX_FROM_UNKNOWNS = %d (no numba kernel: %s)",
             chosen, n, ">=" if chosen == "jax" else "<", JAX_FROM_UNKNOWNS, reason)
    return chosen


def numba_function(model, run, y0):
    """The model's :class:`~polyseg_mol.model._numba.NumbaRHS`; importing numba the first time counts as the
    run's compile time (``"import numba"``), and so does compiling the kernel or loading it from the disk
    cache (``"numba rhs"``), which its first call in the process does."""
    run.first_time(kernels, "import numba")
    f = numba_rhs(model)
    if not f.compiled:
        with run.compiling("numba rhs"):
            f(y0)
    return f


def rhs_function(model, backend: str, run, y0):
    """The flat RHS ``f(y, t)`` on ``backend``; importing and compiling count as the run's compile time."""
    if backend == "numpy":
        return model.flat_tendency
    if backend == "numba":
        return numba_function(model, run, y0)
    run.jax()
    f = compiled(model)
    run.warm("rhs", f, y0)
    return lambda y, t=None: f(y)
