"""The result of a run, the same for every integrator."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, fields

import numpy as np

from ._records import ErrorEstimate, MethodChoice, plain, same, stored
from .io._datasets import DatasetParts
from .io._netcdf import CONVENTIONS, package_version
from .model._diagnostics import steady_criterion
from .model._model import Model
from .problem._display import html_summary, result_rows, result_title, text_summary
from .problem._scene import Scene


@dataclass(frozen=True, eq=False)
class Result:
    """Solution of one run, time as the leading axis.

    Attributes
    ----------
    scene : Scene
        The scene that was solved.
    model : Model
        The model of the scene (``Model.from_scene(scene)``), which the
        diagnostics evaluate.
    method : str
        Integrator name.
    t : ndarray, shape (nt,)
        Output times.
    phi : ndarray, shape (nt, nz, ns)
        Grainsize distribution (density in s; volume fraction = ``phi * weights``).
    stats : dict
        ``steps, rejected_steps, rhs_evals, jac_evals, linear_solves, restarts,
        wall_time, compile_time, cache_hits, cache_misses, min_phi`` (see
        ``docs/integrators.md``).
    t_steady : float or None
        Time at which the paper's steady criterion was met, when the run was
        asked to stop there.
    backend : str
        ``"numpy"``, ``"numba"`` or ``"jax"``: what evaluated the RHS.
    compile_times : dict
        ``compile_time`` by program, e.g. ``{"import jax": 2.1, "rhs": 0.3}``.
    closest_steady : tuple of float or None
        ``(criterion, t)``: the smallest steady criterion seen at a step's end
        and when, for a run asked to stop at a steady state that never met it.
    options : dict
        The keywords of :func:`~polyseg_mol.solve` that made the run beyond the
        scene, method and output times (``rtol``, ``atol``, ``steady_tol`` and
        method options such as ``cfl``): ``solve(r.scene, r.method, t_eval,
        **r.options)`` with the run's ``t_eval`` runs it again.
    error_estimate : ErrorEstimate or None
        The run's estimated time and space errors, where asked for
        (``solve(..., estimate_error=True)``, ``error=``, or
        :func:`~polyseg_mol.estimate_error`).
    choice : MethodChoice or None
        How ``method="auto"`` or ``error=`` chose the run, with every attempt.

    Notes
    -----
    Two results are equal (``==``) when their scenes, methods, backends,
    options, output times, ``phi`` (exactly), statistics, compile times and
    steady times are; the model is not compared, since the scene defines it.
    Two runs of one scene differ at least in their wall times: equality says
    that a result is the same record (read back, unpickled), not that two
    runs agree, which ``np.array_equal(a.phi, b.phi)`` says.
    :meth:`save` writes a result to a file that :func:`load` reads back equal,
    and a result pickles as what defines it, its model rebuilt from the scene
    on unpickling (a model holds compiled programs, which do not pickle).
    """

    scene: object
    model: object
    method: str
    t: np.ndarray
    phi: np.ndarray
    stats: dict
    t_steady: float | None = None
    backend: str = "numpy"
    compile_times: dict | None = None
    closest_steady: tuple[float, float] | None = None
    options: dict = field(default_factory=dict)
    error_estimate: ErrorEstimate | None = None
    choice: MethodChoice | None = None

    def __eq__(self, other):
        if not isinstance(other, Result):
            return NotImplemented
        if self is other:
            return True
        return (self.scene == other.scene and self.method == other.method and self.backend == other.backend
                and same(self.options, other.options) and same(self.stats, other.stats)
                and same(self.compile_times or {}, other.compile_times or {})
                and same(self.t_steady, other.t_steady) and same(self.closest_steady, other.closest_steady)
                and same(_record(self.error_estimate), _record(other.error_estimate))
                and same(_record(self.choice), _record(other.choice))
                and np.array_equal(self.t, other.t) and np.array_equal(self.phi, other.phi, equal_nan=True))

    __hash__ = None  # equal results hold equal arrays, which have no hash

    def __reduce__(self):
        state = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "model"}
        return _restore, (state,)

    def _summary(self) -> list[tuple[str, str]]:
        """The rows of :meth:`__repr__` and :meth:`_repr_html_`: grid, times, invariants, statistics, options."""
        return result_rows(self)

    def __repr__(self) -> str:
        """A few lines: scene, method, grid, output times, invariants, statistics, options (under 1,000 characters)."""
        return text_summary(result_title(self), self._summary())

    def _repr_html_(self) -> str:
        """The summary of :meth:`__repr__` as a small HTML table, for notebooks."""
        return html_summary(result_title(self), self._summary())

    @property
    def z(self) -> np.ndarray:
        """Cell centres, shape (nz,)."""
        return self.model.grid.centres

    @property
    def s(self) -> np.ndarray:
        """Grainsize of each class, shape (ns,)."""
        return self.model.sizes.s

    @property
    def weights(self) -> np.ndarray:
        """Quadrature weight of each class (``ds`` for bins, 1 for discrete sizes)."""
        return self.model.sizes.w

    @property
    def sbar(self) -> np.ndarray:
        """Mean grainsize per cell, shape (nt, nz)."""
        return self.model.mean_size(self.phi)

    @property
    def shear_rate(self) -> np.ndarray:
        """Shear rate (eq. 2.20) at cell centres, shape (nt, nz)."""
        return self.model.shear_rate(self.phi)

    @property
    def velocity(self) -> np.ndarray:
        """Downslope velocity at cell centres, shape (nt, nz)."""
        return self.model.velocity(self.phi)

    @property
    def mass(self) -> np.ndarray:
        """Volume of each size class over the depth, shape (nt, ns)."""
        return self.model.mass(self.phi)

    @property
    def mass_error(self) -> np.ndarray:
        """Largest relative change of a class's volume since t = 0, shape (nt,).

        For a manufactured scene, the change beyond what its sources and wall
        fluxes put in (``Forcing.volume_change`` in :mod:`polyseg_mol.model._forcing`).
        """
        m = self.mass
        expected = m[0]
        if self.model.forcing is not None:
            expected = m[0] + self.model.forcing.volume_change(self.t) * self.weights
        scale = np.where(m[0] > 0, m[0], m[0].sum())
        return np.max(np.abs(m - expected) / scale, axis=-1)

    @property
    def partition_error(self) -> np.ndarray:
        """``max_z |sum_j phi_j w_j - 1|`` per output time, shape (nt,)."""
        return np.max(np.abs(self.model.partition(self.phi) - 1.0), axis=-1)

    @property
    def invariants(self) -> dict:
        """The run's worst invariant errors, as floats.

        ``mass_error`` and ``partition_error`` (the largest over the outputs),
        ``min_phi`` (the smallest phi at any step's end or output) and
        ``min_phi_relative`` (that over the largest phi at t = 0: below zero
        where the method lost positivity).  docs/integrators.md gives the
        bound each method family keeps.
        """
        min_phi = self.stats.get("min_phi")
        min_phi = float(np.min(self.phi)) if min_phi is None else float(min_phi)
        return {"mass_error": float(np.max(self.mass_error)),
                "partition_error": float(np.max(self.partition_error)),
                "min_phi": min_phi, "min_phi_relative": min_phi / float(np.max(self.phi[0]))}

    @property
    def steady_criterion(self) -> np.ndarray:
        """``int int |dphi/dt| dz ds`` at each output time, from the RHS, shape (nt,)."""
        rates = np.stack([self.model.tendency(p, np, t=t) for p, t in zip(self.phi, self.t, strict=True)])
        return steady_criterion(self.model, rates)

    def to_dataset(self):
        """The result as an ``xarray.Dataset`` with coordinates t, z, s (what :meth:`save` writes).

        It follows the CF conventions (1.10; global ``Conventions``): every
        variable has a short ``long_name``, ``units`` (``"1"``: the model is
        nondimensional) and a ``comment`` with its definition and scale; ``z``
        has ``axis = "Z"`` and ``positive = "up"``.  Variables ``phi``,
        ``sbar``, ``shear_rate``, ``velocity``, ``mass``, ``partition_error``,
        ``mass_error`` and ``steady_criterion`` (the paper's criterion at each
        output); coordinate ``weight`` on ``s``; attributes ``method``,
        ``backend``, ``scene_name``, the scene as TOML (``scene_toml``),
        ``options`` and ``compile_times`` as JSON, the statistics as
        ``stats_*`` (NaN for one the method does not count, which
        :meth:`from_dataset` reads back as None), :attr:`invariants` as
        ``invariant_*``, ``t_steady`` and ``closest_steady`` where the run has
        them, and ``polyseg_mol_version``.  A saved file also has ``history``
        and ``date_created`` (when it was written).  :meth:`from_dataset`
        reads it back.
        """
        return self._dataset_parts().to_xarray()

    def to_xarray(self):
        """The same as :meth:`to_dataset`."""
        return self.to_dataset()

    def _dataset_parts(self):
        """:meth:`to_dataset` as :class:`~polyseg_mol.io.DatasetParts`, built without xarray."""
        dims = {"phi": ("t", "z", "s"), "sbar": ("t", "z"), "shear_rate": ("t", "z"),
                "velocity": ("t", "z"), "mass": ("t", "s"), "partition_error": ("t",),
                "mass_error": ("t",), "steady_criterion": ("t",)}
        meta = {  # long_name, comment
            "phi": ("grainsize distribution", "a density in s: volume fraction = phi * weight"),
            "sbar": ("mean grainsize", "sum_j phi_j w_j s_j, in units of the largest grain"),
            "shear_rate": ("shear rate", f"{self.model.shear.name} profile, in units of sqrt(g/H)"),
            "velocity": ("downslope velocity", "int_0^z shear_rate dz, in units of sqrt(gH)"),
            "mass": ("volume of size class", "volume of each size class over the depth, in units of H"),
            "partition_error": ("partition of unity error", "max over z of |sum_j phi_j w_j - 1|"),
            "mass_error": ("relative volume change", "largest relative change of a size class's volume since t = 0"),
            "steady_criterion": ("steady criterion", "int int |dphi/dt| dz ds, from the right-hand side"),
        }
        data = {}
        for name, d in dims.items():
            long_name, comment = meta[name]
            data[name] = (d, getattr(self, name), {"long_name": long_name, "units": "1", "comment": comment})
        coords = {
            "t": ("t", self.t, {"long_name": "time", "units": "1", "comment": "in units of sqrt(H/g)"}),
            "z": ("z", self.z, {"long_name": "height above the base", "units": "1", "axis": "Z",
                                "positive": "up", "comment": "cell centres, in units of the flow depth H"}),
            "s": ("s", self.s, {"long_name": "grainsize", "units": "1", "comment": "in units of the largest grain"}),
            "weight": ("s", self.weights, {"long_name": "quadrature weight", "units": "1",
                                           "comment": "ds of each size class for bins, 1 for discrete sizes"}),
        }
        attrs = {"Conventions": CONVENTIONS, "polyseg_mol_version": package_version(),
                 "title": f"{self.scene.name} solved by {self.method}", "method": self.method,
                 "backend": self.backend, "shear": self.model.shear.name,
                 "scene_name": self.scene.name, "scene_toml": self.scene.to_toml(), "source": "polyseg_mol"}
        attrs["options"] = json.dumps(self.options, default=plain)
        attrs["compile_times"] = json.dumps(self.compile_times or {}, default=plain)
        if self.t_steady is not None:
            attrs["t_steady"] = self.t_steady
        if self.closest_steady is not None:
            attrs["closest_steady"] = [float(v) for v in self.closest_steady]
        for name in ("error_estimate", "choice"):
            if getattr(self, name) is not None:
                attrs[name] = json.dumps(getattr(self, name).to_dict(), default=plain)
        attrs.update({f"stats_{k}": (math.nan if v is None else v) for k, v in self.stats.items()})
        attrs.update({f"invariant_{k}": v for k, v in self.invariants.items()})
        return DatasetParts(data, coords, attrs)

    def save(self, path):
        """Write the result to ``path`` in the format its suffix names, atomically.

        ``.nc``: netCDF-4, the file ``to_dataset().to_netcdf(path)`` writes,
        written without importing xarray (:mod:`polyseg_mol.io`).  The file
        appears only once it is complete; a failure leaves nothing behind.
        :func:`~polyseg_mol.load` reads it back into an equal result.

        Parameters
        ----------
        path : str or os.PathLike

        Returns
        -------
        pathlib.Path

        Raises
        ------
        ValueError
            If the suffix names no format that holds a dataset (the message
            lists those that do).
        FileNotFoundError
            If the directory does not exist.
        IsADirectoryError
            If ``path`` is a directory (checked before anything is written).
        """
        from .io._formats import save

        return save(path, self._dataset_parts())

    def to_netcdf(self, path):
        """The same as :meth:`save`, for a ``.nc`` path."""
        return self.save(path)

    @classmethod
    def open(cls, path) -> Result:
        """The result saved in ``path`` by :meth:`save` (the same as :func:`~polyseg_mol.load`)."""
        from .io._formats import read

        data = read(path)
        try:
            return cls.from_dataset(data)
        except ValueError as exc:
            raise ValueError(f"{str(path)!r}: {exc}") from None

    @classmethod
    def from_dataset(cls, ds) -> Result:
        """The result that :meth:`to_dataset` gave ``ds``; its model is rebuilt from the scene.

        The scene, method, ``t``, ``phi``, statistics (NaN, or ``"n/a"`` in
        older files, as None), options, steady times and compile times are
        the stored ones; the derived variables and ``invariant_*`` are not
        read, since the result computes them from ``phi`` again, to the same
        values.

        Parameters
        ----------
        ds : xarray.Dataset or polyseg_mol.io.DatasetParts

        Raises
        ------
        ValueError
            If ``ds`` is not a run's dataset, or its arrays do not fit its scene.
        """
        import tomllib

        parts = ds if isinstance(ds, DatasetParts) else DatasetParts.from_xarray(ds)
        attrs = parts.attrs
        missing = [k for k in ("scene_toml", "method") if k not in attrs] + [v for v in ("phi", "t") if v not in parts]
        if missing:
            raise ValueError(f"not a run saved by Result.save: it has no {missing[0]!r}")
        scene = Scene.from_dict(tomllib.loads(str(attrs["scene_toml"])))
        model = Model.from_scene(scene)
        t = np.asarray(parts["t"], dtype=float)
        phi = np.asarray(parts["phi"], dtype=float)
        if parts.dims("phi") != ("t", "z", "s") or phi.shape != (t.size, model.nz, model.ns):
            raise ValueError(f"phi: expected dimensions (t, z, s) of shape ({t.size}, {model.nz}, {model.ns}) "
                             f"for its scene, got {parts.dims('phi')} of shape {phi.shape}")
        stats = {k[len("stats_"):]: stored(v) for k, v in attrs.items() if k.startswith("stats_")}
        closest = attrs.get("closest_steady")
        return cls(scene=scene, model=model, method=str(attrs["method"]), t=t, phi=phi, stats=stats,
                   t_steady=None if "t_steady" not in attrs else float(attrs["t_steady"]),
                   backend=str(attrs.get("backend", "numpy")),
                   compile_times=json.loads(str(attrs.get("compile_times", "{}"))),
                   closest_steady=None if closest is None else tuple(float(v) for v in np.ravel(closest)),
                   options=json.loads(str(attrs.get("options", "{}"))),
                   error_estimate=_from_json(ErrorEstimate, attrs.get("error_estimate")),
                   choice=_from_json(MethodChoice, attrs.get("choice")))


def load(path) -> Result:
    """Read a run saved by :meth:`Result.save` back into a :class:`Result` equal to the saved one.

    The format is the one the suffix names (:data:`polyseg_mol.io.FORMATS`).
    The scene comes from the TOML stored in the file and the model is
    rebuilt from it; ``phi``, the output times, statistics, options, steady
    times and compile times are the stored ones, exactly.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    Result

    Raises
    ------
    ValueError
        For an unknown suffix, a file that cannot be read, or one that holds
        no run.
    """
    return Result.open(path)


def _restore(state: dict) -> Result:
    """Unpickle a :class:`Result`: its model rebuilt from its scene."""
    return Result(model=Model.from_scene(state["scene"]), **state)


def _record(record):
    return None if record is None else record.to_dict()


def _from_json(cls, text):
    return None if text is None else cls.from_dict(json.loads(str(text)))
