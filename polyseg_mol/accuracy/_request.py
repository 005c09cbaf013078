"""``solve(scene, error=...)``: the run of least predicted cost whose estimated time error meets a request.

For each candidate method (those of :func:`~polyseg_mol.accuracy._auto.candidates`
for the scene, or the one named) the setting that reaches the request with a
margin is read off what the package measured of the method
(:mod:`~polyseg_mol.accuracy._knowledge`: its global error against ``rtol``
or ``cfl``, its steps, its cost per step and unknown), and its cost predicted;
the cheapest prediction runs first.  An adaptive method aims at
:data:`~polyseg_mol.accuracy._knowledge.AIM` times the request on its central
curve (one geometric standard deviation of the measured curves' scatter over
scenes below it), an explicit scheme, measured on one scene only, at
:data:`SAFETY` times it.  The run's time error is then estimated
(:func:`~polyseg_mol.estimate_error`, ``parts=("time",)``); above the request
the setting is tightened once, from the observed ratio and the method's
proportionality exponent, and the run made again.  A run that raises
:class:`~polyseg_mol.SolverError` moves on to the next candidate; a final
estimate still above the request is returned with an :class:`ErrorRequestMissed`
warning.

With ``space=True`` the grid is chosen too: the request is split evenly, half
for the time error and half for the space error.  The space error of a first
run at the scene's ``nz`` is estimated (``parts=("space",)``) and ``nz`` scaled
by the ratio to its share to the power ``1/order`` (the estimate's observed
order, else its nominal one), rounded up to an even number, at most
:data:`MAX_NZ`; the run there is chosen as above and both parts estimated.
Where the estimate at the scene's grid has no number (the grid not yet in the
asymptotic range), it is made again on a grid twice as fine, up to
:data:`SPACE_DOUBLINGS` times.
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings

from .._records import Attempt, MethodChoice
from .._run import _output_times, check_positive, check_scene, run
from ..errors import SolverError
from ..integrators import get_integrator
from . import _knowledge as knowledge

#: The predicted error an explicit scheme (and, with ``space=True``, the grid) aims at, as a fraction of the
#: request: their curves were measured on one scene, so no scatter over scenes is known for them.
SAFETY = 0.5
#: The tightening after a miss aims at this fraction of the request.
TIGHTEN_SAFETY = 0.5
#: The largest grid ``space=True`` chooses.
MAX_NZ = 4000
#: Where the space estimate at the scene's grid has no number (not in the asymptotic range), the grid is
#: doubled to estimate again, at most this many times.
SPACE_DOUBLINGS = 2
#: The share of the request given to the space error with ``space=True``.
SPACE_SHARE = 0.5
#: The methods ``-jax`` variants share their measured curves with (the same steps, the loop compiled).
_SAME_SCHEME = {"tvd-jax": "tvd", "tvd-ssprk2-jax": "tvd-ssprk2", "tvd-ssprk3-jax": "tvd-ssprk3"}


class ErrorRequestMissed(RuntimeWarning):
    """``solve(scene, error=...)``: the final run's estimated error is above the request (or the estimate
    gives no number).  The message names the request, the estimate and the method's settings."""


