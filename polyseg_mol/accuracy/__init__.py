"""Accuracy on request: error estimates of a run, runs chosen for a requested error, ``method="auto"``.

- :func:`estimate_error`: a run's time and space errors, estimated apart
  from extra runs (a tighter time integration on the same grid; coarser
  grids), each part saying how it was obtained, what it cost, and where its
  assumptions fail instead of giving a number.
- :func:`solve_to_error`: ``solve(scene, error=...)``: the method and
  tolerance (and with ``space=True`` the grid) of least predicted cost
  for the requested error, from what the package measured of each method.
- :func:`solve_auto`: ``solve(scene, method="auto")``: a method chosen from
  the scene, with a fall-back chain on :class:`~polyseg_mol.SolverError`;
  :func:`candidates` gives the chain without running it.

docs/choosing-a-method.md explains the choices, docs/verification.md shows
the estimates against true errors.
"""

from typing import TYPE_CHECKING

from .._lazy import lazy

__all__ = ["Candidate", "candidates", "estimate_error", "solve_auto", "solve_to_error"]

__getattr__, __dir__ = lazy(__name__, {
    "estimate_error": "._estimate", "solve_to_error": "._request",
    "Candidate": "._auto", "candidates": "._auto", "solve_auto": "._auto",
})

if TYPE_CHECKING:
    from ._auto import Candidate, candidates, solve_auto
    from ._estimate import estimate_error
    from ._request import solve_to_error
