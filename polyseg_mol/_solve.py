"""``solve``: one entry point for every integrator."""

from __future__ import annotations

import contextlib
import inspect
import math

import numpy as np

from ._result import Result
from .errors import SceneError
from .integrators import get_integrator
from .io._progress import Progress, TimeBar
from .model._model import model_and_initial_state
from .problem._scene import Scene


def _check_scene(scene) -> Scene:
    if not isinstance(scene, Scene):
        raise SceneError(f"scene: expected a polyseg_mol.Scene, got {type(scene).__name__}; build one "
                         "with Scene(...), Scene.from_dict(...), Scene.from_toml(path) or Scene.builtin(name)")
    return scene


def _check_positive(name, value):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name}: must be a positive finite number, got {value!r}")
    return float(value)


def _output_times(scene, t_eval) -> np.ndarray:
    if t_eval is None:
        return scene.output_times
    try:
        t = np.asarray(t_eval, dtype=float)
    except (TypeError, ValueError):
        raise SceneError(f"t_eval: must be a sequence of times, got {t_eval!r}") from None
    if t.ndim != 1 or t.size == 0:
        raise SceneError(f"t_eval: must be a non-empty 1-D sequence of finite times, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        bad = t[~np.isfinite(t)]
        raise SceneError(f"t_eval: times must be finite numbers, got {float(bad[0])!r} at index "
                         f"{int(np.flatnonzero(~np.isfinite(t))[0])}")
    if np.any(np.diff(t) <= 0) or t[0] < 0 or t[-1] > scene.t_end:
        raise SceneError(f"t_eval: times must increase within [0, t_end = {scene.t_end}]")
    return t


def _progress_callback(progress):
    """``progress`` as given to :func:`solve`: a callable of one :class:`Progress`, True (a bar) or None."""
    if progress is None or progress is False:
        return None
    if progress is True:
        return progress
    if not callable(progress):
        raise ValueError(f"progress: must be True (a tqdm bar), None, or a callable progress(p) of one "
                         f"argument (a polyseg_mol.Progress), got {progress!r}")
    try:
        inspect.signature(progress).bind(0.0)
    except TypeError:
        raise ValueError(f"progress: is called with one argument, progress(p) (a polyseg_mol.Progress: the time "
                         f"reached, a float, with p.dt, p.t_end, p.steps); {progress!r} cannot take it "
                         f"alone") from None
    except ValueError:  # no signature to inspect (some builtins): trusted
        pass
    return progress


def _reports(progress, integrator, t_end):
    """The integrators' ``report(t, dt)`` that hands ``progress`` one :class:`Progress` per report.

    The steps so far are the integration loop's count (``integrator.run``, set before the first report).
    """
    def report(t, dt):
        progress(Progress(t, dt, t_end, None if dt != dt else integrator.run.stats["steps"]))
    return report


def solve(scene, method: str = "tvd", t_eval=None, rtol=None, atol=None, *,
          steady_tol=None, progress=None, **options) -> Result:
    """Solve a scene's segregation problem.

    Parameters
    ----------
    scene : Scene
        The problem.
    method : str
        Integrator name (see ``polyseg methods``); ``"tvd"`` is the paper's
        explicit scheme.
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
    result = _solve(scene, method, t_eval, rtol, atol, steady_tol, progress, options)
    if steady_tol is not None and result.t_steady is None:
        _not_reached("solve", result.options["steady_tol"], *_closest(result),
                     "Result.t_steady is None (a criterion that levels off above steady_tol is this method's "
                     "error floor at these settings: loosen steady_tol or tighten the method's accuracy)")
    return result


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


def _solve(scene, method, t_eval, rtol, atol, steady_tol, progress, options) -> Result:
    """:func:`solve` without its warning that the steady state was not reached."""
    scene = _check_scene(scene)
    cls = get_integrator(method)
    t_eval = _output_times(scene, t_eval)
    for name, value in (("rtol", rtol), ("atol", atol)):
        if value is not None:
            if not cls.adaptive:
                raise ValueError(f"rtol/atol: method {method!r} is explicit and has no tolerances; "
                                 "control its accuracy with cfl")
            options[name] = value
    if steady_tol is not None:
        steady_tol = _check_positive("steady_tol", steady_tol)
        if scene.manufactured is not None:
            raise ValueError("steady_tol: a manufactured scene is driven by its source and has no steady state")
    progress = _progress_callback(progress)
    given = {**options, **({} if steady_tol is None else {"steady_tol": steady_tol})}  # Result.options
    model, phi0 = model_and_initial_state(scene)
    integrator = cls(model, **options)
    t_end = scene.t_end if steady_tol is not None else float(t_eval[-1])
    with contextlib.ExitStack() as stack:
        if progress is True:
            progress = stack.enter_context(TimeBar(t_end))
        report = None if progress is None else _reports(progress, integrator, t_end)
        raw = integrator.integrate(phi0, t_eval, t_end, steady_tol=steady_tol, progress=report)
    phi = raw.y.reshape(len(raw.t), model.nz, model.ns)
    stats = {k: (None if v is None else float(v) if k.endswith("time") or k == "min_phi" else int(v))
             for k, v in raw.stats.items()}
    return Result(scene=scene, model=model, method=method, t=raw.t, phi=phi,
                  stats=stats, t_steady=raw.t_steady, backend=raw.backend,
                  compile_times=dict(raw.compile_times), closest_steady=raw.closest_steady, options=given)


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
    tol = _check_positive("tol", tol)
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
    scene = _check_scene(scene_or_result)
    result = _solve(scene, method, [0.0], options.pop("rtol", None), options.pop("atol", None), tol,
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
