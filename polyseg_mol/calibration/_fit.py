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
one-sided quantile (:mod:`._profile`).  A parameter near a bound, whose Wald
interval the bound would cut, gets its profile interval instead; where that
reaches the bound (kind ``"profile to bound"``: the data do not exclude it)
it has no standard error either, rather than a symmetric error bar.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..problem._scene import Scene
from ._data import read
from ._fit_record import Fit
from ._objective import STEADY_TOL, Objective, refitter
from ._parameters import parse, with_values
from ._profile import interval, rise_quantile
from ._sensitivity import ENGINES, settings_of

RANK_RTOL = 1e-8  #: a column-scaled singular value below this times the largest is a null direction
NULL_WEIGHT = 1e-3  #: a parameter with a larger component in a null direction is not identifiable


def fit(scene, data, params=("C", "D"), *, method: str = "tvd-ssprk3", convention: str | None = None, x0=None,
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
        The sensitivity method: a TVD scheme (default ``"tvd-ssprk3"`` at its default cfl: the exact
        derivatives of that scheme's run) or ``"cvode"`` (the forward sensitivity equations: the
        continuous-in-time derivatives, at many more steps on limited scenes).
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
    # a Wald interval that a bound cuts is not symmetric: such a parameter gets its profile interval
    near = free & ((x - z * se <= lower) | (x + z * se >= upper))
    solves_before, profiled = objective.solves, {}
    profile_started = time.perf_counter()
    refit = refitter(objective, lower, upper)
    for k in np.flatnonzero(identifiable & (bound | near | profile)):
        one_sided = bool(bound[k])
        delta = rise_quantile(level, one_sided)
        step = math.sqrt(delta) * (se[k] if free[k] else 1.0 / np.linalg.norm(jac[:, k]))
        sides = ((1,) if res.active_mask[k] < 0 else (-1,)) if one_sided else (-1, 1)
        ends, cost = interval(refit, int(k), x, chi2, (lower[k], upper[k]), step, delta, sides)
        kind = "one-sided profile" if one_sided else "profile"
        if not one_sided and (ends[0] <= lower[k] or ends[1] >= upper[k]):
            kind, free[k] = "profile to bound", False  # no symmetric error bar where the data allow the bound
        intervals[names[k]], kinds[names[k]] = ends, kind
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
