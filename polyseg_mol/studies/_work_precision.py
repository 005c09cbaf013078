"""Work-precision: error against cost for several methods over their accuracy settings.

Adaptive methods run over ``rtol`` (``atol = atol_ratio * rtol``), explicit
ones over ``cfl``.  Every (method, setting) point runs ``repeats`` times in
rounds, the methods interleaved within each round so that machine load hits
all of them alike; the first round gives every point a fresh worker process,
so that its ``peak_rss_mb`` is its own.  Wall time excludes compilation
(``compile_time`` is reported apart); the table has the minimum and the
median over the rounds.  The error is the largest over the outputs (the last
only against a steady state), against the reference (an exact solution, a Result, or by default a tight ``cvode`` run
at rtol 1e-11), in the chosen norm over z and s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..exact._error import check_norm, largest_norm
from ..integrators import get_integrator
from ._protocol import Study
from ._sweep import sweep

DEFAULT_RTOLS = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8)
DEFAULT_CFLS = (0.8, 0.4, 0.2, 0.1)
REFERENCE = {"method": "cvode", "rtol": 1e-11, "atol": 1e-14}


@dataclass(repr=False)
class WorkPrecision(Study):
    """The work-precision table (pandas DataFrame, one row per method and setting) and its summaries.

    Follows the :class:`~polyseg_mol.studies.Study` protocol.  ``reference``
    names what the errors are measured against (None where unknown).
    """

    table: object
    norm: str
    reference: str | None = None

    @property
    def methods(self) -> list:
        """The methods of the study, in the table's order."""
        return list(dict.fromkeys(self.table["method"]))

    @property
    def attrs(self) -> dict:
        """``methods`` (comma-separated), ``quantity`` (``phi``), ``norm`` and ``reference`` (where known)."""
        reference = {} if self.reference is None else {"reference": self.reference}
        return {"methods": ", ".join(self.methods), "quantity": "phi", "norm": self.norm, **reference}

    @property
    def pareto(self):
        """Rows not beaten in both error and minimum wall time by another row."""
        t = self.table[self.table["status"] == "ok"].sort_values("wall_min")
        best = math.inf
        keep = []
        for i, row in t.iterrows():
            if row["error"] < best:
                keep.append(i)
                best = row["error"]
        return self.table.loc[keep]

    def cost_at(self, error: float):
        """Each method's minimum wall time at ``error``, and which kind of value it is.

        Parameters
        ----------
        error : float
            The target error (positive), in the study's norm.

        Returns
        -------
        pandas.DataFrame
            One row per method (index ``method``, in the table's order), columns
            ``wall_min`` and ``bound``:

            - ``"interpolated"``: the method's errors bracket ``error``; its
              wall time interpolated in log-log between its points;
            - ``"at most"``: every point of the method is at least as accurate
              as ``error``, so the cost of reaching ``error`` is at most that of
              its cheapest point, whose wall time is given;
            - ``"unreached"``: no point of the method is as accurate (or none
              ran); ``wall_min`` is NaN.
        """
        import pandas as pd

        if not _is_number(error) or not 0 < error < math.inf:
            raise ValueError(f"error: a positive number, got {error!r}")
        target = math.log(error)
        ok = self.table[(self.table["status"] == "ok") & np.isfinite(self.table["error"])
                        & np.isfinite(self.table["wall_min"])]
        out = {}
        for method in self.table["method"].unique():
            rows = ok[ok["method"] == method]
            e, w = np.log(rows["error"].to_numpy()), np.log(rows["wall_min"].to_numpy())
            order = np.argsort(e)
            e, w = e[order], w[order]
            if e.size and e[0] <= target <= e[-1]:
                out[method] = (float(np.exp(np.interp(target, e, w))), "interpolated")
            elif e.size and target > e[-1]:
                out[method] = (float(rows["wall_min"].min()), "at most")
            else:
                out[method] = (math.nan, "unreached")
        return pd.DataFrame.from_dict(out, orient="index", columns=["wall_min", "bound"]).rename_axis("method")

    def plot(self, ax=None):
        """Log error against log wall time, one line per method; returns the Figure."""
        from ..io.plotting import draw_work_precision

        return draw_work_precision(self.table, norm=self.norm, ax=ax)


