"""The result of a run, the same for every integrator."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .model._diagnostics import steady_criterion


@dataclass(frozen=True, eq=False)
class Result:
    """Solution of one run, time as the leading axis.

    Attributes
    ----------
    scene : Scene
        The scene that was solved.
    method : str
        Integrator name.
    t : ndarray, shape (nt,)
        Output times.
    phi : ndarray, shape (nt, nz, ns)
        Grainsize distribution (density in s; volume fraction = ``phi * weights``).
    stats : dict
        ``steps, rejected_steps, rhs_evals, jac_evals, linear_solves,
        wall_time, compile_time, cache_hits, cache_misses`` (see
        ``docs/integrators.md``).
    t_steady : float or None
        Time at which the paper's steady criterion was met, when the run was
        asked to stop there.
    backend : str
        ``"numpy"`` or ``"jax"``: the array library that evaluated the RHS.
    compile_times : dict
        ``compile_time`` by program, e.g. ``{"import jax": 2.1, "rhs": 0.3}``.
    closest_steady : tuple of float or None
        ``(criterion, t)``: the smallest steady criterion seen at a step's end
        and when, for a run asked to stop at a steady state that never met it.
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

    def to_xarray(self):
        """The result as an ``xarray.Dataset`` with coordinates t, z, s."""
        import xarray as xr

        data, coords, attrs = self._dataset_parts()
        return xr.Dataset(data, coords=coords, attrs=attrs)

    def _dataset_parts(self):
        """``(data, coords, attrs)`` of :meth:`to_xarray`, variables as ``(dims, values, attrs)``."""
        dims = {"phi": ("t", "z", "s"), "sbar": ("t", "z"), "shear_rate": ("t", "z"),
                "velocity": ("t", "z"), "mass": ("t", "s"), "partition_error": ("t",),
                "mass_error": ("t",)}
        meta = {
            "phi": ("1", "grainsize distribution, density in s (volume fraction = phi * weight)"),
            "sbar": ("1", "mean grainsize sum_j phi_j w_j s_j, in units of the largest grain"),
            "shear_rate": ("1", f"shear rate ({self.model.shear} profile), in units of sqrt(g/H)"),
            "velocity": ("1", "downslope velocity int_0^z shear_rate dz, in units of sqrt(gH)"),
            "mass": ("1", "volume of each size class over the depth"),
            "partition_error": ("1", "max over z of |sum_j phi_j w_j - 1|"),
            "mass_error": ("1", "largest relative change of a size class's volume since t = 0"),
        }
        data = {}
        for name, d in dims.items():
            units, long_name = meta[name]
            data[name] = (d, getattr(self, name), {"units": units, "long_name": long_name})
        coords = {
            "t": ("t", self.t, {"units": "1", "long_name": "time in units of sqrt(H/g)"}),
            "z": ("z", self.z, {"units": "1", "long_name": "height of cell centre above the base, in units of H"}),
            "s": ("s", self.s, {"units": "1", "long_name": "grainsize in units of the largest grain"}),
            "weight": ("s", self.weights, {"units": "1", "long_name": "quadrature weight of each size class"}),
        }
        attrs = {"method": self.method, "backend": self.backend, "shear": self.model.shear,
                 "scene_name": self.scene.name, "scene_toml": self.scene.to_toml(), "source": "polyseg_mol"}
        if self.t_steady is not None:
            attrs["t_steady"] = self.t_steady
        attrs.update({f"stats_{k}": ("n/a" if v is None else v) for k, v in self.stats.items()})
        return data, coords, attrs

    def to_netcdf(self, path):
        """Write :meth:`to_xarray` to a netCDF-4 file, atomically.

        The file is the one ``to_xarray().to_netcdf(path)`` writes, without
        importing xarray (see :mod:`polyseg_mol.io._netcdf`).  It appears only
        once it is complete; a failure leaves nothing behind.  Returns the
        path as a :class:`pathlib.Path`.
        """
        from pathlib import Path

        from .io import _netcdf
        from .io._files import written

        path = Path(path)
        if not path.parent.is_dir():
            raise FileNotFoundError(f"{str(path)!r}: its directory {str(path.parent)!r} does not exist")
        parts = self._dataset_parts()
        with written(path) as tmp:
            _netcdf.write(tmp, *parts)
        return path