def solve_to_error(scene, error, *, space=False, method=None, t_eval=None, steady_tol=None, progress=None,
                   rtol=None, atol=None, options=None):
    """The run of least predicted cost whose estimated error meets ``error``.

    Parameters
    ----------
    scene : Scene
    error : float
        The time error wanted: max over the outputs of the max-norm ``|phi|`` error (with ``space=True``
        the time and space errors together).
    space : bool
        Choose the grid's ``nz`` too (the module docstring says how).
    method : str, optional
        None or ``"auto"``: choose among the scene's candidates; a name: choose only its tolerance.
    t_eval, steady_tol, progress
        As for :func:`~polyseg_mol.solve`.
    rtol, atol : None
        Chosen here: giving them is an error (as is ``cfl`` in ``options``).
    options : dict, optional
        Other method options, passed to the methods that declare them.

    Returns
    -------
    Result
        The final run with ``error_estimate`` (its time part; with ``space=True`` both) and ``choice``, a
        :class:`~polyseg_mol.MethodChoice` with ``request="error"``, the target and every attempt.

    Raises
    ------
    ValueError
        ``rtol``, ``atol`` or ``cfl`` given; a method with nothing to choose; ``space=True`` needing a grid
        beyond :data:`MAX_NZ`.
    SolverError
        Every candidate failed.

    Warns
    -----
    ErrorRequestMissed
        The final estimate is above the request.
    """
    scene = check_scene(scene)
    error = check_positive("error", error)
    options = dict(options or {})
    given = [n for n, v in (("rtol", rtol), ("atol", atol), ("cfl", options.get("cfl"))) if v is not None]
    if given:
        raise ValueError(f"{given[0]}: error= chooses rtol, atol and cfl; give error= or {given[0]}, not both")
    if not isinstance(space, bool):
        raise ValueError(f"space: True or False, got {space!r}")
    t_eval = _output_times(scene, t_eval)
    if method == "auto":
        method = None
    if method is not None:
        get_integrator(method)
    if not space:
        return _to_time_error(scene, error, method, t_eval, steady_tol, progress, options, [], "", False, error)
    return _to_total_error(scene, error, method, t_eval, steady_tol, progress, options)


def plans(scene, error, method=None, t_eval=None, *, steady_tol=None, options=None) -> tuple[list, list]:
    """The candidates' predicted settings and costs for a time error ``error``, cheapest first.

    Returns
    -------
    (list, list)
        ``[(Prediction, options, reason), ...]`` by predicted cost, and ``[(method, why), ...]`` for the
        candidates that drop out (no measured curve; the error out of reach within ``max_steps`` or
        :data:`~polyseg_mol.accuracy._knowledge.MIN_RTOL`).
    """
    from ..model._model import model_and_initial_state
    from ._auto import candidates, explicit_steps

    options = dict(options or {})
    t = _output_times(scene, t_eval)
    t_end = float(scene.t_end if steady_tol is not None else t[-1])
    if method is None:
        chain = [(c.method, dict(c.options), c.reason) for c in candidates(scene, t, steady_tol=steady_tol,
                                                                           options=options)]
    else:
        chain = [(method, {}, "the method named")]
    model, phi0 = model_and_initial_state(scene)
    n = model.n_unknowns
    steps_1 = explicit_steps(model, phi0, t_end, 1.0)
    rate = steps_1 / t_end if t_end > 0 else 0.0
    chosen, dropped = [], []
    for name, opts, reason in chain:
        cls = get_integrator(name)
        measured = _SAME_SCHEME.get(name, name)
        if not knowledge.known(measured):
            if method is not None:  # named: start from a plain guess, the estimate corrects it
                chosen.append((_guess(name, cls, error), opts, reason + "; no measured curve, a first guess"))
            else:
                dropped.append((name, "no measured error curve"))
            continue
        if cls.adaptive:
            p = knowledge.predict_adaptive(measured, knowledge.AIM * error, n)
            why = f"an rtol below {knowledge.MIN_RTOL:g}"
        else:
            limit = int(options.get("max_steps") or cls.defaults()["max_steps"])
            p = knowledge.predict_explicit(measured, SAFETY * error, n, steps_1, rate, limit)
            why = "more steps than max_steps"
        if p is None:
            dropped.append((name, f"the error needs {why}"))
            continue
        chosen.append((p._replace(method=name), opts, reason))
    chosen.sort(key=lambda c: c[0].cost)
    return chosen, dropped


def _guess(name, cls, error):
    if cls.adaptive:
        value = max(error / 10, knowledge.MIN_RTOL)
        return knowledge.Prediction(name, "rtol", value, math.nan, math.nan, math.nan)
    return knowledge.Prediction(name, "cfl", 0.4, math.nan, math.nan, math.nan)


def _exponent(method, setting) -> float:
    measured = _SAME_SCHEME.get(method, method)
    if knowledge.known(measured):
        return knowledge.exponent(measured)
    return 1.0 if setting == "rtol" else 2.0


