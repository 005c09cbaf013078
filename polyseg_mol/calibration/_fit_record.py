"""The ``Fit`` record: a fit's estimates, uncertainties and cost, printed, saved and read back."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..problem._scene import Scene


@dataclass(frozen=True, eq=False)
class Fit:
    """The estimate of a :func:`fit`, its uncertainty and how it was reached.

    Attributes
    ----------
    params : tuple of str
    estimates, stderr : dict
        Per parameter its estimate and standard error (None where the parameter is at a bound, its
        profile interval reaches one, or it is not identifiable).
    covariance, correlation : ndarray, shape (P, P)
        ``(J^T J)^-1`` of the weighted Jacobian over the free identifiable parameters (sigma taken as
        known, not rescaled by chi2); NaN rows and columns for the others.
    intervals : dict
        Per parameter ``(lo, hi)`` at ``level``; ``interval_kind`` says how each was found: ``"wald"``
        (estimate +- z stderr, clipped to the bounds), ``"profile"``, ``"one-sided profile"`` (from a
        bound), ``"profile to bound"`` (a parameter near a bound whose profile interval reaches it) or
        ``"bounds"`` (not identifiable).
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
    method: str = "tvd-ssprk3"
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
