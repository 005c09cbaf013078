"""netCDF-4 files: datasets written and read by the netCDF4 library, as xarray writes and reads them.

Importing xarray (with pandas) costs more than a small run, so a run's
:class:`~._datasets.DatasetParts` are written by the netCDF4 library
directly, in the layout ``xarray.Dataset.to_netcdf`` gives the same
variables (float variables with a NaN ``_FillValue``, each non-dimension
coordinate named in the ``coordinates`` attribute of the variables that
share its dimensions), which ``xarray.open_dataset`` reads back as the
identical dataset; :func:`read` reads such a file back the same way.  An
``xarray.Dataset`` or a ``pandas.DataFrame`` (a study's table) is written
by xarray.
"""

from __future__ import annotations

import numpy as np

from ._datasets import DatasetParts


def write(path, data: dict, coords: dict, attrs: dict) -> None:
    """Write ``{name: (dims, values, attrs)}`` variables and coordinates, and global ``attrs``.

    ``dims`` is a tuple of dimension names, or one name as a string.
    """
    import netCDF4

    parts = DatasetParts(data, coords, attrs)
    data, coords = parts.data, parts.coords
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


def write_dataset(path, dataset) -> None:
    """Write ``dataset`` to the netCDF-4 file ``path``.

    Parameters
    ----------
    path : str or os.PathLike
    dataset : DatasetParts, xarray.Dataset or pandas.DataFrame
        :class:`~._datasets.DatasetParts` are written without importing
        xarray; a DataFrame becomes a dataset over its index first.
    """
    if isinstance(dataset, DatasetParts):
        write(path, dataset.data, dataset.coords, dataset.attrs)
        return
    if hasattr(dataset, "to_dataframe"):  # an xarray.Dataset
        dataset.to_netcdf(path)
        return
    if hasattr(dataset, "to_csv"):  # a pandas.DataFrame
        import xarray as xr

        xr.Dataset.from_dataframe(dataset).to_netcdf(path)
        return
    raise ValueError(f"netCDF: cannot write a {type(dataset).__name__}; give DatasetParts, an xarray.Dataset "
                     "or a pandas.DataFrame")


def read(path) -> DatasetParts:
    """Read a netCDF file into :class:`~._datasets.DatasetParts`, values exactly as stored.

    A variable on its own dimension, or named in another's ``coordinates``
    attribute, is a coordinate; ``_FillValue`` and ``coordinates`` are not
    kept among a variable's attributes (xarray keeps them as encoding).

    Raises
    ------
    ValueError
        If ``path`` is not a netCDF file.
    """
    import netCDF4

    try:
        nc = netCDF4.Dataset(path)
    except OSError as exc:
        reason = exc.strerror or str(exc) or type(exc).__name__
        raise ValueError(f"{str(path)!r}: cannot read it as netCDF ({reason})") from None
    with nc:
        nc.set_auto_mask(False)
        linked = {c for var in nc.variables.values() for c in getattr(var, "coordinates", "").split()}
        data, coords = {}, {}
        for name, var in nc.variables.items():
            attrs = {k: var.getncattr(k) for k in var.ncattrs() if k not in ("_FillValue", "coordinates")}
            target = coords if (var.dimensions == (name,) or name in linked) else data
            target[name] = (var.dimensions, var[...], attrs)
        return DatasetParts(data, coords, {k: nc.getncattr(k) for k in nc.ncattrs()})
