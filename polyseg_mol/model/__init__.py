"""The discrete model: grid and size classes, physics, shear profiles, terms, operators, the one RHS of eq. 3.2.

A new term is one subclass of :class:`Term` (it registers in :data:`TERMS`,
and a scene switches it on as ``physics.terms.<name>``); a new shear profile
is one subclass of :class:`ShearProfile` (registered in :data:`PROFILES`,
named by ``physics.shear``).

Reads a scene by its attributes only; it never imports the layers above it
(``problem``, ``linalg``, ``integrators``, ...).
"""

from ._grid import Grid, SizeClasses
from ._limiters import LIMITERS
from ._model import Model, model_and_initial_state
from ._physics import Physics
from ._shear import PROFILES, ShearProfile
from ._term import TERMS, Term

__all__ = ["LIMITERS", "PROFILES", "TERMS", "Grid", "Model", "Physics", "ShearProfile", "SizeClasses", "Term",
           "model_and_initial_state"]
