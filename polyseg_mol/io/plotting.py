"""Figures: the paper's Fig. 2 panels of a run, and the figures of the studies.

Drawn with matplotlib's object API on the Agg canvas (no pyplot, no global
backend state), so it works headless and inside other programs.  Every
drawing function returns its Figure and takes ``ax=``, where to draw (default
a new figure), and writes nothing: :func:`save_figure` writes a figure
atomically.  Every study figure comes from :func:`axes_for` (the caller's
axes, or a new figure of one axes) and one drawing function of a table here,
so the studies know no matplotlib.  The package's ``polyseg_mol.plotting`` is
this module, imported on first use.
"""

from __future__ import annotations

import os
import reprlib
from pathlib import Path

import numpy as np

__all__ = ["FIG2_PANELS", "FIGURE_FORMATS", "axes_for", "draw_convergence", "draw_stability", "draw_work_precision",
           "figure_format", "plot_fig2", "save_figure"]

#: Line styles of the distributions, oldest first; the last output is solid (paper Fig. 2).
_STYLES = ("--", "-.", ":", (0, (5, 1, 1, 1, 1, 1)), (0, (1, 3)), (0, (8, 2)))
#: Fractions of t_end nearest to which outputs are picked when there are many (0, 2, 5, 25 of 25).
_PICK = (0.0, 0.08, 0.2, 1.0)


def _formats() -> tuple[str, ...]:
    from matplotlib.backend_bases import FigureCanvasBase

    return tuple(FigureCanvasBase.get_supported_filetypes())


FIGURE_FORMATS = _formats()


def figure_format(path) -> str:
    """The figure format implied by a file name's extension.

    Parameters
    ----------
    path : str or os.PathLike
        File name of the figure.

    Returns
    -------
    str
        Lower-case extension, e.g. ``"png"``.

    Raises
    ------
    ValueError
        If the extension is missing or matplotlib cannot write it.
    """
    fmt = Path(path).suffix[1:].lower()
    if fmt not in FIGURE_FORMATS:
        raise ValueError(f"figure format {fmt or '(none)'!r} of {str(path)!r} is not supported; "
                         f"end the name with one of .{', .'.join(FIGURE_FORMATS)}")
    return fmt


def save_figure(fig, path):
    """Write ``fig`` to ``path`` in the format of its extension, atomically; returns the path.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    path : str or os.PathLike

    Returns
    -------
    pathlib.Path

    Raises
    ------
    ValueError
        If matplotlib cannot write the extension (see :func:`figure_format`).
    """
    from ._files import written

    path = Path(path)
    fmt = figure_format(path)
    with written(path, suffix=f".tmp.{fmt}") as tmp:
        fig.savefig(tmp, format=fmt)
    return path


def axes_for(ax=None, figsize=(6.0, 4.5)):
    """``(figure, axes)`` to draw on: ``ax`` and its figure, or a new figure of one axes.

    The new figure has the Agg canvas and a constrained layout, ``figsize``
    in inches.
    """
    if ax is not None:
        if not hasattr(ax, "add_artist"):
            raise ValueError(f"ax: a matplotlib Axes to draw on, got {ax!r}; to write a file, "
                             "save_figure(study.plot(), path)")
        return ax.figure, ax
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, constrained_layout=True)
    FigureCanvasAgg(fig)
    return fig, fig.add_subplot()


def draw_convergence(table, *, refined, quantity, norm, reference, expected=(1, 2, 3), ax=None):
    """Log-log error against ``h`` of a convergence table, with reference slopes ``expected``; the Figure."""
    fig, ax = axes_for(ax, figsize=(5, 4))
    t = table.dropna(subset=["error"])
    ax.loglog(t["h"], t["error"], "o-k", label=f"{quantity}, {norm}")
    if len(t):
        h0, e0 = float(t["h"].iloc[0]), float(t["error"].iloc[0])
        for p in expected:
            ax.loglog(t["h"], e0 * (t["h"] / h0) ** p, ":", label=f"order {p}")
    ax.set(xlabel=refined, ylabel=f"error ({reference})")
    ax.legend(fontsize=8)
    return fig


