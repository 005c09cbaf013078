"""``solve``: one entry point for every integrator."""

from __future__ import annotations

import math

import numpy as np

from ._errors import SceneError
from ._integrators import get_integrator
from ._model import model_and_initial_state
from ._result import Result


def _check_tolerance(name, value):
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (0 < value < 1):
        raise ValueError(f"{name}: must be a number in (0, 1), got {value!r}")
    return float(value)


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
        Output times in [0, scene.t_end], increasing; default the scene's.
    rtol, atol : float, optional
        Tolerances of adaptive (implicit) methods; explicit TVD methods take
        their accuracy from ``cfl`` and reject tolerances.
    steady_tol : float, optional
        Stop as soon as ``int int |dphi/dt| dz ds <= steady_tol`` (paper
        section 4.3); the crossing time is ``Result.t_steady``.
    progress : callable, optional
        Called as ``progress(t)`` during the run.
    **options
        Method options (e.g. ``cfl`` for TVD).

    Returns
    -------
    Result
    """
    model, phi0 = model_and_initial_state(scene)
    t_eval = scene.output_times if t_eval is None else np.asarray(t_eval, dtype=float).reshape(-1)
    if t_eval.size == 0 or not np.all(np.isfinite(t_eval)):
        raise SceneError("t_eval: must hold at least one finite time")
    if np.any(np.diff(t_eval) <= 0) or t_eval[0] < 0 or t_eval[-1] > scene.t_end:
        raise SceneError(f"t_eval: times must increase within [0, t_end = {scene.t_end}]")
    rtol = _check_tolerance("rtol", rtol)
    atol = _check_tolerance("atol", atol)
    if steady_tol is not None and (not isinstance(steady_tol, (int, float)) or not steady_tol > 0
                                   or not math.isfinite(steady_tol)):
        raise ValueError(f"steady_tol: must be a positive number, got {steady_tol!r}")
    adapter_cls = get_integrator(method)
    if rtol is not None or atol is not None:
        if "rtol" not in adapter_cls.defaults:
            raise ValueError(f"rtol/atol: method {method!r} is explicit and has no tolerances; "
                             "control its accuracy with cfl")
        options = {**options, "rtol": rtol or adapter_cls.defaults["rtol"],
                   "atol": atol or adapter_cls.defaults["atol"]}
    adapter = adapter_cls(model, method, **options)
    raw = adapter.integrate(phi0, t_eval, scene.t_end, steady_tol=steady_tol, progress=progress)
    phi = raw.y.reshape(len(raw.t), model.nz, model.ns)
    stats = {k: (None if v is None else float(v) if k.endswith("time") else int(v))
             for k, v in raw.stats.items()}
    return Result(scene=scene, model=model, method=method, t=raw.t, phi=phi,
                  stats=stats, t_steady=raw.t_steady)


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
        Threshold, default 0.01 as in the paper.
    method, **options
        Passed to :func:`solve` for a scene.

    Returns
    -------
    float
        The time, or nan if the criterion is not met by ``t_end``.
    """
    if isinstance(scene_or_result, Result):
        from ._diagnostics import crossing_time

        r = scene_or_result
        return crossing_time(r.t, r.steady_criterion, tol)
    result = solve(scene_or_result, method=method, t_eval=[0.0], steady_tol=tol, **options)
    return math.nan if result.t_steady is None else float(result.t_steady)
