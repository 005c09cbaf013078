"""The paper's explicit TVD scheme and its strong-stability-preserving relatives.

``tvd`` is forward Euler on the limited finite-volume flux, eq. 4.1 of the
paper; ``tvd-ssprk2`` and ``tvd-ssprk3`` are the SSPRK(2,2) and SSPRK(3,3)
Runge-Kutta methods of Shu & Osher, convex combinations of forward-Euler
steps that keep the TVD property at the same step bound.  The step is
recomputed every step from the model's terms (:meth:`Model.tendency_and_rate`)

    dt = cfl / (max|v| / dz + 2 D / dz^2)

and shortened to land exactly on every output time.  The step also predicts
the cost of the run: at the start and after every step, the steps taken plus
``(t_end - t) / dt`` must stay within ``max_steps``, with ``dt`` the smaller of
the current stable step and that of a separated mixture
(:meth:`Model.separated_rate`: as the grains sort, a trace of coarse grains
in a layer of fines moves at ``C sqrt(1 - z) / s_min (s_max / s_min - 1)``,
so a size ratio of 100 shrinks the step 5000-fold).  A scene that would take
hours fails at once with the estimate (a steady-state stop may end a run
sooner than ``t_end``; the estimate does not count on it).  The steady-state
crossing is located linearly in the criterion within the last step, and the
state there linearly between the step's end points.
"""

from __future__ import annotations

import functools
import math
from typing import ClassVar

import numpy as np

from ..model._diagnostics import crossing_time, steady_criterion
from ..model._numba import unsupported as numba_unsupported
from ._backend import backend_option, numba_function, resolve
from ._base import Integrator
from ._failures import StepFailure
from ._options import Real, max_steps

# Shu-Osher form: stage k is a * phi_n + b * (u + dt L(u)) with u the last stage, whose L is
# taken at t + c dt (the abscissae c matter only for a manufactured scene's forcing).
EULER = ((),)
SSPRK2 = ((), (0.5, 0.5, 1.0))
SSPRK3 = ((), (0.75, 0.25, 1.0), (1.0 / 3.0, 2.0 / 3.0, 0.5))

CFL = Real("cfl", 0.4, "fraction of the stable explicit step", low=0.0, high=1.0, closed_high=True)
TVD_OPTIONS = (CFL, max_steps(100_000), backend_option(("auto", "numpy", "numba")))


def _euler(phi, dt, dphi):
    return phi + dt * dphi


def _convex(a, phi, b, u, dt, du):
    return a * phi + b * (u + dt * du)


def _numba_step(run, kernel, phi, dphi, stages):
    """``kernel.step`` (:meth:`~polyseg_mol.model._numba.NumbaRHS.step`: a whole step in one compiled
    call), compiled or loaded from the disk cache on first use in the process as ``"numba stages"``."""
    if not kernel.step_compiled:
        with run.compiling("numba stages"):
            kernel.step(phi, dphi, 0.0, stages)
    return kernel.step


