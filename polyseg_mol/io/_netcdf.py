"""A result's variables written to netCDF-4 by the netCDF4 library, as xarray writes them.

Importing xarray (with pandas) takes about 0.6 s, more than a small run
costs, so :meth:`polyseg_mol.Result.to_netcdf` writes the file itself: the
layout ``xarray.Dataset.to_netcdf`` gives the same variables (float
variables with a NaN ``_FillValue``, each non-dimension coordinate named in
the ``coordinates`` attribute of the variables that share its dimensions),
which ``xarray.open_dataset`` reads back as the identical dataset.
"""

from __future__ import annotations

import numpy as np


def write(path, data: dict, coords: dict, attrs: dict) -> None:
    """Write ``{name: (dims, values, attrs)}`` variables and coordinates, and global ``attrs``.

    ``dims`` is a tuple of dimension names, or one name as a string.
    """
    import netCDF4

    def normal(parts):
        return {name: ((dims,) if isinstance(dims, str) else tuple(dims), values, a)
                for name, (dims, values, a) in parts.items()}

    data, coords = normal(data), normal(coords)
    variables = {**data, **coords}
    aux = [name for name, (dims, _, _) in coords.items() if dims != (name,)]
    with netCDF4.Dataset(path, "w", format="NETCDF4") as nc:
        for dims, values, _ in variables.values():
            for dim, size in zip(dims, np.shape(values), strict=True):
                if dim not in nc.dimensions:
                    nc.createDimension(dim, size)
        for name, (dims, values, var_attrs) in variables.items():
            values = np.asarray(values)
            var = nc.createVariable(name, values.dtype, dims, fill_value=np.nan)
            linked = [c for c in aux if name in data and set(coords[c][0]) <= set(dims)]
            var.setncatts({**var_attrs, **({"coordinates": " ".join(linked)} if linked else {})})
            var[...] = values
        nc.setncatts(attrs)
