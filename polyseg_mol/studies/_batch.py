"""``solve_batch``: the points of a sweep of one skeleton as one vmapped, compiled program.

Where :func:`~._sweep.sweep` solves each point on its own (in this process
or in workers), ``solve_batch`` stacks the points' numbers (``C``, ``D``,
sizes, weights, densities, the initial state, output times, ``cfl``,
``max_steps``, ``steady_tol``) and runs them through ``jax.vmap`` of the one
whole-run function of the compiled TVD methods
(:func:`polyseg_mol.integrators._tvd_program.whole_run`), a single call into
XLA for the whole batch.  The step rule, the outputs, the steady stop and the
loop's checks are those of ``pm.solve`` with the same method, so the
numbers are the sweep's to round-off, and the Dataset is the sweep's: the
same variables, coordinates and attributes (``source`` and ``executor`` say
that a batch made it).

The points must share one skeleton (grid, size classes, the terms and their
limiter and flux, the number of output times); a swept field that changes it
is refused, by name.  One program per skeleton, method, steady stop on/off
and batch size, compiled once per process.
"""

from __future__ import annotations

import math
import time

import numpy as np

from .._result import Result
from .._run import _output_times, check_positive
from ..errors import SolverError
from ..integrators import get_integrator
from ..integrators._tvd_program import EXPLICIT_COST, NONFINITE, OK, TOO_MANY_STEPS, whole_run
from ..model._jax import jax_modules
from ..model._model import model_and_initial_state
from ..problem._scene import Scene
from ._points import classify, expand
from ._sweep import _dataset
from ._worker import PROFILES, SCALARS, STEADY_TOL, check_quantities, peak_rss_mb

METHODS = ("tvd-jax", "tvd-ssprk2-jax", "tvd-ssprk3-jax")
FAILURES = {
    NONFINITE: ("the state became NaN or infinite",
                "lower cfl, use a smooth limiter (vanalbada), or check the scene"),
    TOO_MANY_STEPS: ("too many steps", "raise max_steps, or use an implicit method"),
    EXPLICIT_COST: ("the stable step predicts more steps to reach t_end than max_steps",
                    "use an implicit method (cvode-gmres or cvode), a coarser grid, or raise max_steps"),
}