def _tightened(prediction, estimate, target):
    """The setting after a miss: the observed ratio to ``TIGHTEN_SAFETY * target`` through the exponent;
    a tenth where the estimate gave no number."""
    p = _exponent(prediction.method, prediction.setting)
    ratio = 0.1 if estimate is None or not estimate > 0 else min(TIGHTEN_SAFETY * target / estimate, 1.0)
    value = prediction.value * ratio ** (1.0 / p)
    if prediction.setting == "rtol":
        value = max(value, knowledge.MIN_RTOL)
    return prediction._replace(value=float(f"{value:.3g}"))


def _method_options(name, opts, user, prediction):
    """The run's options: the candidate's, the user's that the method declares, the chosen setting."""
    declared = {o.name for o in get_integrator(name).options}
    return {**opts, **{k: v for k, v in user.items() if k in declared}, **prediction.options}


def _one(scene, prediction, opts, user, t_eval, steady_tol, progress, parts):
    """One run at a prediction's setting and its estimate: ``(result or None, Attempt, estimate)``."""
    from ._estimate import estimate_error

    options = _method_options(prediction.method, opts, user, prediction)
    tols = {k: options.pop(k) for k in ("rtol", "atol") if k in options}
    start = time.perf_counter()
    try:
        result = run(scene, prediction.method, t_eval, tols.get("rtol"), tols.get("atol"), steady_tol, progress,
                     dict(options))
    except SolverError as exc:
        return None, Attempt(prediction.method, {**options, **tols}, "solver_error", str(exc),
                             time.perf_counter() - start), None
    result = estimate_error(result, parts=parts)
    value = result.error_estimate.time.value if result.error_estimate.time is not None else None
    attempt = Attempt(prediction.method, {**options, **tols, **({"nz": scene.nz} if "space" in parts else {})},
                      "ok", "", result.stats.get("wall_time"), value)
    return result, attempt, value


def _to_time_error(scene, error, method, t_eval, steady_tol, progress, user, attempts, note, space, request):
    """The chosen run for a time error ``error`` (the whole request, or its time share with ``space``)."""
    chosen, dropped = plans(scene, error, method, t_eval, steady_tol=steady_tol, options=user)
    if not chosen:
        names = "; ".join(f"{m}: {why}" for m, why in dropped)
        raise SolverError("error", 0.0, {}, f"no method is predicted to reach a time error of {error:.3g} ({names})",
                          "ask for a larger error, or a scene with fewer unknowns")
    parts = ("time", "space") if space else ("time",)
    out = "" if not dropped else "; left out: " + ", ".join(f"{m} ({why})" for m, why in dropped)
    for prediction, opts, reason in chosen:
        result, attempt, value = _one(scene, prediction, opts, user, t_eval, steady_tol, progress, parts)
        if result is None:
            attempts.append(attempt)
            continue
        why = (f"least predicted cost for a time error of {error:.3g} ({prediction.setting} "
               f"{prediction.value:g}, predicted error {prediction.error:.3g}, {prediction.cost:.3g} s); "
               f"{reason}{out}{note}")
        if value is not None and value <= error:
            attempts.append(attempt)
            return _finish(result, error, request, space, why, attempts)
        attempts.append(dataclasses.replace(attempt, status="missed",
                                            message=f"estimated time error above {error:.3g}: tightened once"))
        tighter = _tightened(prediction, value, error)
        retry, attempt, value = _one(scene, tighter, opts, user, t_eval, steady_tol, progress, parts)
        attempts.append(attempt)
        if retry is None:
            continue
        why += f"; tightened to {tighter.setting} {tighter.value:g} after an estimated error of " + (
            "no number" if attempt.estimate is None else f"{attempts[-2].estimate:.3g}")
        return _finish(retry, error, request, space, why, attempts)
    lines = "; ".join(f"{a.method} ({a.status}): {a.message}" for a in attempts)
    raise SolverError("error", 0.0, {"attempts": len(attempts)}, f"every candidate failed: {lines}",
                      "see each failure's own suggestion")


