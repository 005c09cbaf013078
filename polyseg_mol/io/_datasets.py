"""A dataset without xarray: variables on named dimensions, coordinates and global attributes.

Importing xarray (with pandas) costs more than a small run, so a run is
written and read back through this plain container, which the netCDF
writer and reader of :mod:`._netcdf` take and give directly;
:meth:`DatasetParts.to_xarray` and :meth:`DatasetParts.from_xarray` convert
when xarray is wanted.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def _normal(variables) -> dict:
    """``{name: (dims, values, attrs)}`` with ``dims`` a tuple (one name may be given as a string)."""
    return {name: ((dims,) if isinstance(dims, str) else tuple(dims), values, dict(attrs))
            for name, (dims, values, attrs) in variables.items()}


@dataclass(frozen=True)
class DatasetParts:
    """Variables ``{name: (dims, values, attrs)}``, coordinates of the same form, and global ``attrs``.

    Parameters
    ----------
    data : dict
        Data variables; ``dims`` is a tuple of dimension names (or one name
        as a string), ``values`` an array of that many dimensions.
    coords : dict
        Coordinates: a variable on its own dimension (``t``), or an auxiliary
        one on another's (``weight`` on ``s``).
    attrs : dict
        Global attributes: strings, numbers or sequences of numbers.
    """

    data: dict = field(default_factory=dict)
    coords: dict = field(default_factory=dict)
    attrs: dict = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "data", _normal(self.data))
        object.__setattr__(self, "coords", _normal(self.coords))
        object.__setattr__(self, "attrs", dict(self.attrs))

    def __contains__(self, name) -> bool:
        return name in self.data or name in self.coords

    def dims(self, name) -> tuple:
        """The dimension names of variable or coordinate ``name``."""
        return self._variable(name)[0]

    def __getitem__(self, name) -> np.ndarray:
        """The values of variable or coordinate ``name``, as an array."""
        return np.asarray(self._variable(name)[1])

    def _variable(self, name):
        if name in self.data:
            return self.data[name]
        if name in self.coords:
            return self.coords[name]
        raise KeyError(f"{name}: not a variable or coordinate of the dataset; it has "
                       f"{', '.join([*self.data, *self.coords]) or 'none'}")

    def to_xarray(self):
        """The same content as an ``xarray.Dataset``."""
        import xarray as xr

        return xr.Dataset(self.data, coords=self.coords, attrs=self.attrs)

    @classmethod
    def from_xarray(cls, ds) -> DatasetParts:
        """The variables, coordinates and attributes of an ``xarray.Dataset``."""
        def parts(variables):
            return {str(name): (tuple(map(str, v.dims)), v.values, dict(v.attrs)) for name, v in variables.items()}

        return cls(data=parts(ds.data_vars), coords=parts(ds.coords), attrs=dict(ds.attrs))
