"""The observation table of a fit: reading it, checking it, and the linear map from a run to its rows.

A table has one observed column, ``phi`` (with ``t``, ``z``, ``size``),
``sbar`` (with ``t``, ``z``) or ``segregation_time`` (one row per scene),
its ``sigma``, and, when several scenes are fitted together, ``scene`` (the
index of each row's scene).  A row's model value is the run's output at
the row's time (runs are solved at the sorted distinct times of the table),
interpolated linearly in ``z`` between the cell centres and constant beyond
the outermost ones; the same linear map takes the derivatives to the rows of
the Jacobian.

With continuous size bins a ``phi`` column is ambiguous: a bin's volume
fraction ``phi_j w_j`` (``"fraction"``) or the density in ``s``, ``phi_j``
(``"density"``).  The table or the caller must say which; with discrete
sizes (``w_j = 1``) both agree.  A row's class is found once, from the
scenes as given: a fitted size moves its class, not the rows that observe it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model._model import Model

OBSERVED = ("phi", "sbar", "segregation_time")
COLUMNS = {"phi": ("t", "z", "size", "phi", "sigma"), "sbar": ("t", "z", "sbar", "sigma"),
           "segregation_time": ("segregation_time", "sigma")}
CONVENTIONS = ("fraction", "density")
SIZE_TOL = 1e-9


@dataclass(frozen=True, eq=False)
class Group:
    """The rows of one scene and the linear map from its run's output to them.

    Attributes
    ----------
    scene : int
        The scene's index in the fitted sequence.
    rows : ndarray of int
        The rows' positions in the table.
    times : ndarray or None
        The sorted distinct times to solve at (None for segregation times).
    index : ndarray of int, shape (2, n)
        Per row, the flat indices into the run's output (``(nt, nz, ns)`` for
        phi, ``(nt, nz)`` for sbar) of the two cell centres it lies between.
    weight : ndarray, shape (2, n)
        Their interpolation weights.
    bins : ndarray of int or None
        Per row, the size class (phi only).
    """

    scene: int
    rows: np.ndarray
    times: np.ndarray | None
    index: np.ndarray
    weight: np.ndarray
    bins: np.ndarray | None

    def values(self, value: np.ndarray) -> np.ndarray:
        """The model's values at the rows, from the run's output ``value``."""
        flat = np.asarray(value).reshape(-1)
        return self.weight[0] * flat[self.index[0]] + self.weight[1] * flat[self.index[1]]

    def jacobian(self, derivatives: np.ndarray) -> np.ndarray:
        """The rows' derivatives, shape (n, P), from the run's ``derivatives`` (P, *value.shape)."""
        flat = np.asarray(derivatives).reshape(len(derivatives), -1)
        return (self.weight[0] * flat[:, self.index[0]] + self.weight[1] * flat[:, self.index[1]]).T


@dataclass(frozen=True, eq=False)
class Observations:
    """A checked table: what is observed, the numbers, the convention and the rows per scene."""

    quantity: str
    table: object  #: pandas.DataFrame, the rows in the caller's order (index reset)
    observed: np.ndarray
    sigma: np.ndarray
    convention: str | None
    groups: tuple[Group, ...]


def as_frame(data):
    """``data`` (a pandas DataFrame or an xarray Dataset) as a DataFrame with plain columns, and its attrs."""
    import pandas as pd

    try:
        import xarray as xr
    except ImportError:  # pragma: no cover - xarray is a dependency
        xr = None
    if xr is not None and isinstance(data, xr.Dataset):
        attrs = dict(data.attrs)
        frame = data.to_dataframe()
    elif isinstance(data, pd.DataFrame):
        attrs = dict(data.attrs)
        frame = data.copy()
    else:
        raise ValueError(f"data: expected a pandas DataFrame or an xarray Dataset, got {type(data).__name__}")
    if any(name is not None for name in frame.index.names):
        frame = frame.reset_index()
    frame = frame.reset_index(drop=True)
    frame.attrs = attrs
    return frame, attrs


def read(data, scenes, convention=None) -> Observations:
    """Check the table ``data`` against ``scenes`` (a tuple of Scene) and build its :class:`Observations`.

    Raises
    ------
    ValueError
        For a table without exactly one observed column, a missing or non-numeric column, a row with
        NaN, a ``sigma`` that is not positive and finite, a time outside ``[0, t_end]``, a height outside
        ``[0, 1]``, a size that is not one of the scene's, a ``phi`` table on continuous bins that names
        no convention, or rows that do not match the scenes.
    """
    frame, attrs = as_frame(data)
    found = [c for c in OBSERVED if c in frame.columns]
    if len(found) != 1:
        raise ValueError(f"data: exactly one observed column of {', '.join(OBSERVED)} is allowed; found "
                         f"{found or 'none'} among the columns {[str(c) for c in frame.columns]}")
    quantity = found[0]
    needed = COLUMNS[quantity] + (("scene",) if "scene" in frame.columns else ())
    missing = [c for c in needed if c not in frame.columns]
    if missing:
        raise ValueError(f"data: a {quantity} table needs the columns {', '.join(COLUMNS[quantity])}; "
                         f"missing {', '.join(missing)}")
    if len(frame) == 0:
        raise ValueError("data: the table has no rows")
    columns = {c: _numeric(frame, c) for c in needed}
    for c, values in columns.items():
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise ValueError(f"data: row {int(bad[0])} has {values[bad[0]]} in column {c!r}; every value must "
                             "be a finite number (drop or fill such rows)")
    sigma = columns["sigma"]
    if np.any(sigma <= 0):
        row = int(np.flatnonzero(sigma <= 0)[0])
        raise ValueError(f"data: row {row} has sigma = {sigma[row]}; sigma must be positive and finite")
    which = _scene_column(columns.get("scene"), len(frame), len(scenes))
    convention = _convention(convention, attrs, quantity, scenes)
    groups = []
    for k, scene in enumerate(scenes):
        rows = np.flatnonzero(which == k)
        if rows.size == 0:
            raise ValueError(f"data: scene {k} ({scene.name!r}) has no rows; give each scene its observations")
        if quantity == "segregation_time":
            if rows.size > 1:
                raise ValueError(f"data: a segregation_time table has one row per scene; scene {k} "
                                 f"({scene.name!r}) has {rows.size} (rows {rows.tolist()})")
            groups.append(Group(k, rows, None, np.zeros((2, 1), int), np.array([[1.0], [0.0]]), None))
            continue
        groups.append(_group(k, scene, rows, columns, quantity))
    return Observations(quantity=quantity, table=frame, observed=columns[quantity], sigma=sigma,
                        convention=convention, groups=tuple(groups))


def _numeric(frame, column) -> np.ndarray:
    try:
        return np.asarray(frame[column], dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"data: column {column!r} must hold numbers; got {frame[column].dtype} "
                         f"values such as {frame[column].iloc[0]!r}") from None


def _scene_column(values, n_rows, n_scenes) -> np.ndarray:
    if values is None:
        if n_scenes > 1:
            raise ValueError(f"data: with {n_scenes} scenes the table needs a column 'scene' (an integer index "
                             "into the scenes) saying which scene each row observes")
        return np.zeros(n_rows, int)
    ints = np.round(values)
    bad = np.flatnonzero((ints != values) | (ints < 0) | (ints >= n_scenes))
    if bad.size:
        raise ValueError(f"data: row {int(bad[0])} has scene = {values[bad[0]]}; a scene is an integer index in "
                         f"0..{n_scenes - 1} into the {n_scenes} scene(s) given")
    return ints.astype(int)


def _convention(convention, attrs, quantity, scenes):
    given = attrs.get("convention")
    for source, value in (("convention", convention), ('data.attrs["convention"]', given)):
        if value is not None and value not in CONVENTIONS:
            raise ValueError(f"{source}: one of {', '.join(map(repr, CONVENTIONS))}; got {value!r}")
    if convention is not None and given is not None and convention != given:
        raise ValueError(f"convention: {convention!r} contradicts the table's data.attrs['convention'] = "
                         f"{given!r}; name one")
    chosen = convention if convention is not None else given
    if quantity == "phi" and chosen is None and any(s.sizes is None for s in scenes):
        raise ValueError("convention: a phi table on continuous size bins must say what phi is: "
                         "convention='fraction' (a bin's volume fraction, phi_j * w_j) or convention='density' "
                         "(phi_j, the density in s), as the keyword or as data.attrs['convention']")
    return chosen


def _group(k, scene, rows, columns, quantity) -> Group:
    t, z = columns["t"][rows], columns["z"][rows]
    for name, values, lo, hi in (("t", t, 0.0, scene.t_end), ("z", z, 0.0, 1.0)):
        bad = np.flatnonzero((values < lo) | (values > hi))
        if bad.size:
            raise ValueError(f"data: row {int(rows[bad[0]])} has {name} = {values[bad[0]]}, outside "
                             f"[{lo}, {hi}]" + (f" (the t_end of scene {scene.name!r})" if name == "t" else ""))
    model = Model.from_scene(scene)
    centres, nz, ns = np.asarray(model.grid.centres), model.nz, model.ns
    times = np.unique(t)
    ti = np.searchsorted(times, t)
    i1 = np.clip(np.searchsorted(centres, z), 0, nz - 1)
    i0 = np.clip(i1 - 1, 0, nz - 1)
    span = centres[i1] - centres[i0]
    a = np.where(span > 0, (z - centres[i0]) / np.where(span > 0, span, 1.0), 1.0)
    a = np.clip(a, 0.0, 1.0)
    bins = None
    if quantity == "phi":
        sizes = np.asarray(model.sizes.s, dtype=float)
        size = columns["size"][rows]
        match = np.abs(size[:, None] - sizes[None, :]) <= SIZE_TOL
        bad = np.flatnonzero(~match.any(axis=1))
        if bad.size:
            allowed = ", ".join(f"{s:.10g}" for s in sizes)
            raise ValueError(f"data: row {int(rows[bad[0]])} has size = {float(size[bad[0]])!r}, not one of "
                             f"scene {scene.name!r}'s class sizes (to {SIZE_TOL:g}): {allowed}")
        bins = match.argmax(axis=1)
        index = np.stack([(ti * nz + i0) * ns + bins, (ti * nz + i1) * ns + bins])
    else:
        index = np.stack([ti * nz + i0, ti * nz + i1])
    return Group(k, rows, times, index, np.stack([1.0 - a, a]), bins)