class ExplicitTVD(Integrator):
    """Explicit TVD schemes in Shu-Osher form, stepped from Python with numpy arrays.

    Options
    -------
    cfl : float
        Fraction of the stable step, in (0, 1]; default 0.4.
    max_steps : int
        Steps allowed over the whole run, taken or predicted from the
        stable step; default 100 000.
    backend : {"auto", "numpy", "numba"}
        Implementation of the RHS and its step rate (see :mod:`._backend`):
        the numpy reference or the compiled kernel, which gives the same
        numbers to round-off; ``auto`` by the number of unknowns.
    """

    #: Shu-Osher stages ``(a, b, c)`` after the first forward-Euler stage
    stages: ClassVar[tuple]
    options = TVD_OPTIONS
    takes_forcing = True

    @classmethod
    def unsupported(cls, model, settings):
        reason = numba_unsupported(model) if settings.get("backend") == "numba" else None
        return None if reason is None else f"option 'backend': 'numba' cannot evaluate its RHS: {reason}"

    def start(self, y0, t_eval, t_end, steady_tol, run):
        self.backend = resolve(self.model, self.settings["backend"])
        self.phi = self.prev_phi = y0.reshape(self.shape).copy()
        self.y = self.phi.reshape(-1)
        self._step = None
        if self.backend == "numba":
            kernel = numba_function(self.model, run, y0)
            self._evaluate = lambda u, t: kernel.tendency_and_rate(u)
            self.dphi, self.rate = self._tendency(self.phi, 0.0)
            if kernel.fused:  # a whole step in one compiled call
                stages = np.array([(a, b) for a, b, _ in self.stages[1:]], dtype=float).reshape(-1, 2)
                step = _numba_step(run, kernel, self.phi, self.dphi, stages)
                work = (np.empty(self.shape), np.empty(self.shape))

                def fused(dt):  # the new state into the old prev_phi's array, the tendency in place
                    out = self.prev_phi if self.prev_phi is not self.phi else np.empty(self.shape)
                    return step(self.phi, self.dphi, dt, stages, out, self.dphi, work)
                self._step = fused
        else:
            self._evaluate = lambda u, t: self.model.tendency_and_rate(u, np, t=t)
            self.dphi, self.rate = self._tendency(self.phi, 0.0)
        self.steady = steady_tol is not None
        self.crit = self.crit_old = self._criterion(self.dphi)
        self.check_cost()

    def check_cost(self, steps_now: int = 0) -> None:
        """Fail when the steps taken (and ``steps_now`` not yet counted) plus those the
        current stable step needs to reach ``t_end`` exceed ``max_steps``."""
        rate, cfl, limit = float(self.rate), self.settings["cfl"], self.settings["max_steps"]
        separated = self.separated_rate
        worst = max(rate, separated)
        if not (worst > 0 and math.isfinite(worst)):
            return
        taken = self.run.stats["steps"] + steps_now
        predicted = taken + (self.t_end - self.t) * worst / cfl
        if predicted > limit:
            later = f", {cfl / separated:.3g} once the mixture separates" if separated > rate else ""
            raise StepFailure(
                f"the stable step is {cfl / rate:.3g} at t = {self.t:.4g}{later}: about {predicted:.3g} steps "
                f"to reach t_end = {self.t_end:g}, more than max_steps = {limit}",
                "use an implicit method (cvode-gmres or cvode), a coarser grid, or raise max_steps",
                t=self.t, steps=steps_now, kind="explicit_cost")

    @functools.cached_property
    def separated_rate(self) -> float:
        """The model's :meth:`~polyseg_mol.Model.separated_rate`, computed once per run."""
        return self.model.separated_rate()

    def _tendency(self, u, t):
        self.run.stats["rhs_evals"] += 1
        return self._evaluate(u, t)

    def _criterion(self, dphi):
        return float(steady_criterion(self.model, dphi)) if self.steady else math.nan

    def step_size(self, t_next) -> tuple[float, float]:
        """``(dt, t_new)``: the stable step, shortened to land on ``t_next``."""
        rate = float(self.rate)
        dt = math.inf if rate == 0 else self.settings["cfl"] / rate
        if self.t + dt >= t_next or not math.isfinite(dt):
            return t_next - self.t, t_next
        return dt, self.t + dt

    def advance(self, t_next, budget):
        dt, t_new = self.step_size(t_next)
        if self._step is not None:
            u, self.dphi, self.rate, self.state_range = self._step(dt)
            self.run.stats["rhs_evals"] += len(self.stages)
        else:
            u = _euler(self.phi, dt, self.dphi)
            for a, b, c in self.stages[1:]:
                du, _ = self._tendency(u, self.t + c * dt)
                u = _convex(a, self.phi, b, u, dt, du)
            self.dphi, self.rate = self._tendency(u, t_new)
        self.prev_phi, self.phi, self.y = self.phi, u, u.reshape(-1)
        self.t_old, self.t = self.t, t_new
        self.crit_old, self.crit = self.crit, self._criterion(self.dphi)
        self.check_cost(1)
        return 1

    def criterion(self):
        return self.crit

    def criterion_seen(self):
        return self.crit

    def crossing(self, tol):
        if self.crit > tol:
            return None
        return crossing_time([self.t_old, self.t], [self.crit_old, self.crit], tol)

    def state_at(self, t):
        if t == self.t:
            return self.y
        theta = (t - self.t_old) / (self.t - self.t_old)
        return (self.prev_phi + theta * (self.phi - self.prev_phi)).reshape(-1)


class Tvd(ExplicitTVD):
    """``tvd``: forward Euler on the limited flux, the paper's scheme (eq. 4.1)."""

    name = "tvd"
    description = "explicit forward Euler on the limited flux (the paper's scheme, eq. 4.1)"
    stages = EULER


class TvdSsprk2(ExplicitTVD):
    """``tvd-ssprk2``: Shu & Osher's SSPRK(2,2), TVD at forward Euler's step bound."""

    name = "tvd-ssprk2"
    description = "explicit SSPRK(2,2), TVD at the same step bound"
    stages = SSPRK2


class TvdSsprk3(ExplicitTVD):
    """``tvd-ssprk3``: Shu & Osher's SSPRK(3,3), TVD at forward Euler's step bound."""

    name = "tvd-ssprk3"
    description = "explicit SSPRK(3,3), TVD at the same step bound"
    stages = SSPRK3
