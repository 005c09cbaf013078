"""Studies built on one sweep engine: runs over swept scenes and settings, locally or on dask.

See ``docs/studies.md``.
"""

from typing import TYPE_CHECKING

from .._lazy import lazy

__all__ = ["QUANTITIES", "STATUSES", "Convergence", "StabilityMap", "Study", "WorkPrecision", "cfl_limits",
           "convergence", "extreme_scenes", "solve_batch", "stability", "sweep", "work_precision"]

__getattr__, __dir__ = lazy(__name__, {
    "Convergence": "._convergence", "convergence": "._convergence",
    "Study": "._protocol",
    "StabilityMap": "._stability", "cfl_limits": "._stability", "extreme_scenes": "._stability",
    "stability": "._stability",
    "solve_batch": "._batch",
    "sweep": "._sweep",
    "WorkPrecision": "._work_precision", "work_precision": "._work_precision",
    "QUANTITIES": "._worker", "STATUSES": "._worker",
})

if TYPE_CHECKING:
    from ._batch import solve_batch
    from ._convergence import Convergence, convergence
    from ._protocol import Study
    from ._stability import StabilityMap, cfl_limits, extreme_scenes, stability
    from ._sweep import sweep
    from ._work_precision import WorkPrecision, work_precision
    from ._worker import QUANTITIES, STATUSES
