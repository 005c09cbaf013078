"""polyseg_mol: the polydisperse size-segregation model of Marks, Rognon & Einav (2012)
solved by the method of lines.

Solver decisions (the back end ``backend="auto"`` chose and why, programs
loaded from or compiled past the persistent cache, cache directories
turned off) are logged to the ``polyseg_mol`` logger and its children
(``polyseg_mol.integrators``, ``polyseg_mol.cache``); the package installs
no handler but a ``NullHandler``: ``logging.basicConfig(level=logging.INFO)``
shows them.
"""

import logging

from . import cache, exact, reductions
from ._result import Result, load
from ._solve import SteadyStateNotReached, segregation_time, solve
from .errors import SceneError, SolverError
from .integrators import METHODS
from .io._progress import Progress
from .model import LIMITERS, Grid, Model, SizeClasses
from .problem import Layer, Scene, builtin_scenes
from .studies import convergence, stability, sweep, work_precision

__version__ = "0.1.0"

logging.getLogger(__name__).addHandler(logging.NullHandler())

__all__ = ["LIMITERS", "METHODS", "Grid", "Layer", "Model", "Progress", "Result", "Scene", "SceneError", "SizeClasses",
           "SolverError", "SteadyStateNotReached", "builtin_scenes", "cache", "exact", "load", "reductions",
           "segregation_time", "solve", "studies", "sweep", "convergence",
           "work_precision", "stability"]


def __getattr__(name):
    # polyseg_mol.plotting (the figures, polyseg_mol.io.plotting) imports matplotlib: only when first asked for
    if name == "plotting":
        import importlib

        return importlib.import_module(".io.plotting", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted({*globals(), "plotting"})
