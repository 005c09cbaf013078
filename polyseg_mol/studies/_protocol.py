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
  figure of one axes, returned as a ``matplotlib.figure.Figure``.

:func:`~._sweep.sweep` returns its ``xarray.Dataset`` itself: it is the
labelled grid the studies are built from, already a dataset (its scalars as
a table are ``ds[names].to_dataframe()``), and has no figure of its own.
"""

from __future__ import annotations

import abc


class Study(abc.ABC):
    """A study's result: :attr:`table`, :meth:`to_dataset` and :meth:`plot`."""

    table: object  #: pandas.DataFrame

    @property
    def attrs(self) -> dict:
        """The study's settings, as the attributes of :meth:`to_dataset` (strings and numbers)."""
        return {}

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
