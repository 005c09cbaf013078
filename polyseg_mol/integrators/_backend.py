"""Which array library evaluates the RHS of a method that can use either.

A method that needs only the RHS (``cvode``, the ``scipy-*`` steppers) or
the RHS and Jacobian-vector products (``cvode-gmres``) can evaluate them with
numpy or with programs compiled by JAX.  A compiled RHS is faster per
call, but a fresh process first pays for importing JAX and for compiling or
loading its programs, which is more than a whole solve of a small system
costs.  ``backend="auto"`` therefore uses numpy below
:data:`JAX_FROM_UNKNOWNS` unknowns and JAX from there on; ``"numpy"`` and
``"jax"`` force either.  ``docs/integrators.md`` gives the measurements
behind the switch.  The choice and its reason are logged (``INFO`` on the
``polyseg_mol.integrators._backend`` logger) when ``auto`` made it.
"""

from __future__ import annotations

import logging

from ..model._jax import compiled
from ._options import Choice

#: unknowns (nz * ns) from which ``backend="auto"`` compiles with JAX
JAX_FROM_UNKNOWNS = 100_000

#: values of the ``backend`` option
BACKENDS = ("auto", "numpy", "jax")

log = logging.getLogger(__name__)


def backend_option() -> Choice:
    """The ``backend`` option of a method that can run on numpy or JAX."""
    return Choice("backend", "auto", f"RHS on numpy or jax; auto: numpy below {JAX_FROM_UNKNOWNS} unknowns",
                  choices=BACKENDS)


def resolve(model, requested: str) -> str:
    """``"numpy"`` or ``"jax"`` for ``model``, given the ``backend`` option.

    A manufactured scene's forcing is evaluated with numpy, so ``auto`` picks numpy for it.
    """
    if requested != "auto":
        log.debug("backend %r, as requested", requested)
        return requested
    if model.forcing is not None:
        log.info("backend='auto' chose numpy: a manufactured scene's forcing is evaluated with numpy")
        return "numpy"
    n = model.n_unknowns
    chosen = "jax" if n >= JAX_FROM_UNKNOWNS else "numpy"
    log.info("backend='auto' chose %s: %d unknowns (nz x ns) %s JAX_FROM_UNKNOWNS = %d", chosen, n,
             ">=" if chosen == "jax" else "<", JAX_FROM_UNKNOWNS)
    return chosen


def rhs_function(model, backend: str, run, y0):
    """The flat RHS ``f(y, t)`` on ``backend``; compiling it counts as the run's compile time."""
    if backend == "numpy":
        return model.flat_tendency
    run.jax()
    f = compiled(model)
    run.warm("rhs", f, y0)
    return lambda y, t=None: f(y)
