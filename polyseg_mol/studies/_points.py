"""The points of a sweep: which swept names change the scene and which the solve, and their grid.

A swept name is a scene key (dotted, ``"physics.C"``, or a plain field,
``"C"``; ``"limiter"`` is ``numerics.limiter``) or a solve setting:
``method``, ``rtol``, ``atol``, ``steady_tol`` or an option of the method
(``cfl``, ``max_steps``, ``backend``, ...).  Values are numbers, strings,
booleans or lists (e.g. ``sizes.values``); a solve setting of None is left
unset for that point (zipped lists can mix methods that take rtol or cfl).
"""

from __future__ import annotations

import itertools
import json
from dataclasses import dataclass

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
