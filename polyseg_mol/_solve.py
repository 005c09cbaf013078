"""``solve``: one entry point for every integrator."""

from __future__ import annotations

import math

import numpy as np

from . import accuracy
from ._result import Result
from ._run import check_positive, check_scene, run


def solve(scene, method: str | None = None, t_eval=None, rtol=None, atol=None, *,
          steady_tol=None, progress=None, estimate_error=False, error=None, space=False, **options) -> Result:
    """Solve a scene's segregation problem.

    Parameters
    ----------
    scene : Scene
        The problem.
    method : str, optional
        Integrator name (see ``polyseg methods``); by default ``"tvd"``, the
        paper's explicit scheme, or with ``error`` the cheapest predicted
        method.  ``"auto"`` chooses one from the scene and falls
        back to the next candidate when a method raises
        :class:`~polyseg_mol.SolverError`; ``Result.choice`` records the
        chain (docs/choosing-a-method.md says how the choice is made).
    t_eval : array_like, optional
        Output times in [0, scene.t_end], increasing, 1-D; default the
        scene's.  The run ends at the last of them (at ``scene.t_end`` when
        ``steady_tol`` is given, since the steady state may come later).
    rtol, atol : float, optional
        Tolerances of adaptive methods; explicit TVD methods take their
        accuracy from ``cfl`` and reject tolerances.
    steady_tol : float, optional
        Stop as soon as ``int int |dphi/dt| dz ds <= steady_tol`` (paper
        section 4.3); the crossing time is ``Result.t_steady``.  A run that
        ends at ``t_end`` without reaching it issues one
        :class:`SteadyStateNotReached` warning naming the smallest criterion
        it reached and when: the floor this method resolves at these
        settings, below which the criterion is the method's own error and
        not the physics (a ``steady_tol`` near it gives a steady time that
        depends on the method).  No value is refused up front: the floor
        depends on the method, its tolerances and the scene (an estimate
        from ``atol`` alone would refuse runs that succeed, or pass runs
        whose stage errors level off far above it), so the run itself
        names it.
    progress : callable or bool, optional
        True draws a tqdm bar (``tqdm.auto``: a widget in a notebook, on
        stderr elsewhere) with ``t`` of ``t_end``, the step size and the
        steps to go.  A callable is called during this run (its own only,
        also beside runs in other threads) as ``progress(p)``, with one
        :class:`~polyseg_mol.Progress` ``p``: the time reached, a float,
        whose attributes are ``p.t``, ``p.dt`` (the last step's size; nan
        where a compiled diffrax solve reports from inside its program),
        ``p.t_end`` and ``p.steps`` (steps so far; None where ``dt`` is
        nan).  Always one argument: ``progress=times.append`` collects the
        times, and ``lambda p, i=i: ...`` keeps its ``i``.
    estimate_error : bool or {"time", "space"}
        Estimate the run's error (``Result.error_estimate``): True for its
        time and space parts, a name for one of them.  The estimate makes
        extra runs, whose cost ``Result.error_estimate`` gives (see
        :func:`~polyseg_mol.estimate_error`).
    error : float, optional
        The error wanted (max over the outputs of ``|phi|``'s time error):
        the method (unless one is named) and its tolerance (``rtol`` or
        ``cfl``, which must not be given) are chosen for the least
        predicted cost, the run's error is estimated, and the settings are
        tightened once if the estimate missed.
        ``Result.choice`` records the choice and every attempt.
    space : bool
        With ``error``: choose the grid's ``nz`` as well, so that the time
        and space errors together meet it.
    **options
        Method options (e.g. ``cfl`` for TVD); ``polyseg methods`` and
        docs/integrators.md list them.

    Returns
    -------
    Result

    Raises
    ------
    SceneError, ValueError
        Bad input, before any work.
    SolverError
        The integrator could not reach the end time.
    """
    parts = _estimate_parts(estimate_error)
    if space and error is None:
        raise ValueError("space: chooses the grid for a requested error; give error= with it")
    if error is not None:
        result = accuracy.solve_to_error(scene, check_positive("error", error), space=space, method=method,
                                         t_eval=t_eval, steady_tol=steady_tol, progress=progress,
                                         rtol=rtol, atol=atol, options=options)
    elif method == "auto":
        result = accuracy.solve_auto(scene, t_eval, rtol, atol, steady_tol, progress, options)
    else:
        result = run(scene, method or "tvd", t_eval, rtol, atol, steady_tol, progress, options)
    if parts and result.error_estimate is None:
        result = accuracy.estimate_error(result, parts=parts)
    if steady_tol is not None and result.t_steady is None:
        _not_reached("solve", result.options["steady_tol"], *_closest(result),
                     "Result.t_steady is None (a criterion that levels off above steady_tol is this method's "
                     "error floor at these settings: loosen steady_tol or tighten the method's accuracy)")
    return result


