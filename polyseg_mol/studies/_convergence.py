"""Convergence studies: errors and observed orders under refinement of ``nz``, ``ns``, ``cfl`` or ``rtol``.

Levels run as one :func:`~polyseg_mol.sweep`.  With a reference (an exact
solution of :mod:`polyseg_mol.exact`, a fine :class:`~polyseg_mol.Result`
or a number), level ``k``'s error is ``||q_k - q_ref||``; without one it is
the difference with the next finer level, ``||q_k - q_{k+1}||``
(self-convergence).  Fields are compared on the coarser grid after the
conservative transfer of :mod:`._transfer`.  Between levels refined by
``r = h_k / h_{k+1}``:

- observed order ``p = log(e_k / e_{k+1}) / log r``;
- for a scalar quantity without reference, Richardson's extrapolation from
  three levels, ``q_ext = q_{k+2} + (q_{k+2} - q_{k+1}) / (r^p - 1)``;
- without reference, Roache's grid convergence index of the finer level of
  a pair, ``GCI = Fs |e_rel| / (r^p - 1)``, ``Fs = 1.25`` (three or more
  levels), ``e_rel`` the difference relative to the finer value (its norm);
- ``asymptotic``: whether this order is within 15 % of the next one (the
  last order is compared with the one before).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from ..exact._error import check_norm, largest_norm
from ..exact._steadiness import check_steady
from ..integrators import get_integrator
from ._protocol import Study
from ._sweep import STAT_NAMES, sweep
from ._transfer import coarsen

REFINE = {"nz": "grid.nz", "ns": "sizes.ns", "cfl": "cfl", "rtol": "rtol"}
#: the refined settings that refine by decreasing (the others by increasing)
DECREASING = ("cfl", "rtol")
FIELDS = ("phi", "sbar")
ASYMPTOTIC = 0.15
_COUNTS = ("steps", "rejected_steps", "rhs_evals", "jac_evals", "linear_solves")
#: a SolverError's message: the time reached, the reason (with its cause) and the suggestion
_SOLVER_MESSAGE = re.compile(r"method '[^']*' failed at t = (?P<t>[-+0-9.eE]+|nan|inf): (?P<reason>.*?)"
                             r"\. \[[^\]]*\]\. Suggestion: (?P<suggestion>.*)", re.DOTALL)


@dataclass(repr=False)
class Convergence(Study):
    """A convergence study's table (a ``pandas.DataFrame``, one row per level) and its setting.

    Follows the :class:`~polyseg_mol.studies.Study` protocol.  ``method`` is
    the integrator of every level (None where unknown).
    """

    table: object
    refined: str
    quantity: str
    norm: str
    reference: str
    method: str | None = None

    @property
    def attrs(self) -> dict:
        """``method`` (where known), ``refined``, ``quantity``, ``norm`` and ``reference``."""
        method = {} if self.method is None else {"method": self.method}
        return {**method, "refined": self.refined, "quantity": self.quantity, "norm": self.norm,
                "reference": self.reference}

    def plot(self, ax=None, expected=(1, 2, 3)):
        """Log-log error against ``h``, with reference slopes ``expected``; returns the Figure."""
        from ..io.plotting import draw_convergence

        return draw_convergence(self.table, refined=self.refined, quantity=self.quantity, norm=self.norm,
                                reference=self.reference, expected=expected, ax=ax)


def _values(scene, ds, key, levels, quantity, times):
    """Each level's ``phi`` (times, nz, ns) at the compared outputs (default its last), or its scalar."""
    out = []
    for k, level in enumerate(levels):
        if quantity in FIELDS:
            nz = int(level) if key == "nz" else scene.nz
            ns = int(level) if key == "ns" else scene.n_sizes
            t = ds["t"].values[k]
            t = t[~np.isnan(t)]
            rows = [t.size - 1] if times is None else [int(np.argmin(np.abs(t - ti))) for ti in times]
            out.append(ds["phi"].values[k][rows][:, :nz, :ns])
        else:
            out.append(float(np.asarray(ds["q"].values[k]).reshape(-1)[0]))
    return out