def _finish(result, error, request, space, why, attempts):
    """The result with its choice; the warning where the final estimate misses."""
    final = attempts[-1]
    estimate = result.error_estimate.total if space else final.estimate
    wanted = request if space else error
    if estimate is None or estimate > wanted:
        said = ("has no number (the estimate's assumptions fail: see Result.error_estimate)" if estimate is None
                else f"is {estimate:.3g}, above the request")
        warnings.warn(f"solve(error={request:.3g}{', space=True' if space else ''}): the estimated error of "
                      f"{final.method} {knowledge_settings(final.options)} {said}",
                      ErrorRequestMissed, stacklevel=4)
    choice = MethodChoice(request="error", method=final.method, options=dict(final.options), reason=why,
                          target=request, space=space, attempts=tuple(attempts))
    return dataclasses.replace(result, choice=choice)


def knowledge_settings(options) -> str:
    return ", ".join(f"{k} {v:g}" if isinstance(v, float) else f"{k} {v}" for k, v in options.items())


def _to_total_error(scene, error, method, t_eval, steady_tol, progress, user):
    """``space=True``: ``nz`` from the space estimate of a first run, then the time choice there."""
    from ._estimate import estimate_error

    share = SPACE_SHARE * error
    chosen, _ = plans(scene, error - share, method, t_eval, steady_tol=steady_tol, options=user)
    if not chosen:
        raise SolverError("error", 0.0, {}, f"no method is predicted to reach a time error of {error - share:.3g}",
                          "ask for a larger error")
    attempts = []
    grid = scene
    for _ in range(1 + SPACE_DOUBLINGS):
        first = _first_run(grid, chosen, user, t_eval, steady_tol, progress, attempts)
        part = estimate_error(first, parts=("space",)).error_estimate.space
        if part.value is not None or 2 * grid.nz > MAX_NZ:
            break
        grid = grid.replace(nz=2 * grid.nz)  # not yet in the asymptotic range: a finer grid to estimate on
    nz = choose_nz(grid.nz, part.value, part.order or part.observed_order, share)
    note = (f"; nz {nz} from a space error of {part.value:.3g} at nz {grid.nz} (order "
            f"{part.order or part.observed_order}), half the request each to time and space")
    return _to_time_error(scene.replace(nz=nz), error - share, method, t_eval, steady_tol, progress, user,
                          attempts, note, True, error)


def _first_run(scene, chosen, user, t_eval, steady_tol, progress, attempts):
    """The first candidate's run that succeeds at the scene's grid, for its space estimate."""
    for prediction, opts, _reason in chosen:
        first, attempt, _ = _one(scene, prediction, opts, user, t_eval, steady_tol, progress, ("time",))
        attempts.append(dataclasses.replace(attempt, options={**attempt.options, "nz": scene.nz},
                                            message=f"the space error at nz {scene.nz}"))
        if first is not None:
            return first
    raise SolverError("error", 0.0, {}, f"every candidate failed at nz = {scene.nz}",
                      "see the attempts' messages")


def choose_nz(nz: int, value, order, target: float) -> int:
    """The grid for a space error ``target`` from ``value`` at ``nz`` and the ``order``: even, at least ``nz``,
    at most :data:`MAX_NZ` (beyond it a ValueError names the grid needed)."""
    if value is None:
        raise ValueError(f"space: the space error at nz = {nz} could not be estimated (its assumptions fail), "
                         "so no grid can be chosen for it; give the grid yourself and error= alone")
    order = float(order) if order else 2.0
    if value <= target:
        return int(nz)
    wanted = nz * (value / (SAFETY * target)) ** (1.0 / order)
    chosen = int(2 * math.ceil(wanted / 2))
    if chosen > MAX_NZ:
        raise ValueError(f"space: a space error of {target:.3g} needs about nz = {chosen} (from {value:.3g} at "
                         f"nz = {nz}, order {order:g}), more than {MAX_NZ}; ask for a larger error")
    return chosen
