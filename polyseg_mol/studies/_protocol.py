"""The protocol every study result follows: a table, a dataset and a figure.

:class:`Study` is what :class:`~._convergence.Convergence`,
:class:`~._work_precision.WorkPrecision` and
:class:`~._stability.StabilityMap` share, so that code handling study
results (the command line writing ``--out`` and ``--plot``, a notebook
comparing them) needs to know no study by name:

- ``table``: a ``pandas.DataFrame``, one row per level, point or cell;
- :meth:`Study.to_dataset`: that table as an ``xarray.Dataset`` over its
  rows, the study's settings (:attr:`Study.attrs`) as attributes: what
  :func:`polyseg_mol.io.save` writes to ``.nc``;
- :meth:`Study.plot`: the study's figure, drawn on ``ax`` or on a new
  figure of one axes, returned as a ``matplotlib.figure.Figure``;
- ``str(study)``, ``repr(study)`` and, in a notebook, ``_repr_html_``: a
  line of its settings and the table, every number to three significant
  figures (:func:`format_table`; pandas' own display gives six decimals,
  an error of 4.2e-6 showing as ``0.000004``).

:func:`~._sweep.sweep` returns its ``xarray.Dataset`` itself: it is the
labelled grid the studies are built from, already a dataset (its scalars as
a table are ``ds[names].to_dataframe()``), and has no figure of its own.
"""

from __future__ import annotations

import abc
import html
import math

#: significant figures of the numbers a study table prints
FIGURES = 3


def format_number(value) -> str:
    """``value`` to :data:`FIGURES` significant figures; a whole number (a count) in full, NaN as ``nan``."""
    value = float(value)
    if not math.isfinite(value):
        return str(value)
    if value.is_integer() and abs(value) < 1e15:
        return str(int(value))
    return f"{value:.{FIGURES}g}"


def format_table(frame, index: bool = False) -> str:
    """A ``pandas.DataFrame`` as text, its float columns to three significant figures (:func:`format_number`)."""
    return frame.to_string(index=index, float_format=format_number)


class Study(abc.ABC):
    """A study's result: :attr:`table`, :meth:`to_dataset` and :meth:`plot`.

    Printed (``str``, ``repr``, a notebook's HTML), a study shows a line of
    its :attr:`attrs` and its table to three significant figures.
    """

    table: object  #: pandas.DataFrame

    @property
    def attrs(self) -> dict:
        """The study's settings, as the attributes of :meth:`to_dataset` (strings and numbers)."""
        return {}

    def _title(self) -> str:
        settings = "; ".join(f"{k}: {v}" for k, v in self.attrs.items())
        return f"{type(self).__name__}" + (f" ({settings})" if settings else "")

    def to_string(self) -> str:
        """The table as text, numbers to three significant figures (what the command line prints)."""
        return format_table(self.table)

    def __str__(self) -> str:
        return f"{self._title()}\n{self.to_string()}"

    __repr__ = __str__

    def _repr_html_(self) -> str:
        """The settings line and the table as HTML, numbers to three significant figures."""
        table = self.table.to_html(index=False, float_format=format_number)
        return f"<p>{html.escape(self._title())}</p>\n{table}"

    def to_dataset(self):
        """:attr:`table` as an ``xarray.Dataset`` over its rows (dimension ``index``), with :attr:`attrs`."""
        import xarray as xr

        ds = xr.Dataset.from_dataframe(self.table)
        ds.attrs.update({"source": f"polyseg_mol.studies.{type(self).__name__}", **self.attrs})
        return ds

    @abc.abstractmethod
    def plot(self, ax=None):
        """Draw the study's figure on ``ax`` (default a new figure of one axes); returns the Figure.

        Save it with :func:`polyseg_mol.io.plotting.save_figure`.
        """
