"""The output seam: file formats by suffix, each with its writer and reader.

Every file the package writes goes through :func:`save` (or
:func:`save_together` for outputs that appear together or not at all): the
path's suffix picks the :class:`Format`, and the file appears atomically
(:func:`~._files.written`).  A format says what it holds: ``"dataset"``
(variables on named dimensions: a run, a sweep, a study's table as a
dataset) or ``"table"`` (rows and columns: a study's table).  Another format
is one :func:`register` call with its writer and reader.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from . import _netcdf
from ._files import publish, refuse_directory, temporary_beside

KINDS = ("dataset", "table")


@dataclass(frozen=True)
class Format:
    """One file format.

    Parameters
    ----------
    suffix : str
        The file name's suffix, with its dot, lower case (``".nc"``).
    name : str
        For messages (``"netCDF-4"``).
    holds : tuple of str
        What it can hold, from :data:`KINDS`.
    write : callable
        ``write(path, data)``: write ``data`` (what the format holds) to ``path``.
    read : callable
        ``read(path)``: the data of a file written by ``write``.
    """

    suffix: str
    name: str
    holds: tuple
    write: Callable
    read: Callable


def _write_csv(path, table) -> None:
    """A pandas DataFrame (or an xarray.Dataset, flattened to one) as CSV, without the index."""
    if hasattr(table, "to_dataframe"):
        table = table.to_dataframe().reset_index()
    if not hasattr(table, "to_csv"):
        raise ValueError(f"CSV: holds a table (a pandas.DataFrame), not a {type(table).__name__}")
    table.to_csv(path, index=False)


def _read_csv(path):
    import pandas as pd

    return pd.read_csv(path)


FORMATS: dict[str, Format] = {}


def register(fmt: Format) -> Format:
    """Add ``fmt`` to :data:`FORMATS` (replacing a format of the same suffix); returns it."""
    unknown = [k for k in fmt.holds if k not in KINDS]
    if not fmt.suffix.startswith(".") or fmt.suffix != fmt.suffix.lower() or unknown or not fmt.holds:
        raise ValueError(f"format: a lower-case suffix starting with '.' holding some of {', '.join(KINDS)}, "
                         f"got suffix {fmt.suffix!r} holding {fmt.holds!r}")
    FORMATS[fmt.suffix] = fmt
    return fmt


register(Format(".nc", "netCDF-4", ("dataset", "table"), lambda path, data: _netcdf.write_dataset(path, data),
                _netcdf.read))
register(Format(".csv", "CSV", ("table",), _write_csv, _read_csv))


def known(kind: str = "dataset") -> list[str]:
    """The suffixes of the formats that hold ``kind``."""
    return [s for s, f in FORMATS.items() if kind in f.holds]


def format_for(path, kind: str = "dataset") -> Format:
    """The format that ``path``'s suffix names, checked to hold ``kind``.

    Raises
    ------
    ValueError
        Naming the suffix and the suffixes that hold ``kind``.
    """
    if kind not in KINDS:
        raise ValueError(f"kind: one of {', '.join(KINDS)}, got {kind!r}")
    suffix = Path(path).suffix.lower()
    fmt = FORMATS.get(suffix)
    if fmt is None or kind not in fmt.holds:
        if not suffix:
            why = "no suffix to name its format"
        elif fmt is None:
            why = f"the suffix {suffix!r} names no known format"
        else:
            why = f"{suffix!r} is {fmt.name}, which holds a {' or a '.join(fmt.holds)}, not a {kind}"
        raise ValueError(f"{str(path)!r}: {why}; a {kind} is written as one of {', '.join(known(kind))}")
    return fmt


def save_together(outputs, kind: str = "dataset") -> list[Path]:
    """Write every ``(path, data)`` of ``outputs`` by its suffix: all of them appear, or none.

    Each goes to a temporary file beside it first; only when every one is
    written are they moved into place.  ``kind`` is what the data are (a
    pair ``(path, data, kind)`` says its own).

    Returns
    -------
    list of pathlib.Path
    """
    plan = []
    for item in outputs:
        path, data, what = item if len(item) == 3 else (*item, kind)
        path = Path(path)
        refuse_directory(path)
        if not path.parent.is_dir():
            raise FileNotFoundError(f"{str(path)!r}: its directory {str(path.parent)!r} does not exist")
        plan.append((path, data, format_for(path, what)))
    temporaries = []
    try:
        for path, data, fmt in plan:
            fmt.write(temporary_beside(path, into=temporaries), data)
        for tmp, (path, _, _) in zip(temporaries, plan, strict=True):
            publish(tmp, path)
    finally:
        for tmp in temporaries:
            Path(tmp).unlink(missing_ok=True)
    return [path for path, _, _ in plan]


def save(path, data, kind: str = "dataset") -> Path:
    """Write ``data`` to ``path`` in the format of its suffix, atomically; returns the path.

    Parameters
    ----------
    path : str or os.PathLike
    data : DatasetParts, xarray.Dataset or pandas.DataFrame
        What the format takes (see :data:`FORMATS`).
    kind : {"dataset", "table"}
        What ``data`` is: a suffix whose format does not hold it is refused.

    Raises
    ------
    ValueError
        For a suffix that names no format holding ``kind`` (the message
        lists those that do).
    FileNotFoundError
        If the directory does not exist.
    IsADirectoryError
        If ``path`` is a directory.
    """
    return save_together([(path, data)], kind)[0]


def read(path, kind: str = "dataset"):
    """The data of a file written by :func:`save`, read by the format of its suffix.

    Raises
    ------
    FileNotFoundError
        If there is no such file.
    ValueError
        For a suffix that names no format holding ``kind``, or a file the
        format cannot read.
    """
    fmt = format_for(path, kind)
    if not Path(path).is_file():
        raise FileNotFoundError(f"{str(path)!r}: no such file")
    return fmt.read(path)