def _methods(methods) -> list:
    """``methods`` as a list of distinct names (one name alone is a list of one)."""
    if isinstance(methods, str):
        return [methods]
    if not hasattr(methods, "__iter__") or isinstance(methods, (bytes, dict)):
        raise ValueError(f"methods: a method name or a list of them, e.g. ['cvode', 'tvd'], got {methods!r}")
    methods = list(methods)
    if not methods:
        raise ValueError("methods: give at least one method")
    for m in methods:
        if not isinstance(m, str):
            raise ValueError(f"methods: names of methods (strings), got {m!r}")
        if methods.count(m) > 1:
            raise ValueError(f"methods: {m!r} is given more than once")
    return methods


def _is_number(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)


def _settings(methods, settings, atol_ratio):
    """Per method, the name of its accuracy setting and its values, validated before any work."""
    example = "{'cvode': [1e-4, 1e-6], 'tvd': [0.4, 0.2]}"
    if settings is None:
        settings = {}
    if not isinstance(settings, dict):
        raise ValueError(f"settings: a dict of method -> list of rtol (adaptive) or cfl (explicit) values, "
                         f"e.g. {example}; got {settings!r}")
    for m in settings:
        if m not in methods:
            raise ValueError(f"settings: {m!r} is not one of the methods ({', '.join(map(str, methods))})")
    chosen = {}
    for m in methods:
        cls = get_integrator(m)
        name = "rtol" if cls.adaptive else "cfl"
        given = settings.get(m)
        form = f"{{{m!r}: {[1e-4, 1e-6] if cls.adaptive else [0.4, 0.2]}}}"
        if given is None:
            values = list(DEFAULT_RTOLS if cls.adaptive else DEFAULT_CFLS)
        elif isinstance(given, (str, bytes, dict)) or not hasattr(given, "__iter__"):
            raise ValueError(f"settings[{m!r}]: a list of {name} values, e.g. {form}; got {given!r}")
        else:
            values = list(given)
            if not values:
                raise ValueError(f"settings[{m!r}]: method {m!r} needs at least one {name}, e.g. {form}")
            if not all(_is_number(v) for v in values):
                raise ValueError(f"settings[{m!r}]: a list of {name} values (numbers), e.g. {form}; got {given!r}")
        declared = {o.name: o for o in cls.options}
        try:
            for v in values:
                declared[name].validate(v, m)
                if name == "rtol" and "atol" in declared:
                    declared["atol"].validate(v * atol_ratio, m)
        except ValueError as exc:
            raise ValueError(f"settings[{m!r}]: {exc}") from None
        chosen[m] = (name, values)
    return chosen


def _check_points_steady(scene, ds, plan, steady_tol):
    """Refuse to compare a point that is not at a steady state with the exact steady state."""
    from ..exact._steadiness import check_steady
    from ..model._model import Model

    model = Model.from_scene(scene)
    for k, (m, name, value) in enumerate(plan):
        point = ds.isel(point=k)
        if str(point.status.values) != "ok":
            continue
        t = point["t"].values[~np.isnan(point["t"].values)]
        phi = point["phi"].values[: t.size, : scene.nz, : scene.n_sizes]
        check_steady(model, phi[-1:], t[-1:], steady_tol=steady_tol, what=f"method {m!r} at {name} = {value:g}")