def solve_batch(scene, vary, *, method="tvd-ssprk3-jax", outputs=None, zip=False,  # noqa: A002
                steady_tol=None, cfl=None, **solve_options):
    """Run ``scene`` over swept fields in one vmapped compiled program; return the :func:`sweep` Dataset.

    Parameters
    ----------
    scene : Scene
    vary : dict
        ``{name: [values, ...]}`` as for :func:`~polyseg_mol.sweep`: scene keys that keep the
        skeleton (``"physics.C"``, ``"physics.D"``, ``"mixture.fractions"``, ``"sizes.values"`` of
        the same length, ``"time.t_end"`` ...) and the settings ``cfl``, ``max_steps``, ``steady_tol``.
    method : {"tvd-jax", "tvd-ssprk2-jax", "tvd-ssprk3-jax"}
        The compiled TVD scheme of every point.
    outputs : sequence or dict, optional
        Quantities per point, as for :func:`~polyseg_mol.sweep` (``"segregation_time"`` runs to the
        paper's criterion 0.01 unless ``steady_tol`` is given; functions of the point's ``Result``).
    zip : bool
        Pair the value lists instead of taking their product.
    steady_tol, cfl : float, optional
        As for :func:`~polyseg_mol.solve`, for every point.
    **solve_options
        ``t_eval`` and ``max_steps``, for every point.

    Returns
    -------
    xarray.Dataset
        As :func:`~polyseg_mol.sweep` with the same method gives: per point ``status`` (``ok`` or
        ``solver_error``, with its message), the statistics (``steps``, ``rhs_evals``, ``min_phi``
        per point; ``wall_time`` and ``compile_time`` those of the whole batch divided evenly
        among its points; ``peak_rss_mb`` this process's) and the quantities (NaN for a point
        that failed; ``segregation_time`` NaN where the criterion never fell to ``steady_tol``, without
        the warning a solve gives).  ``attrs["source"]`` is ``"polyseg_mol.solve_batch"``, ``attrs["executor"]``
        ``"jax.vmap"``.

    Raises
    ------
    ValueError
        For a method other than the compiled TVD schemes, a swept field that changes the skeleton
        (named), a setting the batch does not take, or a point the method cannot solve.
    """
    start = time.perf_counter()
    if not isinstance(scene, Scene):
        raise ValueError(f"scene: expected a polyseg_mol.Scene, got {type(scene).__name__}")
    if method not in METHODS:
        raise ValueError(f"method: solve_batch runs the compiled TVD methods {', '.join(METHODS)}; got "
                         f"{method!r} (pm.sweep runs any method)")
    unknown = sorted(set(solve_options) - {"t_eval", "max_steps"})
    if unknown:
        raise ValueError(f"{unknown[0]}: solve_batch takes the settings t_eval, max_steps, steady_tol and cfl "
                         "(one compiled program in this process: no workers, tolerances or progress)")
    quantities = check_quantities(outputs)
    fixed = {**solve_options, **{k: v for k, v in (("steady_tol", steady_tol), ("cfl", cfl)) if v is not None}}
    both = sorted(set(vary) & set(fixed)) if isinstance(vary, dict) else []
    if both:
        raise ValueError(f"{both[0]}: both swept and given as a fixed setting ({fixed[both[0]]!r}); "
                         "give one or the other")
    names, axes, points = expand(scene, vary, method=method, solve=fixed, zipped=zip)
    runs = [_prepare(point, _scene_of(scene, names, point), quantities) for point in points]
    _check_one_skeleton(names, points, runs)
    compile_start = time.perf_counter()
    imported = jax_modules.cache_info().currsize > 0
    jax, _ = jax_modules()
    import_time = 0.0 if imported else time.perf_counter() - compile_start  # a one-off cost, as the loop counts it
    stages = get_integrator(points[0].method).stages
    has_steady = any(r["steady_tol"] is not None for r in runs)
    args = _stacked(runs)
    model = runs[0]["model"]
    cache = model.shape_programs
    key = ("tvd-batch", stages, has_steady, len(runs), args[2].shape[1])
    compile_start, built = time.perf_counter(), key in cache
    program = cache.get(key, lambda: jax.jit(jax.vmap(whole_run(model, stages, has_steady))).lower(*args).compile())
    compile_time = import_time + (0.0 if built else time.perf_counter() - compile_start)
    out = jax.device_get(program(*args))
    wall = time.perf_counter() - start - compile_time
    shared = {"wall_time": wall / len(runs), "compile_time": compile_time / len(runs), "peak_rss_mb": peak_rss_mb()}
    records = [_record(points[k].method, runs[k], {n: v[k] for n, v in out.items()}, quantities, shared,
                       len(stages)) for k in range(len(runs))]
    ds = _dataset(scene, names, axes, points, records, quantities, zip, method,
                  attrs={"computed": len(points), "loaded": 0, "executor": "jax.vmap"})
    ds.attrs["source"] = "polyseg_mol.solve_batch"
    return ds


def _scene_of(scene, names, point):
    """The point's scene, as :func:`~._points.expand` made it (its TOML is what the sweep's worker reads)."""
    overrides = {n: v for n, v in zip(names, point.values, strict=True) if classify(n) == "scene"}
    return scene.override(overrides) if overrides else scene


def _prepare(point, scene, quantities) -> dict:
    """A point's model, numbers and settings, checked as :func:`polyseg_mol.solve` checks them."""
    if point.method not in METHODS:
        raise ValueError(f"method: solve_batch runs the compiled TVD methods {', '.join(METHODS)}; a point "
                         f"has {point.method!r}")
    settings = point.settings
    if "segregation_time" in quantities.values():  # as the sweep's worker does
        settings.setdefault("steady_tol", STEADY_TOL)
        settings.setdefault("t_eval", [0.0])
    t_eval = _output_times(scene, settings.pop("t_eval", None))
    tol = settings.pop("steady_tol", None)
    if tol is not None:
        tol = check_positive("steady_tol", tol)
        if scene.manufactured is not None:
            raise ValueError("steady_tol: a manufactured scene is driven by its source and has no steady state")
    for name in ("rtol", "atol"):
        if name in settings:
            raise ValueError(f"rtol/atol: method {point.method!r} is explicit and has no tolerances; "
                             "control its accuracy with cfl")
    model, phi0 = model_and_initial_state(scene)
    integrator = get_integrator(point.method)(model, **settings)  # validates cfl, max_steps; unknown options
    return {"scene": scene, "model": model, "phi0": phi0, "t_eval": t_eval, "steady_tol": tol,
            "t_end": scene.t_end if tol is not None else float(t_eval[-1]), "settings": integrator.settings,
            "given": {**settings, **({} if tol is None else {"steady_tol": tol})}}


