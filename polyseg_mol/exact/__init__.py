"""Exact references for verification: steady states, Riemann problems, manufactured solutions.

Each reference gives exact cell averages on any grid, and :func:`error`
compares one with a :class:`~polyseg_mol.Result` in the L1, L2 and max norms
(cell averages against cell averages).  See ``docs/verification.md``.
"""

from ._error import ErrorNorms, error
from ._manufactured import SOLUTIONS, ManufacturedSolution, manufactured
from ._riemann import RiemannSolution, riemann
from ._steady import SteadyState, steady_state

__all__ = ["SOLUTIONS", "ErrorNorms", "ManufacturedSolution", "RiemannSolution", "SteadyState", "error",
           "manufactured", "riemann", "steady_state"]
