"""``sweep``: a product (or zipped list) of scene overrides and solve settings, as one Dataset."""

from __future__ import annotations

import math

import numpy as np

from ..problem._scene import Scene
from ._executors import executor as make_executor
from ._points import coordinates, dimension_name, expand
from ._store import PointStore
from ._worker import check_quantities

STAT_NAMES = ("steps", "rejected_steps", "rhs_evals", "jac_evals", "linear_solves", "wall_time", "compile_time",
              "min_phi", "peak_rss_mb")
#: extra dimension names of the built-in profiles
PROFILE_DIMS = {"sbar": ("cell",), "phi": ("output", "cell", "class"), "t": ("output",)}


def sweep(scene, vary, *, method="tvd", outputs=None, zip=False, workers=None, scheduler=None,  # noqa: A002
          timeout=None, store=None, resume=False, progress=False, fresh=False, **solve_options):
    """Run ``scene`` over swept fields and settings; return one labelled ``xarray.Dataset``.

    Parameters
    ----------
    scene : Scene
    vary : dict
        ``{name: [values, ...]}``; a name is a scene key (``"physics.C"``,
        ``"numerics.limiter"``, ``"sizes.values"``, ...) or a solve setting
        (``"method"``, ``"rtol"``, ``"atol"``, ``"steady_tol"``, a method
        option such as ``"cfl"``).
    method : str
        Integrator of every point, unless ``method`` is swept.
    outputs : sequence or dict, optional
        Quantities per point: ``"segregation_time"`` (runs to the paper's
        criterion 0.01 unless ``steady_tol`` is given), ``"mass_error"``,
        ``"partition_error"``, ``"min_phi"``, ``"t_final"``, ``"sbar"``
        (at the last output), ``"phi"`` (every output), or ``{name:
        function(result)}`` with a picklable function giving a number or array.
    zip : bool
        Pair the value lists (equal lengths, dimension ``point``) instead of
        taking their product (one dimension per name).
    workers : int, optional
        Worker processes (default one per core); 0 runs in this process.
    scheduler : str, optional
        ``"local"`` (a dask ``LocalCluster`` of ``workers``) or the address
        of a running dask scheduler, e.g. ``"tcp://host:8786"``.
    timeout : float, optional
        Seconds a point may run (worker processes or dask only).
    store : path, optional
        Directory where each finished point is written at once.  Without
        ``resume``, the points an earlier sweep stored there are removed
        first.
    resume : bool
        Load the points already in ``store`` instead of recomputing them
        (those whose work matches; stored points beyond this sweep's are
        removed).
    progress : bool or str
        A progress bar over points on stderr (tqdm; drawn on a terminal
        only); a string labels it.
    fresh : bool
        A new worker process for every point (local processes only), so that
        ``peak_rss_mb`` is that point's peak (imports included).
    **solve_options
        Passed to :func:`polyseg_mol.solve` for every point; a setting that
        is also swept is refused.

    Returns
    -------
    xarray.Dataset
        Per point: ``status`` (``ok``, ``solver_error``, ``error``, ``timeout``,
        ``crashed``), ``message``, the statistics (``steps`` ... ``wall_time``,
        ``compile_time``, and ``peak_rss_mb``: the peak resident memory of the
        process that ran the point, so far; NaN where a method or a failed point has none) and
        the quantities (NaN for a failed point).  Attributes: ``methods``
        (comma-separated, those of the points), ``quantities`` (the names of
        ``outputs``), ``computed`` (the number of points run) and ``loaded``
        (the number read from ``store``).

    Notes
    -----
    The studies (:class:`~polyseg_mol.studies.Study`) are built on this
    dataset; a sweep returns it as it is, since it already is what a study's
    :meth:`~polyseg_mol.studies.Study.to_dataset` gives (its per-point
    scalars as a table: ``ds[names].to_dataframe()``) and has no one figure.
    :func:`polyseg_mol.io.save` writes it by suffix (``.nc``).
    """
    if not isinstance(scene, Scene):
        raise ValueError(f"scene: expected a polyseg_mol.Scene, got {type(scene).__name__}")
    quantities = check_quantities(outputs)
    both = sorted(set(vary) & set(solve_options)) if isinstance(vary, dict) else []
    if both:  # the swept values would silently replace the fixed one
        raise ValueError(f"{both[0]}: both swept and given as a fixed setting ({solve_options[both[0]]!r}); "
                         "give one or the other")
    names, axes, points = expand(scene, vary, method=method, solve=solve_options, zipped=zip)
    if resume and store is None:
        raise ValueError("resume: needs the store directory the earlier run wrote")
    run = make_executor(workers, scheduler, timeout, fresh)
    saved = PointStore(store) if store is not None else None
    if saved is not None:  # no point of an earlier sweep outlives this one (resumed: those beyond its points)
        saved.discard(keep=len(points) if resume else 0)
    records = [None] * len(points)
    if saved is not None and resume:
        for k, point in enumerate(points):
            records[k] = saved.load(k, point.key)
    loaded = sum(r is not None for r in records)
    todo = [k for k, r in enumerate(records) if r is None]

    from ..io._progress import point_counter

    bar = point_counter(len(points), progress, initial=loaded)

    def done(j, record):
        k = todo[j]
        records[k] = record
        if saved is not None:
            saved.save(k, points[k].key, record)
        bar.update(1)

    try:
        if todo:
            run.run([points[k] for k in todo], quantities, done)
    finally:
        bar.close()
    return _dataset(scene, names, axes, points, records, quantities, zip, method,
                    attrs={"computed": len(todo), "loaded": loaded, "executor": run.name})


