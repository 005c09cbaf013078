"""Integrators behind one registry of method names (:data:`METHODS`, read-only).

Each module defines one family; importing it registers its methods.
"""

from __future__ import annotations

from . import _cvode, _diffrax, _ida, _scipy, _tvd, _tvd_jax  # noqa: F401 -- registers the methods
from ._base import METHODS, Integrator, get_integrator
from ._loop import STAT_KEYS, RawSolution

__all__ = ["METHODS", "STAT_KEYS", "Integrator", "RawSolution", "get_integrator"]