def _check_one_skeleton(names, points, runs) -> None:
    methods = list(dict.fromkeys(p.method for p in points))
    if len(methods) > 1:
        raise ValueError(f"method: one compiled program runs one scheme; the points have {', '.join(methods)}: "
                         "call solve_batch once per method")
    first = runs[0]
    for point, run in zip(points, runs, strict=True):
        if run["model"].skeleton == first["model"].skeleton and run["t_eval"].size == first["t_eval"].size:
            continue
        changed = [n for n, a, b in zip(names, points[0].values, point.values, strict=True) if a != b]
        what = _difference(first, run)
        raise ValueError(f"vary: {', '.join(map(repr, changed))} changes the compiled program's skeleton "
                         f"({what}); solve_batch runs one program over points that share the grid, the size "
                         "classes, the terms (limiter, flux, diffusion on or off) and the number of output "
                         "times: sweep it with pm.sweep, or call solve_batch once per value")


def _difference(a, b) -> str:
    ma, mb = a["model"], b["model"]
    if ma.nz != mb.nz:
        return f"nz {ma.nz} -> {mb.nz}"
    if ma.ns != mb.ns:
        return f"{ma.ns} -> {mb.ns} size classes"
    if a["t_eval"].size != b["t_eval"].size:
        return f"{a['t_eval'].size} -> {b['t_eval'].size} output times"
    return "the model's terms or their structure"


def _stacked(runs):
    """The batch's arguments of the vmapped run: each point's numbers stacked on a leading axis."""
    jax, _ = jax_modules()
    p = jax.tree.map(lambda *leaves: np.stack([np.asarray(v, dtype=float) for v in leaves]),
                     *[r["model"].parameters() for r in runs])

    def column(fn, dtype=float):
        return np.array([fn(r) for r in runs], dtype=dtype)

    return (p, np.stack([r["phi0"].reshape(-1) for r in runs]), np.stack([r["t_eval"] for r in runs]),
            column(lambda r: r["t_end"]), column(lambda r: r["settings"]["cfl"]),
            column(lambda r: r["settings"]["max_steps"], np.int64),
            column(lambda r: -math.inf if r["steady_tol"] is None else r["steady_tol"]),
            column(lambda r: r["model"].separated_rate()))


def _record(method, run, out, quantities, shared, stages) -> dict:
    """A point's record as the sweep's worker makes it (:func:`~._worker.run_point`)."""
    steps = int(out["steps"])
    stats = {"steps": steps, "rejected_steps": 0, "rhs_evals": stages * steps + 1, "jac_evals": 0,
             "linear_solves": 0, "restarts": 0, "min_phi": float(out["min_phi"]), **shared}
    status = int(out["status"])
    if status != OK:
        reason, advice = FAILURES[status]
        if status != NONFINITE:
            reason = f"{reason} (max_steps = {run['settings']['max_steps']})"
        error = SolverError(method, float(out["t"]), {k: v for k, v in stats.items() if k != "peak_rss_mb"},
                            reason, advice)
        return {"status": "solver_error", "message": str(error), "stats": stats, "values": {}}
    n = int(out["recorded"])
    t, phi = run["t_eval"][:n], out["phi"][:n]
    t_steady = float(out["t_steady"]) if bool(out["steady"]) else None
    if t_steady is not None:
        t, phi = np.append(t, t_steady), np.concatenate([phi, out["phi_steady"][None]])
    result = Result(scene=run["scene"], model=run["model"], method=method, t=t, phi=phi,
                    stats={k: v for k, v in stats.items() if k != "peak_rss_mb"}, t_steady=t_steady,
                    backend="jax", compile_times={}, options=dict(run["given"]))
    values = {}
    for name, spec in quantities.items():
        if callable(spec):
            values[name] = np.asarray(spec(result), dtype=float)
        elif spec == "segregation_time":
            values[name] = np.asarray(math.nan if t_steady is None else t_steady)
        elif spec in SCALARS:
            values[name] = np.asarray(SCALARS[spec](result))
        else:
            values[name] = np.asarray(PROFILES[spec](result), dtype=float)
    return {"status": "ok", "message": "", "stats": stats, "values": values}