def draw_work_precision(table, *, norm, ax=None):
    """Log error against log minimum wall time of a work-precision table, one line per method; the Figure."""
    fig, ax = axes_for(ax, figsize=(6, 4.5))
    groups = table[table["status"] == "ok"].groupby("method", sort=False)
    for k, (method, rows) in enumerate(groups):
        ax.loglog(rows["wall_min"], rows["error"], "-", marker="osd^v<>"[k // 10 % 7], label=method)
    ax.set(xlabel="wall time, minimum over repeats (s, compilation apart)", ylabel=f"error ({norm})")
    ax.legend(fontsize=7)
    return fig


#: Colours of the stability classes, in the order of ``studies._stability.CLASSES``.
_CLASS_COLOURS = ("#4caf50", "#ffb74d", "#ff9800", "#e65100", "#9c27b0", "#e53935", "#b71c1c", "#607d8b",
                  "#000000")


def draw_stability(grid, classes, *, ax=None):
    """Heat map of a scene x method table of classes, one colour per class of ``classes``; the Figure."""
    from matplotlib.colors import ListedColormap

    fig, ax = axes_for(ax, figsize=(1.2 + 0.9 * grid.shape[1], 1.0 + 0.35 * grid.shape[0]))
    codes = grid.map(list(classes).index).to_numpy(dtype=float)
    ax.imshow(codes, cmap=ListedColormap(_CLASS_COLOURS[:len(classes)]), vmin=-0.5, vmax=len(classes) - 0.5,
              aspect="auto")
    ax.set_xticks(range(grid.shape[1]), grid.columns, rotation=45, ha="right", fontsize=7)
    ax.set_yticks(range(grid.shape[0]), grid.index, fontsize=7)
    for (i, j), value in np.ndenumerate(grid.to_numpy()):
        ax.text(j, i, value, ha="center", va="center", fontsize=5, color="white")
    return fig


def _as_dataset(data):
    if hasattr(data, "to_dataset") and not hasattr(data, "data_vars"):
        data = data.to_dataset()
    missing = [v for v in ("phi", "sbar") if v not in data.variables]
    missing += [c for c in ("t", "z", "s") if c not in data.coords]
    if missing:
        raise ValueError(f"{missing[0]}: not in the dataset; expected a file written by 'polyseg run'")
    return data


def _edges(x: np.ndarray, lo=None, hi=None) -> np.ndarray:
    """Cell edges around sorted centres: midpoints inside, clipped ends outside.

    Each output time (or cell) owns the span nearest to it, but the map does
    not reach before the first time or past the last (or outside [lo, hi]).
    """
    if len(x) == 1:
        half = 0.5 if x[0] == 0 else 0.5 * abs(x[0])
        return np.array([x[0] - half if lo is None else lo, x[0] + half if hi is None else hi])
    mid = 0.5 * (x[1:] + x[:-1])
    first = x[0] if lo is None else lo
    last = x[-1] if hi is None else hi
    return np.concatenate([[first], mid, [last]])


def _pick_times(t: np.ndarray) -> list[int]:
    if len(t) <= len(_PICK):
        return list(range(len(t)))
    span = t[-1] - t[0]
    picks = [int(np.argmin(np.abs(t - (t[0] + f * span)))) for f in _PICK]
    return sorted(set(picks))


#: Panels of :func:`plot_fig2`: the sbar(z, t) map, then phi(s) in the top, middle and bottom thirds.
FIG2_PANELS = 4


def _fig2_axes(ax):
    """``(container, axes, owned)`` for :func:`plot_fig2`: the (Sub)Figure drawn on, its four axes,
    and whether the container is the function's own (then the legend goes below the panels)."""
    from matplotlib.axes import Axes
    from matplotlib.figure import FigureBase

    if ax is None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        ax = Figure(figsize=(6.0, 8.0), layout="constrained")
        FigureCanvasAgg(ax)
    if isinstance(ax, FigureBase):
        return ax, ax.subplots(FIG2_PANELS, 1, height_ratios=(1.6, 1, 1, 1)), True
    if isinstance(ax, (str, bytes, os.PathLike)):
        got = f"the path {os.fsdecode(ax)!r}; to write a file, save_figure(plot_fig2(result), path)"
    elif isinstance(ax, Axes):
        got = "one Axes"
    elif hasattr(ax, "__iter__"):
        axes = list(np.ravel(np.asarray(ax, dtype=object)))
        if len(axes) == FIG2_PANELS and all(isinstance(a, Axes) for a in axes):
            return axes[0].figure, axes, False
        got = f"{len(axes)} items, {sum(isinstance(a, Axes) for a in axes)} of them Axes"
    else:
        got = reprlib.repr(ax)
    raise ValueError(f"ax: a matplotlib Figure or SubFigure, or a sequence of {FIG2_PANELS} Axes (the sbar map, "
                     f"then the top, middle and bottom thirds), got {got}")


def _root_figure(container):
    """The top-level Figure holding ``container`` (a Figure or SubFigure), which can be saved."""
    from matplotlib.figure import Figure

    while not isinstance(container, Figure):
        container = container.figure
    return container


def plot_fig2(data, ax=None, *, times=None):
    """Draw the paper's Fig. 2(b) panels for a run; the Figure.

    Top: the mean grainsize ``sbar(z, t)`` as a map (t across, z up).  Below:
    ``phi(s)`` averaged over the cells of the top, middle and bottom thirds of
    the flow, one curve per output time: dashed at the first, then dash-dotted,
    dotted, ..., solid at the last.  Write it to a file with
    :func:`save_figure` (``save_figure(plot_fig2(result), "fig2.png")``).

    Parameters
    ----------
    data : xarray.Dataset or Result
        A dataset as written by :meth:`Result.to_dataset` (or read back from
        ``polyseg run --out``), or a :class:`~polyseg_mol.Result`.
    ax : matplotlib Figure or SubFigure, or sequence of 4 Axes, optional
        Where to draw.  The figure is drawn as four panels, so one Axes is not
        enough: an empty Figure or SubFigure (e.g. ``fig.subfigures(1, 2)[0]``
        beside other work, in a figure of ``layout="constrained"`` so that the
        panels do not overlap) gets the four panels stacked and the legend below
        them; four Axes (``fig.subplots(4, 1)``) get one panel each, the map
        first, and the legend in the top third's panel.  Default: a new Figure
        (6 x 8 inches, constrained layout, the Agg canvas, so no pyplot state).
    times : sequence of float, optional
        Output times whose distributions are drawn (the nearest stored times).
        Default: all when there are at most four, otherwise those nearest to
        0, 0.08, 0.2 and 1 of the run (t = 0, 2, 5, 25 for t_end = 25).

    Returns
    -------
    matplotlib.figure.Figure
        The top-level figure drawn on (the one holding ``ax``, or the new one);
        the map's colour bar is an extra axes on it.

    Raises
    ------
    ValueError
        If the data lack ``phi``/``sbar``, or ``ax`` is none of the above.
    """
    ds = _as_dataset(data)
    container, axes, owned = _fig2_axes(ax)
    t, z, s = (np.asarray(ds[c].values, dtype=float) for c in ("t", "z", "s"))
    sbar = np.asarray(ds["sbar"].transpose("t", "z").values, dtype=float)
    phi = np.asarray(ds["phi"].transpose("t", "z", "s").values, dtype=float)
    if times is None:
        idx = _pick_times(t)
    else:
        idx = sorted({int(np.argmin(np.abs(t - float(x)))) for x in times})

    mesh = axes[0].pcolormesh(_edges(t), _edges(z, 0.0, 1.0), sbar.T, shading="flat", cmap="viridis")
    container.colorbar(mesh, ax=axes[0], label=r"$\bar{s}$")
    axes[0].set(xlabel="$t$", ylabel="$z$")
    title = ds.attrs.get("scene_name", "")
    if ds.attrs.get("method"):
        title += f" ({ds.attrs['method']})"
    axes[0].set_title(title)

    order = np.argsort(z)
    thirds = np.array_split(order, 3)[::-1]  # top of the flow first
    marker = "o" if len(s) < 6 else None
    for panel, cells, label in zip(axes[1:], thirds, ("top", "middle", "bottom"), strict=True):
        prof = phi[:, cells, :].mean(axis=1)
        for n, k in enumerate(idx):
            style = "-" if n == len(idx) - 1 else _STYLES[n % len(_STYLES)]
            panel.plot(s, prof[k], linestyle=style, color="k", marker=marker, label=f"t = {t[k]:g}")
        panel.set_ylabel(r"$\phi$")
        panel.set_title(f"{label} third (cells at z = {z[cells].min():.3g} to {z[cells].max():.3g})",
                        fontsize="small")
    axes[-1].set_xlabel("$s$")
    if owned:
        handles, labels = axes[1].get_legend_handles_labels()
        container.legend(handles, labels, loc="outside lower center", ncols=min(len(idx), 6), frameon=False,
                         fontsize="small")
    else:
        axes[1].legend(fontsize="x-small", frameon=False)
    return _root_figure(container)