def work_precision(scene, methods, *, settings=None, reference=None, repeats=3, norm="max", atol_ratio=1e-3,
                   workers=1, progress=False, **solve_options) -> WorkPrecision:
    """Error against wall time of ``methods`` over their accuracy settings on ``scene``.

    Parameters
    ----------
    scene : Scene
    methods : str or sequence of str
        One method name, or several (each once).
    settings : dict, optional
        ``{method: [rtol or cfl values]}``, e.g. ``{"cvode": [1e-4, 1e-6],
        "tvd": [0.4, 0.2]}``: rtol for adaptive methods, cfl for explicit ones;
        default rtol 1e-3 ... 1e-8, cfl 0.8 ... 0.1.  Checked before any work.
    reference : exact reference, Result or None
        Default: ``cvode`` at rtol 1e-11, atol 1e-14.  Against an exact
        steady state every point must be steady at its last output (see
        :func:`polyseg_mol.exact.error`); that is checked after the first round.
    repeats : int
        Rounds; the table gives the minimum and median wall time over them.
    norm : {"l1", "l2", "max"}
    atol_ratio : float
        ``atol = atol_ratio * rtol`` for adaptive methods.
    workers : int
        Worker processes per round (1 keeps the timings free of contention).
    progress : bool
        A progress bar per round on stderr (drawn on a terminal only).

    Raises
    ------
    ValueError
        Bad input, before any work; against an exact steady state, a point
        not at a steady state (its steady criterion, where and the threshold).
    """
    import pandas as pd

    check_norm(norm)
    if isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 1:
        raise ValueError(f"repeats: a positive integer, got {repeats!r}")
    if not _is_number(atol_ratio) or not 0 < atol_ratio < math.inf:
        raise ValueError(f"atol_ratio: a positive number, got {atol_ratio!r}")
    chosen = _settings(_methods(methods), settings, atol_ratio)
    depth = max(len(v) for _, v in chosen.values())
    plan = [(m, name, values[k]) for k in range(depth) for m, (name, values) in chosen.items() if k < len(values)]
    vary = {"method": [m for m, _, _ in plan],
            "rtol": [v if n == "rtol" else None for _, n, v in plan],
            "atol": [v * atol_ratio if n == "rtol" else None for _, n, v in plan],
            "cfl": [v if n == "cfl" else None for _, n, v in plan]}
    rounds = []
    for r in range(repeats):
        rounds.append(sweep(scene, vary, zip=True, outputs=["phi", "t"], workers=workers,
                            fresh=(r == 0 and workers > 0), progress=progress and f"round {r + 1}/{repeats}",
                            **solve_options))
        if r == 0 and getattr(reference, "steady", False):  # before the repeats: a wrong study is refused early
            _check_points_steady(scene, rounds[0], plan, solve_options.get("steady_tol"))
    reference_at = _reference_state(scene, reference, solve_options)
    rows = []
    for k, (m, name, value) in enumerate(plan):
        first = rounds[0].isel(point=k)
        status = str(first.status.values)
        error = math.nan
        if status == "ok":
            t = first["t"].values[~np.isnan(first["t"].values)]
            phi = first["phi"].values[: t.size, : scene.nz, : scene.n_sizes]
            if getattr(reference, "steady", False):  # a steady state: the last output only
                t, phi = t[-1:], phi[-1:]
            e = phi - np.stack([reference_at(ti) for ti in t])
            error = largest_norm(e, np.asarray(_weights(scene)), 1.0 / scene.nz, norm)
        walls = np.array([float(r.wall_time.values[k]) for r in rounds])
        rows.append({"method": m, "setting": name, "value": value, "status": status, "error": error,
                     "wall_min": float(np.nanmin(walls)) if np.any(np.isfinite(walls)) else math.nan,
                     "wall_median": float(np.nanmedian(walls)) if np.any(np.isfinite(walls)) else math.nan,
                     "compile_time": float(first.compile_time.values), "steps": float(first.steps.values),
                     "rhs_evals": float(first.rhs_evals.values), "jac_evals": float(first.jac_evals.values),
                     "linear_solves": float(first.linear_solves.values),
                     "peak_rss_mb": float(first.peak_rss_mb.values), "message": str(first.message.values)})
    order = {m: i for i, m in enumerate(chosen)}
    table = pd.DataFrame(rows).sort_values(["method", "value"], key=lambda c: c.map(order) if c.name == "method"
                                           else -c, kind="stable").reset_index(drop=True)
    return WorkPrecision(table=table, norm=norm, reference=_reference_name(reference))


def _reference_name(reference) -> str:
    """What the errors are measured against, in words."""
    if reference is None:
        return f"{REFERENCE['method']} at rtol {REFERENCE['rtol']:g}, atol {REFERENCE['atol']:g}"
    if hasattr(reference, "cell_averages"):
        return str(getattr(reference, "name", type(reference).__name__))
    return f"a {reference.method} run"


def _weights(scene):
    from ..model._mixture import size_classes

    return size_classes(scene).w


def _reference_state(scene, reference, solve_options):
    """``t -> phi`` of the reference at an output time."""
    if reference is not None and hasattr(reference, "cell_averages"):
        return lambda t: reference.cell_averages(scene.nz, t)
    if reference is None:
        from .._solve import solve

        options = {k: v for k, v in solve_options.items() if k in ("steady_tol", "t_eval")}
        reference = solve(scene, **REFERENCE, **options)
    return lambda t: reference.phi[int(np.argmin(np.abs(reference.t - t)))]
