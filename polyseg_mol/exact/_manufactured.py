"""The exact solution of a manufactured scene (the forcing that makes it exact is
:mod:`polyseg_mol.model._forcing`)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..errors import SceneError
from ..model._forcing import SOLUTIONS, Forcing
from ..model._model import Model
from ..model._physics import Physics


class ManufacturedSolution:
    """The exact solution of a manufactured scene, for any grid.

    Built by :func:`manufactured`.  ``phi(z, t)`` gives point values,
    ``cell_averages(nz, t)`` exact cell averages, ``source_and_walls(nz, t)``
    the forcing a run on ``nz`` cells carries.
    """

    valid_until = math.inf
    steady = False

    def __init__(self, scene):
        if scene.manufactured is None:
            raise SceneError("verification.manufactured: the scene names no manufactured solution; "
                             f"choose one of {', '.join(SOLUTIONS)}")
        self.physics = Physics.of(scene)
        self.name = f"manufactured solution {scene.manufactured!r}"
        self.forcing = Model.from_scene(scene).forcing

    def on(self, nz: int) -> Forcing:
        """The forcing of a run on ``nz`` cells."""
        return dataclasses.replace(self.forcing, nz=nz)

    def phi(self, z, t) -> np.ndarray:
        """Point values at heights ``z`` and time ``t``, shape (len(z), ns)."""
        f = self.forcing
        return f.solution(np.atleast_1d(np.asarray(z, dtype=float)), t, np.asarray(f.s), np.asarray(f.w), np)

    def cell_averages(self, nz: int, t) -> np.ndarray:
        """Exact averages over ``nz`` equal cells at time ``t``, shape (nz, ns)."""
        return self.on(nz).cell_averages(float(t))

    def source_and_walls(self, nz: int, t):
        """``(S, F_walls)`` of a run on ``nz`` cells: cell sources (nz, ns), fluxes through z = 0, 1 (2, ns)."""
        return self.on(nz).source_and_walls(t)

    def incompatibility(self, scene) -> str | None:
        """Why a run of ``scene`` cannot be compared with this solution, or None."""
        if scene.manufactured != self.forcing.name:
            return f"it is not the manufactured scene {self.forcing.name!r}"
        return None


def manufactured(scene) -> ManufacturedSolution:
    """The manufactured solution a scene names (``verification.manufactured``).

    Raises
    ------
    SceneError
        If the scene names none, or its model has a term that declares no
        continuous flux (:attr:`~polyseg_mol.model._term.Term.manufactured`).
    """
    return ManufacturedSolution(scene)