def _estimate_parts(estimate_error) -> tuple:
    """The parts ``estimate_error`` asks for."""
    if estimate_error is True:
        return ("time", "space")
    if estimate_error is False or estimate_error is None:
        return ()
    if estimate_error in ("time", "space"):
        return (estimate_error,)
    raise ValueError(f"estimate_error: True, False, 'time' or 'space', got {estimate_error!r}")


def _closest(result):
    """``(t_end, smallest criterion, when, where)`` of a run that did not reach its ``steady_tol``:
    the loop's value at the steps' ends, else (a compiled diffrax solve) the outputs'.  Such a run
    ends at the scene's ``t_end``."""
    t_end = float(result.scene.t_end)
    if result.closest_steady is not None:
        return (t_end, *result.closest_steady, "at the steps' ends")
    values = result.steady_criterion
    k = int(np.argmin(values))
    return t_end, float(values[k]), float(result.t[k]), "at the outputs"


def segregation_time(scene_or_result, tol: float = 0.01, *, method: str = "tvd", **options) -> float:
    """Segregation time: first ``t`` with ``int int |dphi/dt| dz ds <= tol``.

    The paper's criterion (section 4.3), evaluated from the right-hand side.

    Parameters
    ----------
    scene_or_result : Scene or Result
        A scene is integrated with ``method`` until the criterion is met (the
        crossing located between steps); a result is searched at its output
        times (linear between them).
    tol : float
        Threshold, positive; default 0.01 as in the paper.
    method, **options
        Passed to :func:`solve` for a scene.

    Returns
    -------
    float
        The time, or nan if the criterion is not met by ``t_end``; a
        :class:`SteadyStateNotReached` warning then gives the smallest value
        the criterion took and when.
    """
    tol = check_positive("tol", tol)
    if isinstance(scene_or_result, Result):
        from .model._diagnostics import crossing_time

        r = scene_or_result
        values = r.steady_criterion
        t = crossing_time(r.t, values, tol)
        if math.isnan(t):
            k = int(np.argmin(values))
            _not_reached("segregation_time", tol, float(r.t[-1]), float(values[k]), float(r.t[k]),
                         "at the outputs", "returning nan")
        return t
    scene = check_scene(scene_or_result)
    result = run(scene, method, [0.0], options.pop("rtol", None), options.pop("atol", None), tol,
                    options.pop("progress", None), options)
    if result.t_steady is None:
        _not_reached("segregation_time", tol, *_closest(result), "returning nan")
        return math.nan
    return float(result.t_steady)


class SteadyStateNotReached(RuntimeWarning):
    """The steady criterion stayed above the tolerance until ``t_end``: :func:`segregation_time` returns
    nan, :func:`solve` a result without ``t_steady``.  The message names the smallest value reached."""


def _not_reached(who, tol, t_end, value, when, where, ending):
    import warnings

    warnings.warn(f"{who}: the steady criterion never fell to {tol:g} by t = {t_end:g}; its smallest value "
                  f"{where} was {value:.4g}, at t = {when:.6g}; {ending}", SteadyStateNotReached, stacklevel=3)
