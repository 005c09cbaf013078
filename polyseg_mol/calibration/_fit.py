"""``fit``: weighted least squares of named scene parameters to observations, and the ``Fit`` record.

The residuals are ``(model - observed) / sigma`` at the table's rows
(:mod:`._data`), minimised by scipy's ``least_squares`` (trust-region
reflective, within each parameter's bounds) with the exact Jacobian: one
:func:`~polyseg_mol.calibration.sensitivity` run per scene and parameter
point gives both the residuals and their derivatives, cached by the point.

With ``sigma`` known the covariance is the unscaled ``(J^T J)^-1`` of the
weighted Jacobian at the estimate.  Identifiability is read off the singular
values of that Jacobian with each column scaled to unit length (so that the
number measures how nearly the parameters' effects coincide, not their
units): singular values below ``RANK_RTOL`` times the largest span the null
directions, and a parameter with a component above ``NULL_WEIGHT`` in one of
them is not identifiable: no standard error, an interval spanning its bounds.
A parameter the fit leaves on a bound has no standard error either; its
interval runs from the bound to where the profile likelihood rises by the
one-sided quantile (:mod:`._profile`).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..problem._scene import Scene
from ._data import read
from ._objective import STEADY_TOL, Objective, refitter
from ._parameters import parse, with_values
from ._profile import interval, rise_quantile
from ._sensitivity import ENGINES, settings_of

RANK_RTOL = 1e-8  #: a column-scaled singular value below this times the largest is a null direction
NULL_WEIGHT = 1e-3  #: a parameter with a larger component in a null direction is not identifiable


@dataclass(frozen=True, eq=False)
class Fit:
    """The estimate of a :func:`fit`, its uncertainty and how it was reached.

    Attributes
    ----------
    params : tuple of str
    estimates, stderr : dict
        Per parameter its estimate and standard error (None where the parameter is at a bound or not
        identifiable).
    covariance, correlation : ndarray, shape (P, P)
        ``(J^T J)^-1`` of the weighted Jacobian over the free identifiable parameters (sigma taken as
        known, not rescaled by chi2); NaN rows and columns for the others.
    intervals : dict
        Per parameter ``(lo, hi)`` at ``level``; ``interval_kind`` says how each was found: ``"wald"``
        (estimate +- z stderr, clipped to the bounds), ``"profile"``, ``"one-sided profile"`` (from a
        bound) or ``"bounds"`` (not identifiable).
    at_bound, identifiable : dict of bool
    rank : int
    condition : float
        Of the weighted Jacobian with unit columns (inf when rank deficient); ``singular_values`` its
        singular values.
    chi2 : float
    dof : int
        Observations less parameters.
    residuals : pandas.DataFrame
        The table with the columns ``model`` and ``residual`` (``(model - observed) / sigma``).
    scene : Scene or tuple of Scene
        The fitted scene(s).
    result : Result, tuple of Result, or None
        The run(s) at the estimate by the fitted method (None for a loaded fit).
    stats : dict
        ``solves`` (sensitivity runs), ``gradient_evaluations`` (Jacobians used), ``nfev``, ``njev``,
        ``profile`` (its refits and solves), wall times.
    """

    params: tuple[str, ...]
    estimates: dict
    stderr: dict
    covariance: np.ndarray
    correlation: np.ndarray
    intervals: dict
    interval_kind: dict
    at_bound: dict
    identifiable: dict
    rank: int
    condition: float
    singular_values: np.ndarray
    chi2: float
    dof: int
    residuals: object
    scene: object
    result: object = None
    stats: dict = field(default_factory=dict)
    success: bool = True
    message: str = ""
    level: float = 0.95
    method: str = "cvode"
    quantity: str = "phi"

    def summary(self) -> str:
        """Each parameter's estimate +- standard error, its interval and flags; the fit's chi2, rank and cost."""
        scenes = self.scene if isinstance(self.scene, tuple) else (self.scene,)
        lines = [f"Fit of {', '.join(self.params)} to {len(self.residuals)} {self.quantity} observations of "
                 f"{', '.join(repr(s.name) for s in scenes)} by {self.method}: "
                 f"{'converged' if self.success else 'NOT converged'} ({self.message})"]
        width = max(len(n) for n in self.params)
        for n in self.params:
            se = self.stderr[n]
            flags = [f for f, on in (("at bound", self.at_bound[n]), ("not identifiable", not self.identifiable[n]))
                     if on]
            lo, hi = self.intervals[n]
            lines.append(f"  {n:<{width}} = {self.estimates[n]:.6g}" + (f" +- {se:.3g}" if se is not None else "")
                         + f"   {100 * self.level:g}% interval [{lo:.6g}, {hi:.6g}] ({self.interval_kind[n]})"
                         + (f"  [{', '.join(flags)}]" if flags else ""))
        lines.append(f"  chi2 {self.chi2:.6g} on {self.dof} dof; rank {self.rank} of {len(self.params)}, "
                     f"condition {self.condition:.3g} (weighted Jacobian, unit columns)")
        s = self.stats
        lines.append(f"  cost: {s.get('solves')} solves, {s.get('gradient_evaluations')} gradient evaluations "
                     f"(nfev {s.get('nfev')}, njev {s.get('njev')}), wall time {s.get('wall_time', 0.0):.3g} s")
        return "\n".join(lines)

    def __repr__(self) -> str:
        parts = [f"{n}={self.estimates[n]:.5g}" + (f"+-{self.stderr[n]:.2g}" if self.stderr[n] is not None
                                                   else " (at bound)" if self.at_bound[n] else " (unidentified)")
                 for n in self.params]
        return f"<Fit {', '.join(parts)}; chi2 {self.chi2:.4g} on {self.dof} dof by {self.method}>"

    def _record(self) -> dict:
        scenes = self.scene if isinstance(self.scene, tuple) else (self.scene,)
        frame = self.residuals
        return {"params": list(self.params), "estimates": self.estimates, "stderr": self.stderr,
                "covariance": np.asarray(self.covariance).tolist(),
                "correlation": np.asarray(self.correlation).tolist(),
                "intervals": {k: list(v) for k, v in self.intervals.items()}, "interval_kind": self.interval_kind,
                "at_bound": self.at_bound, "identifiable": self.identifiable, "rank": self.rank,
                "condition": self.condition, "singular_values": np.asarray(self.singular_values).tolist(),
                "chi2": self.chi2, "dof": self.dof, "stats": _plain(self.stats), "success": self.success,
                "message": self.message, "level": self.level, "method": self.method, "quantity": self.quantity,
                "scenes": [s.to_dict() for s in scenes], "several": isinstance(self.scene, tuple),
                "residuals": {str(c): frame[c].tolist() for c in frame.columns}}

    def to_dataset(self):
        """The fit as an ``xarray.Dataset``: estimates, errors, intervals, covariance (dims ``param``,
        ``param2``) and residual columns (dim ``row``); the rest (scenes, stats, kinds) JSON in attrs."""
        import xarray as xr

        rec = self._record()
        nan = [math.nan if rec["stderr"][n] is None else rec["stderr"][n] for n in self.params]
        data = {"estimate": ("param", [rec["estimates"][n] for n in self.params]), "stderr": ("param", nan),
                "interval_lo": ("param", [rec["intervals"][n][0] for n in self.params]),
                "interval_hi": ("param", [rec["intervals"][n][1] for n in self.params]),
                "covariance": (("param", "param2"), np.asarray(self.covariance)),
                "correlation": (("param", "param2"), np.asarray(self.correlation))}
        data |= {f"residuals_{c}": ("row", np.asarray(v)) for c, v in rec["residuals"].items()}
        kept = ("estimates", "stderr", "intervals", "covariance", "correlation", "residuals")
        attrs = {"record": json.dumps({k: v for k, v in rec.items() if k not in kept})}
        return xr.Dataset(data, coords={"param": list(self.params), "param2": list(self.params)}, attrs=attrs)

    def save(self, path) -> Path:
        """Write the fit to ``path``: JSON for ``.json``, netCDF for ``.nc`` (both read back by :meth:`load`;
        the runs at the estimate are not written: ``Result.save`` writes them)."""
        path = Path(path)
        if path.suffix == ".json":
            path.write_text(json.dumps(self._record(), indent=1))
        elif path.suffix == ".nc":
            self.to_dataset().to_netcdf(path)
        else:
            raise ValueError(f"path: a fit is saved as .json or .nc; got {path.name!r}")
        return path

    @classmethod
    def load(cls, path) -> Fit:
        """A fit written by :meth:`save` (its ``result`` None)."""
        import pandas as pd

        path = Path(path)
        if path.suffix == ".nc":
            import xarray as xr

            with xr.open_dataset(path) as ds:
                rec = json.loads(ds.attrs["record"])
                names = list(rec["params"])
                se = ds["stderr"].values
                rec |= {"estimates": dict(zip(names, ds["estimate"].values.tolist(), strict=True)),
                        "stderr": {n: None if math.isnan(v) else float(v) for n, v in zip(names, se, strict=True)},
                        "intervals": {n: [float(ds["interval_lo"][i]), float(ds["interval_hi"][i])]
                                      for i, n in enumerate(names)},
                        "covariance": ds["covariance"].values, "correlation": ds["correlation"].values,
                        "residuals": {v[len("residuals_"):]: ds[v].values for v in ds.data_vars
                                      if v.startswith("residuals_")}}
        elif path.suffix == ".json":
            rec = json.loads(path.read_text())
        else:
            raise ValueError(f"path: a fit is read from .json or .nc; got {path.name!r}")
        scenes = tuple(Scene.from_dict(d) for d in rec.pop("scenes"))
        several = rec.pop("several")
        return cls(**{**rec, "params": tuple(rec["params"]), "covariance": np.asarray(rec["covariance"], float),
                      "correlation": np.asarray(rec["correlation"], float),
                      "singular_values": np.asarray(rec["singular_values"], float),
                      "intervals": {k: tuple(v) for k, v in rec["intervals"].items()},
                      "residuals": pd.DataFrame(rec["residuals"]), "scene": scenes if several else scenes[0]})


def _plain(tree):
    """``tree`` with numpy numbers as Python ones (for JSON)."""
    if isinstance(tree, dict):
        return {str(k): _plain(v) for k, v in tree.items()}
    if isinstance(tree, (list, tuple)):
        return [_plain(v) for v in tree]
    if isinstance(tree, np.generic):
        return tree.item()
    return tree


def fit(scene, data, params=("C", "D"), *, method: str = "cvode", convention: str | None = None, x0=None,
        rtol: float | None = None, atol: float | None = None, cfl: float | None = None, profile: bool = False,
        level: float = 0.95, max_nfev: int | None = None) -> Fit:
    """Fit scene parameters to observations by weighted least squares with exact Jacobians.

    Parameters
    ----------
    scene : Scene or sequence of Scene
        The scene; several when ``data`` has a column ``scene`` (an index into them): the parameters
        are shared by all of them.
    data : pandas.DataFrame or xarray.Dataset
        Columns ``t, z, size, phi, sigma`` (volume fractions), ``t, z, sbar, sigma``, or
        ``segregation_time, sigma`` (one row per scene; the paper's criterion at 0.01).
    params : str or sequence of str
        The parameters to fit (names as in :func:`~polyseg_mol.calibration.sensitivity`).
    method : str
        The sensitivity method: ``"cvode"`` or a TVD scheme.
    convention : {"fraction", "density"}, optional
        What ``phi`` is on continuous bins: a bin's volume fraction ``phi_j w_j`` or the density
        ``phi_j``; also read from ``data.attrs["convention"]``; one of them must say it.
    x0 : sequence of float or dict, optional
        The start (default the first scene's values; a dict may name some parameters only).
    rtol, atol, cfl : float, optional
        The method's accuracy, as for :func:`~polyseg_mol.calibration.sensitivity`.
    profile : bool
        Profile-likelihood intervals for every identifiable parameter (Wald intervals otherwise;
        a parameter at a bound always gets a one-sided profile interval).
    level : float
        The intervals' confidence level.
    max_nfev : int, optional
        The optimiser's limit on evaluations.

    Returns
    -------
    Fit

    Raises
    ------
    ValueError
        For a bad table (see :func:`~polyseg_mol.calibration._data.read`), parameter, start or setting.
    SolverError
        If a run fails.
    """
    from scipy.optimize import least_squares
    from scipy.stats import norm

    started = time.perf_counter()
    several = not isinstance(scene, Scene)
    scenes = tuple(scene) if several else (scene,)
    if not scenes or not all(isinstance(s, Scene) for s in scenes):
        raise ValueError("scene: a polyseg_mol.Scene, or a non-empty sequence of them")
    if method not in ENGINES:
        raise ValueError(f"method: fits use the derivatives of {', '.join(ENGINES)}; got {method!r}")
    settings = settings_of(method, rtol, atol, cfl)
    if isinstance(level, bool) or not isinstance(level, (int, float)) or not 0 < level < 1:
        raise ValueError(f"level: a confidence level strictly between 0 and 1, got {level!r}")
    if max_nfev is not None and (isinstance(max_nfev, bool) or not isinstance(max_nfev, (int, np.integer))
                                 or max_nfev < 1):
        raise ValueError(f"max_nfev: a positive integer (the optimiser's limit on evaluations) or None, "
                         f"got {max_nfev!r}")
    pars = tuple(parse(s, params) for s in scenes)
    names = tuple(p.name for p in pars[0])
    obs = read(data, scenes, convention)
    lower = np.array([p.lower for p in pars[0]])
    upper = np.array([p.upper for p in pars[0]])
    start = _start(x0, pars[0], scenes[0], lower, upper)
    objective = Objective(scenes, pars, obs, method, rtol, atol, cfl)
    res = least_squares(objective.residuals, start, jac=objective.jacobian, bounds=(lower, upper), method="trf",
                        x_scale="jac", max_nfev=max_nfev)
    x = np.array(res.x, dtype=float)
    bound = res.active_mask != 0
    x[bound] = np.where(res.active_mask[bound] < 0, lower[bound], upper[bound])
    fit_time = time.perf_counter() - started
    r, jac, model = objective(x)
    chi2 = float(r @ r)
    rank, singular, null = _identify(jac)
    identifiable = ~null
    free = identifiable & ~bound
    cov = np.full((len(x), len(x)), np.nan)
    if free.any():  # inverted with unit columns, so that the parameters' units do not cost digits
        norms = np.linalg.norm(jac[:, free], axis=0)
        unit = jac[:, free] / norms
        cov[np.ix_(free, free)] = np.linalg.inv(unit.T @ unit) / np.outer(norms, norms)
    se = np.sqrt(np.diag(cov))
    corr = cov / np.outer(se, se)
    z = float(norm.ppf(0.5 + level / 2))
    intervals = {n: (float(lower[k]), float(upper[k])) for k, n in enumerate(names)}
    kinds = dict.fromkeys(names, "bounds")
    for k in np.flatnonzero(free):
        intervals[names[k]] = (max(lower[k], x[k] - z * se[k]), min(upper[k], x[k] + z * se[k]))
        kinds[names[k]] = "wald"
    solves_before, profiled = objective.solves, {}
    profile_started = time.perf_counter()
    refit = refitter(objective, lower, upper)
    for k in np.flatnonzero(identifiable & (bound | profile)):
        one_sided = bool(bound[k])
        delta = rise_quantile(level, one_sided)
        step = math.sqrt(delta) * (se[k] if free[k] else 1.0 / np.linalg.norm(jac[:, k]))
        sides = ((1,) if res.active_mask[k] < 0 else (-1,)) if one_sided else (-1, 1)
        ends, cost = interval(refit, int(k), x, chi2, (lower[k], upper[k]), step, delta, sides)
        intervals[names[k]], kinds[names[k]] = ends, "one-sided profile" if one_sided else "profile"
        profiled[names[k]] = cost
    profile_time = time.perf_counter() - profile_started
    profile_stats = {"refits": sum(c["refits"] for c in profiled.values()),
                     "solves": objective.solves - solves_before, "per_param": profiled}
    fitted = tuple(with_values(s, p, x) for s, p in zip(scenes, pars, strict=True))
    result_started = time.perf_counter()
    results = tuple(_solve_at(s, obs, g, method, settings) for s, g in zip(fitted, obs.groups, strict=True))
    table = obs.table.copy()
    table["model"], table["residual"] = model, r
    stats = {"solves": objective.solves, "gradient_evaluations": objective.jacobians, "nfev": int(res.nfev),
             "njev": int(res.njev or 0), "profile": profile_stats, "fit_time": fit_time,
             "profile_time": profile_time, "result_time": time.perf_counter() - result_started,
             "wall_time": time.perf_counter() - started}
    return Fit(params=names, estimates={n: float(x[k]) for k, n in enumerate(names)},
               stderr={n: float(se[k]) if free[k] else None for k, n in enumerate(names)},
               covariance=cov, correlation=corr, intervals={n: (float(a), float(b)) for n, (a, b) in intervals.items()},
               interval_kind=kinds, at_bound={n: bool(bound[k]) for k, n in enumerate(names)},
               identifiable={n: bool(identifiable[k]) for k, n in enumerate(names)}, rank=rank,
               condition=float(singular[0] / singular[-1]) if singular[-1] > 0 else math.inf,
               singular_values=singular, chi2=chi2, dof=len(r) - len(x), residuals=table,
               scene=fitted if several else fitted[0], result=results if several else results[0], stats=stats,
               success=bool(res.success), message=str(res.message), level=float(level), method=method,
               quantity=obs.quantity)


def _start(x0, params, scene, lower, upper) -> np.ndarray:
    """The start: the scene's values, overridden by ``x0`` (a sequence, or a dict by name); within bounds."""
    values = {p.name: p.value(scene) for p in params}
    names = list(values)
    if isinstance(x0, dict):
        unknown = sorted(set(x0) - set(names))
        if unknown:
            raise ValueError(f"x0: {unknown[0]!r} is not one of the fitted parameters {names}")
        values |= x0
    elif x0 is not None:
        seq = list(np.atleast_1d(x0))
        if len(seq) != len(names):
            raise ValueError(f"x0: one value per parameter {names}; got {len(seq)}")
        values = dict(zip(names, seq, strict=True))
    x = np.empty(len(names))
    for k, n in enumerate(names):
        v = values[n]
        if isinstance(v, bool) or not isinstance(v, (int, float, np.number)) or not math.isfinite(v) \
                or not lower[k] <= v <= upper[k]:
            raise ValueError(f"x0: {n} = {v!r}; must be a finite number within its bounds [{lower[k]}, {upper[k]}]")
        x[k] = float(v)
    return x


def _identify(jac):
    """``(rank, singular values, not identifiable)`` of the weighted Jacobian with unit columns."""
    norms = np.linalg.norm(jac, axis=0)
    scaled = jac / np.where(norms > 0, norms, 1.0)
    _, s, vt = np.linalg.svd(scaled, full_matrices=True)
    s = np.concatenate([s, np.zeros(jac.shape[1] - s.size)])
    rank = int(np.sum(s > RANK_RTOL * s[0])) if s[0] > 0 else 0
    null = np.any(np.abs(vt[rank:]) > NULL_WEIGHT, axis=0) if rank < len(s) else np.zeros(len(s), bool)
    return rank, s, null


def _solve_at(scene, obs, group, method, settings):
    """The run at the estimate: the scene's outputs and the data's times, or to its segregation time."""
    from .._solve import solve

    options = {"cfl": settings["cfl"]} if "cfl" in settings else {"rtol": settings["rtol"], "atol": settings["atol"]}
    if obs.quantity == "segregation_time":
        return solve(scene, method=method, steady_tol=STEADY_TOL, **options)
    return solve(scene, method=method, t_eval=np.union1d(scene.output_times, group.times), **options)
