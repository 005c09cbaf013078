"""Integrators behind one registry of method names (:data:`METHODS`, read-only).

Each module defines one family; importing it registers its methods, in this order.
"""

from __future__ import annotations

# isort: off
from . import _tvd, _tvd_jax  # noqa: F401 -- registers the methods
from .sundials import _cvode, _ida  # noqa: F401
from . import _scipy  # noqa: F401
from .diffrax import _integrator  # noqa: F401
# isort: on
from ._backend import BACKENDS
from ._base import METHODS, Integrator, get_integrator
from ._loop import STAT_KEYS, RawSolution

__all__ = ["BACKENDS", "METHODS", "STAT_KEYS", "Integrator", "RawSolution", "get_integrator"]
