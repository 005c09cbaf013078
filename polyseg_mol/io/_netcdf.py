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

Every file follows the CF conventions, version 1.10: the global attributes
``Conventions``, ``polyseg_mol_version``, ``source`` (what made the data),
``date_created`` (when the file was written, ISO 8601 in UTC) and
``history`` (that time and what wrote the file) are added where the dataset
does not set them (:func:`provenance`).
"""

from __future__ import annotations

import datetime
import functools

import numpy as np

from ._datasets import DatasetParts

CONVENTIONS = "CF-1.10"


@functools.cache
def package_version() -> str:
    """The installed polyseg_mol's version (read from its metadata, not from the package root)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("polyseg_mol")
    except PackageNotFoundError:  # run from a source tree that was never installed
        return "unknown"


def provenance(attrs: dict) -> dict:
    """``attrs`` with the CF global attributes added where it lacks them.

    ``history`` gains a line ``<date_created> polyseg_mol <version>: <what>``
    (the dataset's ``title``, else its ``source``) in front of any history
    ``attrs`` already has, as CF asks.
    """
    created = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    version = package_version()
    out = {"Conventions": CONVENTIONS, "polyseg_mol_version": version, **attrs}
    out.setdefault("source", "polyseg_mol")
    out.setdefault("date_created", created)
    line = f"{created} polyseg_mol {version}: {out.get('title') or out['source']}"
    out["history"] = line if not attrs.get("history") else f"{line}\n{attrs['history']}"
    return out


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
        nc.setncatts(provenance(attrs))


def write_dataset(path, dataset) -> None:
    """Write ``dataset`` to the netCDF-4 file ``path``.

    Parameters
    ----------
    path : str or os.PathLike
    dataset : DatasetParts, xarray.Dataset or pandas.DataFrame
        :class:`~._datasets.DatasetParts` are written without importing
        xarray; a DataFrame becomes a dataset over its index first.  The
        file's global attributes gain the CF ones (:func:`provenance`).
    """
    if isinstance(dataset, DatasetParts):
        write(path, dataset.data, dataset.coords, dataset.attrs)
        return
    if hasattr(dataset, "to_dataframe"):  # an xarray.Dataset (a copy takes the attributes, not the caller's)
        dataset = dataset.copy()
        dataset.attrs = provenance(dataset.attrs)
        dataset.to_netcdf(path)
        return
    if hasattr(dataset, "to_csv"):  # a pandas.DataFrame
        import xarray as xr

        dataset = xr.Dataset.from_dataframe(dataset)
        dataset.attrs = provenance(dataset.attrs)
        dataset.to_netcdf(path)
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
