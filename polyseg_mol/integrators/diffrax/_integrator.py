"""diffrax (JAX) integrators on the one RHS, with structure-aware linear solvers.

- ``diffrax-kvaerno5``: Kvaerno's 5(4) ESDIRK, fully implicit; each stage's
  chord iteration solves ``(I - gamma h J) x = b`` with the full Jacobian by
  the block-tridiagonal solver of :mod:`._linear`.
- ``diffrax-kencarp4``: Kennedy & Carpenter's 4(3) IMEX ARK: the model's
  non-linear terms (segregation) explicit, its linear terms (diffusion)
  implicit, per-size tridiagonal.  The step is bounded by the explicit
  advective stability limit.
- ``diffrax-tsit5``: Tsitouras' 5(4) explicit Runge--Kutta.

All run in float64 with a ``PIDController(rtol, atol)``; the whole solve is
one compiled program (:mod:`._program`), called once by the
integration loop, so outputs and the steady-state event are computed inside
it.  Progress and, with ``count_evals``, exact evaluation counts reach the
run through host callbacks (:mod:`._host`).
"""

from __future__ import annotations

import functools
from types import SimpleNamespace
from typing import ClassVar

import numpy as np

from ...model._jax import device_parameters, jax_modules
from .._base import Integrator
from .._failures import BACKEND_ERRORS, StepFailure, backend_failure, not_installed
from .._options import Choice, Flag, max_steps, tolerances
from . import _host


@functools.cache
def _program_module():
    """The compiled-program module (imports diffrax, lineax and equinox)."""
    from . import _program as _diffrax_program

    return _diffrax_program


DENSE_MAX = 3000  # unknowns above which a dense Jacobian is refused
MIN_OUTPUT_SLOTS = 64  # output times are padded to a power of two at least this, so runs share programs


def output_slots(n: int) -> int:
    """Output slots of the compiled program for ``n`` output times."""
    return max(MIN_OUTPUT_SLOTS, 1 << (n - 1).bit_length())


