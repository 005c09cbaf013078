"""Studies built on one sweep engine: runs over swept scenes and settings, locally or on dask.

See ``docs/studies.md``.
"""

from ._convergence import Convergence, convergence
from ._protocol import Study
from ._stability import StabilityMap, cfl_limits, extreme_scenes, stability
from ._sweep import sweep
from ._work_precision import WorkPrecision, work_precision
from ._worker import QUANTITIES, STATUSES

__all__ = ["QUANTITIES", "STATUSES", "Convergence", "StabilityMap", "Study", "WorkPrecision", "cfl_limits",
           "convergence", "extreme_scenes", "stability", "sweep", "work_precision"]
