"""One run of one method: the scene, output times and options checked, the integrator run, a Result built."""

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


def check_scene(scene) -> Scene:
    if not isinstance(scene, Scene):
        raise SceneError(f"scene: expected a polyseg_mol.Scene, got {type(scene).__name__}; build one "
                         "with Scene(...), Scene.from_dict(...), Scene.from_toml(path) or Scene.builtin(name)")
    return scene


def check_positive(name, value):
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


def run(scene, method, t_eval, rtol, atol, steady_tol, progress, options) -> Result:
    """One run of ``method``: :func:`~polyseg_mol.solve` without its warning that the steady state was not
    reached, and without its error estimates and automatic choices."""
    scene = check_scene(scene)
    cls = get_integrator(method)
    t_eval = _output_times(scene, t_eval)
    for name, value in (("rtol", rtol), ("atol", atol)):
        if value is not None:
            if not cls.adaptive:
                raise ValueError(f"rtol/atol: method {method!r} is explicit and has no tolerances; "
                                 "control its accuracy with cfl")
            options[name] = value
    if steady_tol is not None:
        steady_tol = check_positive("steady_tol", steady_tol)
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
