"""Exact references for verification: steady states, Riemann problems, manufactured solutions.

Each reference gives exact cell averages on any grid, and :func:`error`
compares one with a :class:`~polyseg_mol.Result` in the L1, L2 and max norms
(cell averages against cell averages).  See ``docs/verification.md``.
"""

from typing import TYPE_CHECKING

from .._lazy import lazy

__all__ = ["SOLUTIONS", "ErrorNorms", "ManufacturedSolution", "RiemannSolution", "SteadyState", "error",
           "manufactured", "riemann", "steady_state"]

__getattr__, __dir__ = lazy(__name__, {
    "ErrorNorms": "._error", "error": "._error",
    "SOLUTIONS": "._manufactured", "ManufacturedSolution": "._manufactured", "manufactured": "._manufactured",
    "RiemannSolution": "._riemann", "riemann": "._riemann",
    "SteadyState": "._steady", "steady_state": "._steady",
})

if TYPE_CHECKING:
    from ._error import ErrorNorms, error
    from ._manufactured import SOLUTIONS, ManufacturedSolution, manufactured
    from ._riemann import RiemannSolution, riemann
    from ._steady import SteadyState, steady_state
