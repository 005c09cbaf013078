"""The points of a sweep: which swept names change the scene and which the solve, and their grid.

A swept name is a scene key (dotted, ``"physics.C"``, or a plain field,
``"C"``; ``"limiter"`` is ``numerics.limiter``) or a solve setting:
``method``, ``rtol``, ``atol``, ``steady_tol`` or an option of the method
(``cfl``, ``max_steps``, ``backend``, ...).  Values are numbers, strings,
booleans or lists (e.g. ``sizes.values``); a solve setting of None is left
unset for that point (zipped lists can mix methods that take rtol or cfl).

In the sweep's dataset a swept name is a variable name that xarray's
attribute access takes: each dot becomes two underscores
(:func:`dimension_name`: ``physics.C`` -> ``physics__C``, so that
``ds.physics__C`` works), the dotted name kept in the coordinate's ``key``
attribute.  :func:`coordinates` gives a swept name's coordinates.
"""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import dataclass

import numpy as np

from ..integrators import METHODS, get_integrator
from ..problem._fields import _DOTTED, _PATHS
from ..problem._scene import Scene

SOLVE_SETTINGS = ("method", "rtol", "atol", "steady_tol")


def _option_names() -> set:
    return {o.name for cls in METHODS.values() for o in cls.options}


def classify(name: str) -> str:
    """``"scene"`` or ``"solve"`` for a swept ``name``; a ValueError names the allowed ones."""
    if name in _DOTTED or name in _PATHS:
        return "scene"
    if name in SOLVE_SETTINGS or name in _option_names():
        return "solve"
    raise ValueError(f"{name}: not a scene key or solve setting; sweepable are the scene keys "
                     f"({', '.join(_DOTTED)}) and {', '.join(SOLVE_SETTINGS)} or a method option "
                     f"({', '.join(sorted(_option_names()))})")


def label(value) -> str | float:
    """A coordinate value for ``value``: numbers stay numbers, anything else becomes its JSON text."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return value if isinstance(value, str) else json.dumps(value)
    return value


def dimension_name(name: str) -> str:
    """The dataset name of swept ``name``: each dot as two underscores (``physics.C`` -> ``physics__C``)."""
    return name.replace(".", "__")


def _is_number(value) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def _numeric_array(value):
    """``value`` (a number or a nested list of them) as a float array, or None if it is not one."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return None
    return array if array.dtype == float else None


def coordinates(name: str, values: list, dim: str, own_dimension: bool) -> dict:
    """The coordinates ``{var: (dims, values, attrs)}`` of swept ``name`` over ``values``, on ``dim``.

    Scalars (numbers, strings, booleans; None as NaN among numbers) are one
    coordinate :func:`dimension_name` ``(name)``.  List values (``sizes.values``,
    ``mixture.fractions``) are the coordinate ``<var>_values`` over ``dim`` and
    ``<var>_item`` (more dimensions ``<var>_item1`` ... for lists of lists),
    shorter lists padded with NaN; values that are no lists of numbers
    (``mixture.layers``) are their JSON text there.  A list-valued name with a
    dimension of its own (``own_dimension``, a product sweep) also has the
    coordinate ``<var>``: the index ``0 ... n-1`` of its values.  Each
    coordinate's ``key`` attribute is the dotted ``name``.
    """
    var = dimension_name(name)
    attrs = {"key": name}
    if not any(isinstance(v, (list, tuple, dict)) for v in values):
        if all(_is_number(v) or v is None for v in values) and any(v is not None for v in values):
            array = np.array([math.nan if v is None else v for v in values])
        elif all(isinstance(v, (bool, np.bool_)) for v in values):
            array = np.array(values, dtype=bool)
        else:
            array = np.array([label(v) for v in values], dtype=object)
        return {var: (dim, array, attrs)}
    arrays = [_numeric_array(v) for v in values]
    if all(a is not None for a in arrays) and len({a.ndim for a in arrays}) == 1 and arrays[0].ndim > 0:
        shape = tuple(max(a.shape[d] for a in arrays) for d in range(arrays[0].ndim))
        table = np.full((len(values), *shape), math.nan)
        for k, a in enumerate(arrays):
            table[(k, *(slice(0, n) for n in a.shape))] = a
        items = tuple(f"{var}_item" + (str(d) if d else "") for d in range(len(shape)))
        out = {f"{var}_values": ((dim, *items), table, {**attrs, "comment": "shorter lists padded with NaN"})}
    else:
        out = {f"{var}_values": (dim, np.array([json.dumps(v) for v in values], dtype=object),
                                 {**attrs, "comment": "each value as JSON text"})}
    if own_dimension:
        out = {var: (dim, np.arange(len(values)), {**attrs, "comment": f"index of the value in {var}_values"}),
               **out}
    return out


@dataclass(frozen=True)
class Point:
    """One run of a sweep: its position, the scene it solves and how.

    ``index`` is its position in the grid (one entry per swept dimension; one
    entry in all for a zipped sweep).  ``scene_toml`` carries the scene so that
    the point can travel to a worker process; ``key`` identifies the point's
    work for the on-disk store.
    """

    index: tuple[int, ...]
    values: tuple
    scene_toml: str
    method: str
    solve: tuple

    @property
    def settings(self) -> dict:
        return dict(self.solve)

    @property
    def key(self) -> str:
        return json.dumps({"scene": self.scene_toml, "method": self.method, "solve": self.solve},
                          sort_keys=True, default=str)


def expand(scene: Scene, vary: dict, *, method: str, solve: dict, zipped: bool = False):
    """The points of ``vary`` over ``scene`` (product, or zipped lists), validated before any work.

    Returns ``(names, axes, points)``: the swept names, their value lists, and
    the :class:`Point` list in C order of the grid.
    """
    if not isinstance(vary, dict) or not vary:
        raise ValueError("vary: must map at least one scene key or solve setting to a list of values")
    names = list(vary)
    axes = []
    for name in names:
        values = vary[name]
        if isinstance(values, (str, bytes)) or not hasattr(values, "__iter__"):
            raise ValueError(f"{name}: the values to sweep must be a list, got {values!r}")
        values = list(values)
        if not values:
            raise ValueError(f"{name}: give at least one value to sweep")
        classify(name)
        axes.append(values)
    if zipped:
        lengths = {len(v) for v in axes}
        if len(lengths) != 1:
            raise ValueError(f"vary: zipped lists must have equal lengths, got {[len(v) for v in axes]}")
        combos = [((k,), tuple(v[k] for v in axes)) for k in range(len(axes[0]))]
    else:
        combos = [(idx, tuple(axes[d][i] for d, i in enumerate(idx)))
                  for idx in itertools.product(*(range(len(v)) for v in axes))]
    points = []
    for index, values in combos:
        overrides = {n: v for n, v in zip(names, values, strict=True) if classify(n) == "scene"}
        settings = {**solve, **{n: v for n, v in zip(names, values, strict=True) if classify(n) == "solve"}}
        settings = {k: v for k, v in settings.items() if v is not None}  # None: not set for this point
        point_method = settings.pop("method", method)
        get_integrator(point_method)
        point_scene = scene.override(overrides) if overrides else scene
        points.append(Point(index=index, values=values, scene_toml=point_scene.to_toml(), method=point_method,
                            solve=tuple(sorted(settings.items(), key=lambda kv: kv[0]))))
    return names, axes, points
