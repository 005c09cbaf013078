"""Files: the output seam (formats by suffix, atomic writes), netCDF, figures and progress reporting.

:func:`save` and :func:`read` pick a file's format by its suffix
(:data:`FORMATS`; netCDF-4 ``.nc`` for datasets, ``.csv`` for tables); a new
format is one :func:`register` call.  Nothing here knows a run or a study:
they hand over :class:`DatasetParts`, an ``xarray.Dataset`` or a
``pandas.DataFrame``.
"""

from typing import TYPE_CHECKING

from .._lazy import lazy

__all__ = ["FORMATS", "KINDS", "DatasetParts", "Format", "format_for", "known", "read", "register", "save",
           "save_together"]

__getattr__, __dir__ = lazy(__name__, {
    "DatasetParts": "._datasets",
    **dict.fromkeys(["FORMATS", "KINDS", "Format", "format_for", "known", "read", "register", "save",
                     "save_together"], "._formats"),
})

if TYPE_CHECKING:
    from ._datasets import DatasetParts
    from ._formats import FORMATS, KINDS, Format, format_for, known, read, register, save, save_together