class DiffraxIntegrator(Integrator):
    """A diffrax solver; the whole solve is one compiled program.

    Options
    -------
    rtol, atol : float
        Tolerances of the PID step-size controller and of the Newton
        iterations (default 1e-6, 1e-12).  Traced: changing them does not
        recompile.
    max_steps : int
        Steps allowed over the whole run (default 1 000 000).
    linear_solver : {"auto", "dense"}
        Newton linear solver of the implicit methods.  ``auto``: the
        block-tridiagonal (sizes coupled) or per-size tridiagonal solve from
        coloured JVPs; ``dense``: the same coloured matrix in a dense LU (a
        cross-check, refused above ``DENSE_MAX`` unknowns).
    count_evals : bool
        Count RHS evaluations and linear solves exactly with host callbacks
        (default False: a callback per evaluation leaves the compiled program
        for Python, which costs more than the evaluation itself on small
        grids); without it the implicit methods report them as None.
    """

    #: ``"implicit"``, ``"imex"`` or ``"explicit"``: how the compiled program splits the terms
    scheme: ClassVar[str]
    adaptive = True
    compiled = True
    backend = "jax"
    options = (*tolerances(), max_steps(1_000_000),
               Choice("linear_solver", "auto", "Newton linear solver", choices=("auto", "dense")),
               Flag("count_evals", False, "count RHS evaluations and linear solves exactly"))

    @classmethod
    def unsupported(cls, model, settings):
        if settings["linear_solver"] == "dense" and model.n_unknowns > DENSE_MAX:
            return (f"option 'linear_solver': 'dense' forms an N x N Jacobian and is refused above "
                    f"{DENSE_MAX} unknowns (this model has {model.n_unknowns}); use 'auto'")
        return None

    def start(self, y0, t_eval, t_end, steady_tol, run):
        run.jax()
        try:
            program = run.first_time(_program_module, "import diffrax")
        except ModuleNotFoundError as exc:  # diffrax, lineax or equinox
            raise not_installed(self.name, exc) from exc

        s = self.settings
        self._program_module = program
        slots = output_slots(t_eval.size)
        key = ("diffrax", self.scheme, slots, steady_tol is not None, run.progress is not None,
               s["max_steps"], s["linear_solver"], s["count_evals"])
        self._program = run.program(key, lambda: program.build(self.model, self.scheme, *key[2:]))
        self.steady_tol = steady_tol
        self.t_eval = np.concatenate([t_eval, np.full(slots - t_eval.size, t_end)])  # padding: repeats of t_end
        self.y = y0
        self.event = False
        self._saved = {}

    def advance(self, t_next, budget):
        jax, jnp = jax_modules()
        s, stats = self.settings, self.run.stats
        self.counts = {}
        with _host.registered(SimpleNamespace(progress=self.run.progress, counts=self.counts)) as token:
            try:  # JAX's and equinox's runtime errors (a failed check, a callback's exception) are failures
                ts, ys, result, st = self._program(
                    device_parameters(self.model), jnp.asarray(self.y), jnp.asarray(self.t_eval),
                    jnp.float64(self.t_end), jnp.float64(s["rtol"]), jnp.float64(s["atol"]),
                    jnp.float64(self.steady_tol or 0.0), jnp.int64(token))
                ts, ys = np.asarray(ts), np.asarray(ys)
                jax.effects_barrier()  # every host callback has run
            except BACKEND_ERRORS as exc:
                raise backend_failure(f"the compiled {self.name} program", exc, t=self.t) from exc
        accepted = int(st["num_accepted_steps"])
        stats["rejected_steps"] = int(st["num_rejected_steps"])
        self._count(int(st["num_steps"]))
        k = int(np.sum(np.isfinite(ts)))  # the outputs reached, then the final state (t1)
        self.t_old = self.t
        self.t = float(ts[k - 1]) if k else 0.0
        result_code = self._program_module.diffrax.RESULTS
        self.event = bool(result == result_code.event_occurred)
        if not (self.event or bool(result == result_code.successful)):
            reason, suggestion, kind = self._program_module.suggestion(result)
            raise StepFailure(reason, suggestion, t=self.t, steps=accepted, kind=kind)
        self.y = ys[k - 1]
        self._saved = dict(zip(ts[: k - 1].tolist(), ys[: k - 1], strict=True))  # padding collapses
        return accepted

    def last_step(self):
        return None  # one compiled call covers many steps

    def _count(self, attempted):
        stats = self.run.stats
        implicit = self.newton
        stats["jac_evals"] = attempted if implicit else 0
        if self.settings["count_evals"]:
            jac_cost = 0
            if implicit:
                program = self._program_module
                jac_cost = program.newton_solver(self.model, program.implicit_terms(self.model, self.scheme),
                                                 self.settings["linear_solver"])[1]
            stats["rhs_evals"] += self.counts.get("rhs_evals", 0) + stats["jac_evals"] * jac_cost
            stats["linear_solves"] = self.counts.get("linear_solves", 0)
        elif implicit or self.steady_tol is not None:  # the event's bisection is not counted
            stats["rhs_evals"] = stats["linear_solves"] = None
        else:
            stats["rhs_evals"] += 6 * attempted + 2
            stats["linear_solves"] = 0

    def crossing(self, tol):
        return self.t if self.event else None

    def state_at(self, t):
        return self.y if t == self.t else self._saved[t]


class DiffraxKvaerno5(DiffraxIntegrator):
    """``diffrax-kvaerno5``: Kvaerno's 5(4) ESDIRK, every term implicit, block-tridiagonal chord solves."""

    name = "diffrax-kvaerno5"
    description = "diffrax Kvaerno5 ESDIRK (JAX), block-tridiagonal Newton solve from coloured JVPs"
    scheme = "implicit"
    newton = True
    exact_jacobian = True


class DiffraxKenCarp4(DiffraxIntegrator):
    """``diffrax-kencarp4``: Kennedy & Carpenter's 4(3) IMEX ARK, diffusion implicit (per-size tridiagonal)."""

    name = "diffrax-kencarp4"
    description = ("diffrax KenCarp4 IMEX (JAX): advection explicit, diffusion implicit "
                   "(per-size tridiagonal)")
    scheme = "imex"
    newton = True
    exact_jacobian = True


class DiffraxTsit5(DiffraxIntegrator):
    """``diffrax-tsit5``: Tsitouras' 5(4) explicit Runge-Kutta with error control."""

    name = "diffrax-tsit5"
    description = "diffrax Tsit5 explicit Runge-Kutta (JAX), adaptive"
    scheme = "explicit"
