"""``method="auto"``: methods ranked from the scene's features, run in turn until one succeeds.

:func:`candidates` ranks the methods suited to a scene, best first, from
what can be read off the scene before any work:

- **stiffness**: the explicit schemes' predicted step count, the one
  :class:`~polyseg_mol.integrators.ExplicitTVD` checks against ``max_steps``
  before its first step (``t_end`` times the larger of the initial state's
  explicit step rate, ``max|v|/dz + 2D/dz^2``, and a separated mixture's,
  over ``cfl``).  Up to :data:`EXPLICIT_FIRST_STEPS` steps
  (:data:`SHARP_EXPLICIT_FIRST_STEPS` with sharp fronts) the explicit
  ``tvd-ssprk3`` comes first: cheap at so few steps, TVD, ``phi >= 0`` and
  mass to round-off, and third order in time.  Beyond that it is the last
  resort (an implicit step is not bound by stability), and beyond
  ``max_steps`` it is left out, since it would refuse the scene;
- **sharp fronts**: without diffusion (``D = 0``) or from a layered initial
  mixture, fronts stay sharp and Newton iterations stall where a limiter
  switches branch.  There the implicit methods with an exact sparse
  Jacobian (``cvode-sparse``) or difference quotients (``cvode``,
  ``scipy-bdf``) come before the matrix-free ``cvode-gmres``, and ``ida``,
  which the stability study (comparisons/stability_results.md) saw fail on
  layered mixtures and on other scenes without diffusion, is left out.  A
  limiter with branches (superbee, minmod, mc, koren) also puts
  ``cvode-gmres`` behind them on small scenes;
- **size**: from :data:`GMRES_FIRST_FROM` unknowns ``nz * ns``, or with
  diffusion, no layers and a smooth limiter (vanalbada, vanleer, upwind),
  ``cvode-gmres`` leads the implicit methods: it is matrix-free, its cost
  grows about linearly with the unknowns, and it is the cheapest method at
  a given accuracy on the refined paper scene (docs/performance.md);
- **what a method can serve**: a manufactured scene's source depends on
  time, so only the methods that declare
  :attr:`~polyseg_mol.integrators.Integrator.takes_forcing` are kept (not
  ``cvode-sparse`` nor ``ida``), and every candidate's own
  :meth:`~polyseg_mol.integrators.Integrator.unsupported` is asked with its
  options (``ida`` needs a segregation term for its DAE form).

:func:`solve_auto` runs the candidates in order and returns the first run
that succeeds; a :class:`~polyseg_mol.SolverError`, or a method refusing the
scene before any work, moves on to the next.  ``Result.choice`` records
every attempt.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import NamedTuple

import numpy as np

from .._records import Attempt, MethodChoice
from .._run import _output_times, _progress_callback, check_positive, check_scene, run
from ..errors import SceneError, SolverError
from ..integrators import get_integrator
from ..model._model import model_and_initial_state

#: Predicted explicit steps up to which the explicit SSPRK3 scheme is the first candidate; with sharp
#: fronts, where the implicit methods' Newton iterations struggle, up to ``SHARP_EXPLICIT_FIRST_STEPS``.
EXPLICIT_FIRST_STEPS = 2_000
SHARP_EXPLICIT_FIRST_STEPS = 10_000
#: Unknowns ``nz * ns`` from which ``cvode-gmres`` leads the implicit methods whatever the fronts.
GMRES_FIRST_FROM = 2_000
#: Limiters that are smooth functions of the slope ratio (no branch for Newton to switch).
SMOOTH_LIMITERS = ("vanalbada", "vanleer", "upwind")
#: The explicit scheme ``auto`` uses: TVD under the forward-Euler bound and third order in time.
EXPLICIT = "tvd-ssprk3"


class Candidate(NamedTuple):
    """One method ``auto`` may run.

    Attributes
    ----------
    method : str
        A registered method name.
    options : dict
        Method options for it (``cfl``, ``backend``, ``nonnegative``, ...);
        empty for the method's defaults.
    reason : str
        Why it is in the chain at this place, in one line.
    """

    method: str
    options: dict
    reason: str


def explicit_steps(model, phi0, t_end: float, cfl: float) -> float:
    """The steps the explicit TVD schemes predict for a run to ``t_end``, as they do before their first step.

    ``t_end`` times the larger of the initial state's explicit step rate
    (``max|v|/dz + 2D/dz^2``) and that of a separated mixture, over ``cfl``;
    0 where both rates vanish, inf where one is not finite.
    """
    phi = np.asarray(phi0, dtype=float).reshape(model.nz, model.ns)
    _, rate = model.tendency_and_rate(phi, np, terms=model.terms)  # the terms' rate; a forcing adds none
    worst = max(float(rate), float(model.separated_rate()))
    if not math.isfinite(worst):
        return math.inf
    return 0.0 if worst <= 0 else t_end * worst / cfl


def _option(options, name, default):
    value = options.get(name, default)
    return default if value is None else value


def candidates(scene, t_eval=None, *, steady_tol=None, options=None, rtol=None, atol=None) -> list[Candidate]:
    """The methods suited to ``scene``, best first, each with its options and why.

    Parameters
    ----------
    scene : Scene
    t_eval : array_like, optional
        Output times; the run ends at the last (default the scene's).
    steady_tol : float, optional
        Given, the run may go on to ``scene.t_end`` (the prediction counts
        on the whole of it).
    options : dict, optional
        The user's method options; ``cfl`` and ``max_steps`` change the
        explicit schemes' predicted steps and whether they fit.
    rtol, atol : float, optional
        Given, the adaptive candidates come first, in their order: the
        tolerances ask for an adaptive method's error control.

    Returns
    -------
    list of Candidate
        Never empty for a valid scene: the implicit CVODE methods serve
        every model.  The module docstring gives the ranking.
    """
    scene = check_scene(scene)
    options = dict(options or {})
    t = _output_times(scene, t_eval)
    t_end = float(scene.t_end if steady_tol is not None else t[-1])
    model, phi0 = model_and_initial_state(scene)
    n = model.n_unknowns
    explicit = get_integrator(EXPLICIT)
    cfl = float(_option(options, "cfl", explicit.defaults()["cfl"]))
    limit = int(_option(options, "max_steps", explicit.defaults()["max_steps"]))
    steps = explicit_steps(model, phi0, t_end, cfl)
    no_diffusion = scene.D == 0
    layered = scene.mixture == "layered"
    switching = scene.limiter not in SMOOTH_LIMITERS
    sharp = no_diffusion or layered
    fronts = (["D = 0"] if no_diffusion else []) + (["a layered mixture"] if layered else [])
    where = " and ".join(fronts)
    cost = f"{steps:.3g} predicted explicit steps at cfl {cfl:g}"

    first = min(SHARP_EXPLICIT_FIRST_STEPS if sharp else EXPLICIT_FIRST_STEPS, limit)
    chain: list[Candidate] = []
    if steps <= first:
        chain.append(Candidate(EXPLICIT, {}, f"{cost}: cheap; TVD, phi >= 0 and mass to round-off"
                                             + (f", with {where}" if sharp else "")))
    gmres_first = n >= GMRES_FIRST_FROM or not (sharp or switching)
    gmres = Candidate("cvode-gmres", {}, (
        f"{n} unknowns: matrix-free, the cheapest at a given accuracy on large scenes" if n >= GMRES_FIRST_FROM
        else "diffusion and a smooth limiter: matrix-free, the cheapest at a given accuracy" if gmres_first
        else "matrix-free; slower to converge where the limiter switches branch"))
    front = (f" at sharp fronts ({where})" if sharp else f" at the {scene.limiter} limiter's branch switches"
             if switching else "")
    implicit = [
        Candidate("cvode-sparse", {}, f"exact sparse Jacobian, the surest Newton matrix{front}"),
        Candidate("cvode", {}, "banded difference-quotient Jacobian; serves manufactured scenes"),
        Candidate("scipy-bdf", {}, "scipy's BDF with the Jacobian's sparsity: completed every extreme scene "
                                   "the CVODE methods did"),
    ]
    chain.extend([gmres, *implicit] if gmres_first else [*implicit, gmres])
    if not sharp:
        chain.append(Candidate("ida", {}, "the DAE form of the size-coupling terms, exact Jacobian"))
    if first < steps <= limit:
        chain.append(Candidate(EXPLICIT, {}, f"{cost}: within max_steps = {limit}, a last resort bound by "
                                             "stability"))
    chain = [c for c in chain if _serves(c, model)]
    if rtol is not None or atol is not None:
        chain.sort(key=lambda c: not get_integrator(c.method).adaptive)  # stable: the order kept within each
    return chain


def _serves(candidate: Candidate, model) -> bool:
    """Whether the candidate's method can take ``model`` (forcing, its own refusals)."""
    cls = get_integrator(candidate.method)
    if model.forcing is not None and not cls.takes_forcing:
        return False
    return cls.unsupported(model, {**cls.defaults(), **candidate.options}) is None


def solve_auto(scene, t_eval=None, rtol=None, atol=None, steady_tol=None, progress=None, options=None, *,
               chain=None):
    """``solve(scene, method="auto")``: the first candidate that succeeds.

    The candidates of :func:`candidates` (or ``chain``) are run in order with
    the one-run engine; a :class:`~polyseg_mol.SolverError`, or a
    ``ValueError`` by which a method refuses the scene before any work, moves
    on to the next.  Bad input (the scene, ``t_eval``, ``steady_tol``,
    ``progress``, an option no candidate declares, a value a candidate
    refuses) raises before any run.

    Parameters
    ----------
    scene, t_eval, steady_tol, progress
        As for :func:`~polyseg_mol.solve`.
    rtol, atol : float, optional
        Given only to the adaptive candidates, which then come first
        (:func:`candidates`); the explicit ones keep their ``cfl``.
    options : dict, optional
        Method options; each candidate gets those its method declares
        (over the candidate's own).  An option no candidate declares, or a
        value every candidate that declares it refuses, is an error; a
        value only some refuse leaves those out (``backend="jax"``: the
        explicit schemes).
    chain : sequence of Candidate, optional
        The candidates to try instead of :func:`candidates`' ranking.

    Returns
    -------
    Result
        The successful run; ``Result.method`` is its method, and
        ``Result.choice`` a :class:`~polyseg_mol.MethodChoice` with
        ``request="auto"``, the method, its options, the candidate's reason
        and every attempt (status ``"ok"``, ``"solver_error"`` or
        ``"refused"``, message and wall time).

    Raises
    ------
    SceneError, ValueError
        Bad input, before any run.
    SolverError
        Every candidate failed; the message lists the chain and each failure,
        and its ``attempts`` attribute holds them as :class:`~polyseg_mol.Attempt` records.
    """
    scene = check_scene(scene)
    options = dict(options or {})
    t_eval = _output_times(scene, t_eval)
    if steady_tol is not None:
        steady_tol = check_positive("steady_tol", steady_tol)
        if scene.manufactured is not None:
            raise ValueError("steady_tol: a manufactured scene is driven by its source and has no steady state")
    progress = _progress_callback(progress)
    tolerances = {k: check_positive(k, v) for k, v in (("rtol", rtol), ("atol", atol)) if v is not None}
    if chain is None:
        chain = candidates(scene, t_eval, steady_tol=steady_tol, options=options, **tolerances)
    chain = list(chain)
    if not chain:
        raise ValueError("chain: needs at least one Candidate")
    _check_routed(chain, options, tolerances)
    settings = _settings(chain, options, tolerances)
    attempts = []
    for candidate, (opts, tols, refusal) in zip(chain, settings, strict=True):
        if refusal is not None:  # the candidate's method refuses a value another method takes
            attempts.append(Attempt(candidate.method, {**opts, **tols}, "refused", refusal, 0.0))
            continue
        start = time.perf_counter()
        try:
            result = run(scene, candidate.method, t_eval, tols.get("rtol"), tols.get("atol"), steady_tol,
                         progress, dict(opts))
        except SolverError as exc:
            attempts.append(Attempt(candidate.method, {**opts, **tols}, _status(exc), str(exc),
                                    time.perf_counter() - start))
            continue
        except (ValueError, ImportError) as exc:  # the method refused the scene in its constructor
            if isinstance(exc, SceneError):
                raise
            attempts.append(Attempt(candidate.method, {**opts, **tols}, "refused", str(exc),
                                    time.perf_counter() - start))
            continue
        wall = result.stats.get("wall_time")
        attempts.append(Attempt(candidate.method, {**opts, **tols}, "ok", "",
                                time.perf_counter() - start if wall is None else wall))
        choice = MethodChoice(request="auto", method=candidate.method, options={**opts, **tols},
                              reason=candidate.reason, attempts=tuple(attempts))
        return dataclasses.replace(result, choice=choice)
    raise _all_failed(chain, attempts)


def _settings(chain, options: dict, tolerances: dict) -> list[tuple[dict, dict, str | None]]:
    """Per candidate: its method options (the user's declared ones over its own), its tolerances (adaptive
    methods only), and why its method refuses one of the values, or None.

    A value refused by every candidate that declares the option is the user's error (``ValueError``); one
    that only some refuse leaves those out (their attempt is ``"refused"``), as ``backend="jax"`` leaves
    out the explicit schemes, which evaluate on numpy or numba only.
    """
    out, refused_by = [], {}
    for candidate in chain:
        cls = get_integrator(candidate.method)
        declared = {o.name: o for o in cls.options}
        opts = {**candidate.options, **{k: v for k, v in options.items() if k in declared}}
        refusal = None
        for name, value in opts.items():
            if name not in declared:
                continue
            try:
                declared[name].validate(value, cls.name)
            except ValueError as exc:
                refusal = refusal or str(exc)
                if name in options:
                    refused_by.setdefault(name, []).append(exc)
        out.append((opts, tolerances if cls.adaptive else {}, refusal))
    for name, errors in refused_by.items():
        takers = [c for c in chain if name in {o.name for o in get_integrator(c.method).options}]
        if len(errors) == len(takers):
            raise errors[0]
    return out


def _check_routed(chain, options: dict, tolerances: dict) -> None:
    """Refuse an option or a tolerance that no candidate takes."""
    classes = [get_integrator(c.method) for c in chain]
    declared = {o.name for cls in classes for o in cls.options}
    unknown = sorted(set(options) - declared)
    if unknown:
        raise ValueError(f"option {unknown[0]!r} is not understood by any method of the auto chain "
                         f"({', '.join(c.method for c in chain)}); allowed options: {', '.join(sorted(declared))}")
    if tolerances and not any(cls.adaptive for cls in classes):
        raise ValueError(f"rtol/atol: the auto chain ({', '.join(c.method for c in chain)}) has no adaptive "
                         "method; control the explicit schemes' accuracy with cfl")


def _status(exc: SolverError) -> str:
    """``"refused"`` for a failure at t = 0 before any step and with at most the one RHS evaluation that
    predicts the cost (an explicit scheme's step budget), else ``"solver_error"``."""
    before = exc.t_reached == 0 and not exc.stats.get("steps") and (exc.stats.get("rhs_evals") or 0) <= 1
    return "refused" if before else "solver_error"


def _all_failed(chain, attempts) -> SolverError:
    """One SolverError naming the chain and each candidate's failure."""
    lines = "; ".join(f"{i}. {a.method} ({a.status}): {a.message}" for i, a in enumerate(attempts, 1))
    names = " -> ".join(c.method for c in chain)
    stats = {"attempts": len(attempts), "wall_time": sum(a.wall_time or 0.0 for a in attempts)}
    error = SolverError("auto", 0.0, stats, f"every method of the chain {names} failed: {lines}",
                        "see each failure's own suggestion; a coarser grid, diffusion (D > 0) or a smoother "
                        "limiter ease every method")
    error.attempts = tuple(attempts)
    return error