def point_table(ds):
    """A sweep's per-point scalars as a ``pandas.DataFrame``, one row per point (what ``polyseg sweep`` prints).

    A column per swept name (list values as their JSON text, from the
    ``<name>_values`` coordinate), then the status, message, statistics and
    scalar quantities.
    """
    import json

    scalars = [v for v in ds.data_vars if ds[v].dims == ds.status.dims]
    frame = ds[scalars].to_dataframe().reset_index()
    for name in ds.coords:
        coord = ds[name]
        if not (str(name).endswith("_values") and "key" in coord.attrs):
            continue
        var, dim = str(name)[: -len("_values")], coord.dims[0]
        if coord.ndim == 1:
            texts = [str(v) for v in coord.values]
        else:
            texts = [json.dumps([x for x in row.tolist() if x == x] if row.ndim == 1 else row.tolist())
                     for row in coord.values]
        column = [texts[int(i)] for i in (frame[dim] if dim in frame else range(len(frame)))]
        if var in frame:
            frame[var] = column
        else:
            frame.insert(1, var, column)
    return frame


def _dataset(scene, names, axes, points, records, quantities, zipped, method, attrs):
    import xarray as xr

    dims = ("point",) if zipped else tuple(dimension_name(n) for n in names)
    shape = (len(points),) if zipped else tuple(len(v) for v in axes)
    coords = {}
    for n, values in zip(names, axes, strict=True):
        coords.update(coordinates(n, values, "point" if zipped else dimension_name(n), own_dimension=not zipped))
    where = [p.index for p in points]

    def gather(fn, dtype, fill, extra=()):
        out = np.full(shape + extra, fill, dtype=dtype)
        for idx, record in zip(where, records, strict=True):
            value = fn(record)
            if value is None:
                continue
            if dtype is object:
                out[idx] = value
            else:
                value = np.asarray(value)
                out[idx + tuple(slice(0, n) for n in value.shape)] = value
        return out

    data = {
        "status": (dims, gather(lambda r: r["status"], object, "")),
        "message": (dims, gather(lambda r: r["message"], object, "")),
    }
    if "method" not in names:  # else the coordinate says it
        data["method"] = (dims, np.array([p.method for p in points], dtype=object).reshape(shape))
    for stat in STAT_NAMES:
        data[stat] = (dims, gather(lambda r, s=stat: r["stats"].get(s, math.nan), float, math.nan))
    for name, spec in quantities.items():
        shapes = [np.shape(r["values"][name]) for r in records if name in r["values"]]
        ndim = max((len(s) for s in shapes), default=0)
        extra = tuple(max((s[d] for s in shapes if len(s) == ndim), default=0) for d in range(ndim))
        labels = PROFILE_DIMS.get(spec) if isinstance(spec, str) else None
        extra_dims = labels if labels and len(labels) == ndim else tuple(f"{name}_dim{d}" for d in range(ndim))
        data[name] = (dims + extra_dims, gather(lambda r, n=name: r["values"].get(n), float, math.nan, extra))
    methods = ", ".join(dict.fromkeys(p.method for p in points))
    return xr.Dataset(data, coords=coords, attrs={"scene_toml": scene.to_toml(), "default_method": method,
                                                   "methods": methods, "quantities": ", ".join(quantities),
                                                   "source": "polyseg_mol.sweep", **attrs})
