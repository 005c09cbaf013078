"""polyseg_mol: the polydisperse size-segregation model of Marks, Rognon & Einav (2012)
solved by the method of lines."""

from . import cache, exact, reductions
from ._result import Result, load
from ._solve import SteadyStateNotReached, segregation_time, solve
from .errors import SceneError, SolverError
from .integrators import METHODS
from .model import LIMITERS, Grid, Model, SizeClasses
from .problem import Layer, Scene, builtin_scenes
from .studies import convergence, stability, sweep, work_precision

__version__ = "0.1.0"

__all__ = ["LIMITERS", "METHODS", "Grid", "Layer", "Model", "Result", "Scene", "SceneError", "SizeClasses",
           "SolverError", "SteadyStateNotReached", "builtin_scenes", "cache", "exact", "load", "reductions",
           "segregation_time", "solve", "studies", "sweep", "convergence",
           "work_precision", "stability"]
