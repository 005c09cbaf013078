"""The discrete model: grid and size classes, physics terms, operators, the one RHS of eq. 3.2.

Reads a scene by its attributes only; it never imports the layers above it
(``problem``, ``linalg``, ``integrators``, ...).
"""

from ._grid import Grid, SizeClasses
from ._limiters import LIMITERS
from ._model import Model, model_and_initial_state

__all__ = ["LIMITERS", "Grid", "Model", "SizeClasses", "model_and_initial_state"]
