"""The paper's explicit TVD scheme and its strong-stability-preserving relatives.

``tvd`` is forward Euler on the limited finite-volume flux, eq. 4.1 of the
paper; ``tvd-ssprk2`` and ``tvd-ssprk3`` are the SSPRK(2,2) and SSPRK(3,3)
Runge-Kutta methods of Shu & Osher, convex combinations of forward-Euler
steps that keep the TVD property at the same step bound.  The step is
recomputed every step from the combined bound

    dt = cfl / (max|v| / dz + 2 D / dz^2)

and shortened to land exactly on every output time.
"""

from __future__ import annotations

import math
import time

import numpy as np

from .._diagnostics import crossing_time, steady_criterion
from .._errors import SolverError
from .._operators import tendency_and_speed
from ._base import Integrator, RawSolution, empty_stats

# Shu-Osher form: stage k is a * phi_n + b * (u + dt L(u)) with u the last stage.
_SCHEMES = {
    "tvd": ((),),
    "tvd-ssprk2": ((), (0.5, 0.5)),
    "tvd-ssprk3": ((), (0.75, 0.25), (1.0 / 3.0, 2.0 / 3.0)),
}


class TVD(Integrator):
    """Explicit TVD integrators: ``tvd`` (forward Euler), ``tvd-ssprk2``, ``tvd-ssprk3``.

    Options
    -------
    cfl : float
        Fraction of the stable step, in (0, 1]; default 0.4.
    max_steps : int
        Steps allowed before giving up; default 10 000 000.
    """

    names = tuple(_SCHEMES)
    defaults = {"cfl": 0.4, "max_steps": 10_000_000}
    schemes = _SCHEMES

    def __init__(self, model, method, **options):
        super().__init__(model, method, **options)
        cfl = self.options["cfl"]
        if isinstance(cfl, bool) or not isinstance(cfl, (int, float)) or not 0 < cfl <= 1:
            raise ValueError(f"option 'cfl' must be a number in (0, 1], got {cfl!r}")
        steps = self.options["max_steps"]
        if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 0:
            raise ValueError(f"option 'max_steps' must be a non-negative integer, got {steps!r}")
        self.stages = self.schemes[method]

    def stable_step(self, speed):
        dz = self.model.grid.dz
        rate = speed / dz + 2.0 * self.model.D / dz**2
        return math.inf if rate == 0 else self.options["cfl"] / rate

    def integrate(self, phi0, t_eval, t_end, *, steady_tol=None, progress=None):
        model, stats = self.model, empty_stats()
        L = lambda u: tendency_and_speed(model, u, np)  # noqa: E731
        start = time.perf_counter()
        t, phi = 0.0, np.array(phi0, dtype=float)
        out_t, out_y = [], []
        targets = list(t_eval)
        prev_t, prev_crit, prev_phi = None, None, None
        while True:
            while targets and targets[0] <= t:
                out_t.append(targets.pop(0))
                out_y.append(phi.reshape(-1).copy())
            dphi, speed = L(phi)
            stats["rhs_evals"] += 1
            if steady_tol is not None:
                crit = float(steady_criterion(model, dphi))
                if crit <= steady_tol:
                    state = phi
                    if prev_t is not None:  # crossing and state linear within the last step
                        ts = crossing_time([prev_t, t], [prev_crit, crit], steady_tol)
                        theta = (ts - prev_t) / (t - prev_t)
                        state = prev_phi + theta * (phi - prev_phi)
                        while out_t and out_t[-1] > ts:
                            out_t.pop()
                            out_y.pop()
                    else:
                        ts = t
                    out_t.append(ts)
                    out_y.append(state.reshape(-1).copy())
                    return self._finish(out_t, out_y, stats, start, ts)
                prev_t, prev_crit, prev_phi = t, crit, phi
            if t >= t_end:
                break
            if stats["steps"] >= self.options["max_steps"]:
                raise SolverError(self.method, t, self._timed(stats, start), "too many steps",
                                  "raise max_steps or shorten t_end")
            dt = self.stable_step(float(speed))
            stop = min(targets[0] if targets else t_end, t_end)
            if t + dt >= stop or not math.isfinite(dt):
                dt, t_new = stop - t, stop
            else:
                t_new = t + dt
            phi = self._step(phi, dphi, dt, L, stats)
            stats["steps"] += 1
            if not np.all(np.isfinite(phi)):
                raise SolverError(self.method, t, self._timed(stats, start),
                                  "the state became NaN or infinite",
                                  "lower cfl or check the scene's parameters")
            t = t_new
            if progress is not None and stats["steps"] % 200 == 0:
                progress(t)
        return self._finish(out_t, out_y, stats, start, None)

    def _step(self, phi, dphi, dt, L, stats):
        u = phi + dt * dphi
        for a, b in self.stages[1:]:
            du, _ = L(u)
            stats["rhs_evals"] += 1
            u = a * phi + b * (u + dt * du)
        return u

    @staticmethod
    def _timed(stats, start):
        stats["wall_time"] = time.perf_counter() - start
        return stats

    def _finish(self, out_t, out_y, stats, start, t_steady):
        self._timed(stats, start)
        return RawSolution(t=np.asarray(out_t, dtype=float), y=np.asarray(out_y),
                           stats=stats, t_steady=t_steady)