def convergence(scene, refine, *, method="tvd", quantity="phi", norm="l1", reference=None, times=None,
                workers=0, scheduler=None, progress=False, **solve_options) -> Convergence:
    """Errors and observed orders of ``quantity`` as ``refine`` refines.

    Parameters
    ----------
    scene : Scene
    refine : dict
        One of ``{"nz": [...]}``, ``{"ns": [...]}`` (integer factors), ``{"cfl": [...]}``,
        ``{"rtol": [...]}`` (``atol = rtol / 100``), coarse to fine: ``nz`` and
        ``ns`` increasing, ``cfl`` and ``rtol`` decreasing (other orders are
        refused), the setting one that ``method`` takes.
    method : str
    quantity : {"phi", "sbar", "segregation_time"} or callable
        A callable of a Result gives a scalar.
    norm : {"l1", "l2", "max"}
        For fields: over z and s (weights ``ds``), the largest over ``times``.
    reference : exact reference, Result, float or None
        None: self-convergence with Richardson extrapolation.  Against an
        exact steady state every level must be steady at the compared
        outputs (see :func:`polyseg_mol.exact.error`).
    times : sequence of float, optional
        Output times compared (default each level's last output: its steady
        state when ``steady_tol`` is given).
    workers, scheduler, progress
        As for :func:`~polyseg_mol.sweep` (default in this process, no bar).
    **solve_options
        Passed to every solve.

    Raises
    ------
    ValueError
        Bad input, before any work; or, against an exact steady state, a
        level that is not steady (its steady criterion, where and the threshold).
    polyseg_mol.SolverError
        A level failed: the error names the level and carries the solver's
        message (its ``reason``), the time it reached and its statistics.
    """
    import pandas as pd

    if not isinstance(refine, dict) or len(refine) != 1 or next(iter(refine)) not in REFINE:
        raise ValueError(f"refine: one of {', '.join(f'{{{k!r}: [...]}}' for k in REFINE)}, got {refine!r}")
    check_norm(norm)
    key, levels = next(iter(refine.items()))
    levels = list(levels)
    if len(levels) < 2:
        raise ValueError(f"refine: give at least two levels of {key}, got {levels}")
    _check_levels(key, levels, method)
    if not (callable(quantity) or quantity in (*FIELDS, "segregation_time")):
        raise ValueError(f"quantity: phi, sbar, segregation_time or a function of a Result, got {quantity!r}")
    if key == "rtol":
        vary = {"rtol": levels, "atol": [r / 100 for r in levels]}
    else:
        vary = {REFINE[key]: levels}
    outputs = {"phi": "phi", "t": "t"} if quantity in FIELDS else {"q": quantity}
    ds = sweep(scene, vary, method=method, outputs=outputs, zip=True, workers=workers, scheduler=scheduler,
               progress=progress, **solve_options)
    _check_levels_ran(ds, key, levels, method)
    if quantity in FIELDS and getattr(reference, "steady", False):
        _check_levels_steady(scene, ds, key, levels, times, solve_options.get("steady_tol"))
    values = _values(scene, ds, key, levels, quantity, None if times is None else list(times))
    times = [float(np.nanmax(ds["t"].values[-1]))] if times is None and quantity in FIELDS else times
    h = [1.0 / lv if key in ("nz", "ns") else float(lv) for lv in levels]
    if key == "ns":
        h = [(scene.s_max - scene.s_min) / lv for lv in levels]
    errors, scale = _errors(scene, key, levels, values, quantity, norm, reference, times)
    rows = _table(h, values if quantity not in FIELDS else None, errors, scale, reference is None)
    table = pd.DataFrame({key: levels, "h": h, **rows})
    name = quantity if isinstance(quantity, str) else getattr(quantity, "__name__", "quantity")
    ref = _reference_name(reference)
    return Convergence(table=table, refined=key, quantity=name, norm=norm, reference=ref, method=method)


def _reference_name(reference) -> str:
    """What the errors are measured against, in words."""
    if reference is None:
        return "self-convergence"
    if hasattr(reference, "name"):  # an exact reference
        return str(reference.name)
    if hasattr(reference, "phi"):  # a Result
        return f"a {reference.method} run"
    return f"{float(reference):g}"


def _check_levels(key, levels, method):
    """Refuse, before any work, levels that are not numbers going from coarse to fine, or a setting the
    method does not take."""
    if not all(isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)
               and math.isfinite(v) for v in levels):
        raise ValueError(f"refine.{key}: levels must be finite numbers, got {levels}")
    if len(set(levels)) < len(levels):
        raise ValueError(f"refine.{key}: levels must differ, got {levels}")
    decreasing = key in DECREASING
    steps = np.diff(np.asarray(levels, dtype=float))
    if not np.all(steps < 0 if decreasing else steps > 0):
        raise ValueError(f"refine.{key}: levels must go from coarse to fine ({key} "
                         f"{'decreasing' if decreasing else 'increasing'}), e.g. {sorted(levels, reverse=decreasing)}; "
                         f"got {levels}")
    if key in ("nz", "ns"):
        return
    cls = get_integrator(method)
    declared = {o.name: o for o in cls.options}
    if key not in declared:
        kind = "explicit: refine cfl" if key == "rtol" else "adaptive: refine rtol"
        raise ValueError(f"refine.{key}: method {method!r} takes no {key} (it is {kind}); "
                         f"its options: {', '.join(declared) or 'none'}")
    try:
        for v in levels:
            declared[key].validate(v, method)
            if key == "rtol" and "atol" in declared:
                declared["atol"].validate(v / 100, method)
    except ValueError as exc:
        raise ValueError(f"refine.{key}: {exc}") from None


