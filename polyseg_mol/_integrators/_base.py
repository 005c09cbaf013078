"""The contract every integrator adapter implements.

An adapter

1. is constructed as ``Adapter(model, **options)`` and rejects unknown or
   invalid options with a ``ValueError`` naming the option;
2. implements ``integrate(phi0, t_eval, t_end, steady_tol, progress)``,
   integrating ``dphi/dt = tendency(phi)`` from ``t = 0`` to ``t_end`` and
   returning a :class:`RawSolution` with the state at every ``t_eval`` (all
   in ``[0, t_end]``), time first;
3. stops early when ``steady_tol`` is given and the paper's criterion
   ``int int |dphi/dt| dz ds`` falls to it, reporting the crossing time as
   ``t_steady`` and appending the state there;
4. counts its work in the unified statistics of :data:`STAT_KEYS`;
5. raises :class:`~polyseg_mol.SolverError` when it cannot reach ``t_end``
   (never returns a truncated solution);
6. calls ``progress(t)`` now and then when ``progress`` is not None.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field

import numpy as np

STAT_KEYS = ("steps", "rejected_steps", "rhs_evals", "jac_evals", "linear_solves",
             "wall_time", "compile_time")


def empty_stats() -> dict:
    return {k: (0.0 if k.endswith("time") else 0) for k in STAT_KEYS}


@dataclass
class RawSolution:
    """What an adapter returns: times, flat states (nt, N), stats, steady time."""

    t: np.ndarray
    y: np.ndarray
    stats: dict = field(default_factory=empty_stats)
    t_steady: float | None = None


class Integrator(abc.ABC):
    """Base class of the integrator adapters."""

    #: method names this adapter serves
    names: tuple[str, ...] = ()
    #: option names accepted by the constructor, with defaults
    defaults: dict = {}

    def __init__(self, model, method: str, **options):
        unknown = set(options) - set(self.defaults)
        if unknown:
            allowed = ", ".join(self.defaults) or "none"
            raise ValueError(f"option {sorted(unknown)[0]!r} is not understood by method "
                             f"{method!r}; allowed options: {allowed}")
        self.model = model
        self.method = method
        self.options = {**self.defaults, **options}

    @abc.abstractmethod
    def integrate(self, phi0, t_eval, t_end, *, steady_tol=None, progress=None) -> RawSolution:
        """Integrate from 0 to ``t_end``; see the module docstring."""
