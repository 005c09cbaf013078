"""polyseg_mol: the polydisperse size-segregation model of Marks, Rognon & Einav (2012)
solved by the method of lines.

Importing the package loads none of its parts: each public name (and
``polyseg_mol.plotting``, the figures, which import matplotlib) is imported
when it is first used, so that ``import polyseg_mol`` costs less than numpy.

Solver decisions (the back end ``backend="auto"`` chose and why, programs
loaded from or compiled past the persistent cache, cache directories
turned off) are logged to the ``polyseg_mol`` logger and its children
(``polyseg_mol.integrators``, ``polyseg_mol.cache``); the package installs
no handler but a ``NullHandler``: ``logging.basicConfig(level=logging.INFO)``
shows them.
"""

import logging
from typing import TYPE_CHECKING

from ._lazy import lazy

__version__ = "0.1.0"

logging.getLogger(__name__).addHandler(logging.NullHandler())

__all__ = ["LIMITERS", "METHODS", "Attempt", "ErrorEstimate", "EstimatePart", "Grid", "Layer", "MethodChoice",
           "Model", "Progress", "Result", "Scene", "SceneError", "SizeClasses", "SolverError", "SteadyStateNotReached",
           "accuracy", "builtin_scenes", "cache", "estimate_error", "exact", "load", "reductions",
           "segregation_time", "solve", "studies", "sweep", "calibration", "sensitivity", "Sensitivity", "fit", "Fit",
           "solve_batch", "convergence", "work_precision", "stability"]

__getattr__, __dir__ = lazy(__name__, {
    "Result": "._result", "load": "._result",
    "Attempt": "._records", "ErrorEstimate": "._records", "EstimatePart": "._records", "MethodChoice": "._records",
    "estimate_error": ".accuracy",
    "SteadyStateNotReached": "._solve", "segregation_time": "._solve", "solve": "._solve",
    "SceneError": ".errors", "SolverError": ".errors",
    "METHODS": ".integrators",
    "Progress": ".io._progress",
    "LIMITERS": ".model", "Grid": ".model", "Model": ".model", "SizeClasses": ".model",
    "Layer": ".problem", "Scene": ".problem", "builtin_scenes": ".problem",
    "convergence": ".studies", "stability": ".studies", "sweep": ".studies", "work_precision": ".studies",
    "solve_batch": ".studies",
    "Fit": ".calibration", "Sensitivity": ".calibration", "fit": ".calibration", "sensitivity": ".calibration",
}, modules={"accuracy": ".accuracy", "calibration": ".calibration", "cache": ".cache", "exact": ".exact",
            "reductions": ".reductions", "studies": ".studies", "plotting": ".io.plotting"})

if TYPE_CHECKING:
    from . import accuracy, cache, calibration, exact, reductions, studies
    from ._records import Attempt, ErrorEstimate, EstimatePart, MethodChoice
    from ._result import Result, load
    from ._solve import SteadyStateNotReached, segregation_time, solve
    from .accuracy import estimate_error
    from .calibration import Fit, Sensitivity, fit, sensitivity
    from .errors import SceneError, SolverError
    from .integrators import METHODS
    from .io import plotting  # noqa: F401 -- not in __all__: a star import loads no matplotlib
    from .io._progress import Progress
    from .model import LIMITERS, Grid, Model, SizeClasses
    from .problem import Layer, Scene, builtin_scenes
    from .studies import convergence, solve_batch, stability, sweep, work_precision