def _check_levels_ran(ds, key, levels, method):
    """Raise a SolverError naming the first level that did not run, with the solver's own message."""
    from ..errors import SolverError

    for k, level in enumerate(levels):
        status = str(ds.status.values[k])
        if status == "ok":
            continue
        message = str(ds.message.values[k])
        parsed = _SOLVER_MESSAGE.fullmatch(message)
        reached, reason, suggestion = (float(parsed["t"]), parsed["reason"], parsed["suggestion"]) if parsed else (
            math.nan, f"{status}: {message}", f"run refine.{key} = {level} alone with solve() to see the failure")
        stats = {}
        for name in STAT_NAMES:
            value = float(ds[name].values[k]) if name in ds else math.nan
            if math.isfinite(value):
                stats[name] = int(value) if name in _COUNTS else value
        raise SolverError(method, reached, stats, f"convergence level refine.{key} = {level}: {reason}", suggestion)


def _check_levels_steady(scene, ds, key, levels, times, steady_tol):
    """Refuse to compare a level that is not at a steady state with the exact steady state."""
    from ..model._model import Model

    for k, level in enumerate(levels):
        sc = scene.override({REFINE[key]: level}) if key in ("nz", "ns") else scene
        model = Model.from_scene(sc)
        t = ds["t"].values[k]
        t = t[~np.isnan(t)]
        rows = [t.size - 1] if times is None else [int(np.argmin(np.abs(t - ti))) for ti in times]
        phi = ds["phi"].values[k][rows][:, :model.nz, :model.ns]
        check_steady(model, phi, t[rows], steady_tol=steady_tol, what=f"refine.{key} = {level}")


def _field_norm(e, weights, dz, norm):
    if e.ndim == 2:  # sbar: (times, nz) -> one class of weight 1
        e = e[..., None]
        weights = np.ones(1)
    return largest_norm(e, weights, dz, norm)


def _as_quantity(phi, quantity, s, w):
    return phi @ (w * s) if quantity == "sbar" else phi


def _errors(scene, key, levels, values, quantity, norm, reference, times):
    """Per level: the error and the size of the finer value it is relative to (for the GCI)."""
    n = len(levels)
    errors, scale = [math.nan] * n, [math.nan] * n
    if quantity not in FIELDS:
        for k in range(n):
            if reference is not None:
                errors[k], scale[k] = abs(values[k] - float(reference)), abs(float(reference))
            elif k + 1 < n:
                errors[k], scale[k] = abs(values[k] - values[k + 1]), abs(values[k + 1])
        return errors, scale
    from ..model._mixture import size_classes

    for k, level in enumerate(levels):
        sc = scene.override({REFINE[key]: level}) if key in ("nz", "ns") else scene
        sizes = size_classes(sc)
        s, w = np.asarray(sizes.s), np.asarray(sizes.w)
        nz, ns = values[k].shape[1:]
        mine = _as_quantity(values[k], quantity, s, w)
        if reference is None:
            if k + 1 == n:
                continue
            fine_sizes = size_classes(scene.override({REFINE[key]: levels[k + 1]}) if key in ("nz", "ns") else scene)
            other = _as_quantity(coarsen(values[k + 1], nz, ns, fine_sizes.w), quantity, s, w)
        elif hasattr(reference, "cell_averages"):
            other = _as_quantity(np.stack([reference.cell_averages(nz, t) for t in times]), quantity, s, w)
        else:
            at = [int(np.argmin(np.abs(reference.t - t))) for t in times]
            other = _as_quantity(coarsen(reference.phi[at], nz, ns, reference.weights), quantity, s, w)
        errors[k] = _field_norm(mine - other, w, 1.0 / nz, norm)
        scale[k] = _field_norm(other, w, 1.0 / nz, norm)
    return errors, scale


def _table(h, scalars, errors, scale, self_convergence):
    n = len(h)
    order, extrapolated, gci = [math.nan] * n, [math.nan] * n, [math.nan] * n
    fs = 1.25  # Roache's safety factor for three or more levels (orders need three here)
    pairs = range(n - 2) if self_convergence else range(n - 1)
    for k in pairs:
        r = h[k] / h[k + 1]
        if errors[k] > 0 and errors[k + 1] > 0:
            p = math.log(errors[k] / errors[k + 1]) / math.log(r)
            order[k + 1] = p
            if self_convergence and p > 0:  # for the finer level of the pair (k + 1, k + 2)
                if scale[k + 1] > 0:
                    gci[k + 2] = fs * errors[k + 1] / scale[k + 1] / (r**p - 1.0)
                if scalars is not None:
                    extrapolated[k + 2] = scalars[k + 2] + (scalars[k + 2] - scalars[k + 1]) / (r**p - 1.0)
    known = [k for k in range(n) if not math.isnan(order[k])]
    asymptotic = [None] * n
    for i, k in enumerate(known):
        other = order[known[i + 1]] if i + 1 < len(known) else (order[known[i - 1]] if i else math.nan)
        if not math.isnan(other):
            asymptotic[k] = abs(order[k] - other) <= ASYMPTOTIC * max(abs(other), 0.1)
    rows = {"error": errors, "order": order, "gci": gci, "asymptotic": asymptotic}
    if scalars is not None:
        rows = {"value": scalars, **rows, "extrapolated": extrapolated}
    return rows
