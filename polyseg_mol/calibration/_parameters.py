"""Scene parameters a derivative or a fit can be taken with respect to, and their tangents.

A parameter is named as in a scene: ``"C"``, ``"D"``, ``"sizes[j]"`` (a
discrete size), ``"s_min"`` or ``"s_max"`` (the ends of continuous bins),
``"fractions[j]"`` (a volume fraction of a ``fractions`` mixture) and
``"density[j]"`` (a class's intrinsic density, when the densities differ);
the dotted scene keys (``"physics.C"``, ``"sizes.values[0]"``, ...) name the
same.  :func:`problem_of` turns a scene and such names into a
:class:`Problem`: the model the compiled programs trace (with every term a
named parameter needs, even where its value is zero), its parameters, the
initial state, and for each parameter the tangent of both.  The tangents are
exact: every model number is affine in ``C``, ``D``, a size or a density, and
the initial state is ``c / w`` per class.

Changing ``fractions[j]`` rescales the other fractions in proportion, so that
they still sum to 1: ``f_k -> f_k (1 - f_j') / (1 - f_j)``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from ..errors import SceneError
from ..model._mixture import initial_phi
from ..model._model import Model
from ..problem._scene import Scene

ALIASES = {"physics.C": "C", "physics.D": "D", "sizes.values": "sizes", "mixture.fractions": "fractions",
           "physics.density": "density", "sizes.s_min": "s_min", "sizes.s_max": "s_max"}
SCALARS = ("C", "D", "s_min", "s_max")
INDEXED = ("sizes", "fractions", "density")
_NAME = re.compile(r"^([A-Za-z_.]+)(?:\[(\d+)\])?$")


@dataclass(frozen=True)
class Parameter:
    """One named scene parameter: ``field`` (``"C"``, ``"sizes"``, ...) and, for a sequence, ``index``."""

    field: str
    index: int | None = None

    @property
    def name(self) -> str:
        return self.field if self.index is None else f"{self.field}[{self.index}]"

    @property
    def lower(self) -> float:
        """The smallest value the parameter may take (fits keep to it)."""
        return 0.0

    @property
    def upper(self) -> float:
        """The largest value the parameter may take."""
        return 1.0 if self.field in ("sizes", "fractions", "s_min", "s_max") else np.inf

    def value(self, scene: Scene) -> float:
        raw = getattr(scene, self.field)
        return float(raw if self.index is None else raw[self.index])


def parse(scene: Scene, names) -> tuple[Parameter, ...]:
    """The parameters ``names`` (a string, or a sequence of them) name in ``scene``.

    Raises
    ------
    ValueError
        If a name is not a parameter, does not apply to the scene (``sizes[j]``
        of continuous bins, ``fractions[j]`` without a ``fractions`` mixture,
        ``density[j]`` without differing densities, an index out of range), or
        is given twice.
    """
    if isinstance(names, str):
        names = [n.strip() for n in names.split(",")]
    names = list(names)
    if not names:
        raise ValueError("params: name at least one parameter")
    params = tuple(_parse_one(scene, name) for name in names)
    seen = [p.name for p in params]
    twice = sorted({n for n in seen if seen.count(n) > 1})
    if twice:
        raise ValueError(f"params: {twice[0]!r} is named twice")
    return params


def _parse_one(scene: Scene, name) -> Parameter:
    allowed = ("params: one of C, D, s_min, s_max (continuous bins), sizes[j] (discrete sizes), "
               "fractions[j] (a fractions mixture), density[j] (differing densities)")
    match = _NAME.match(name) if isinstance(name, str) else None
    if match is None:
        raise ValueError(f"{allowed}; got {name!r}")
    field, index = ALIASES.get(match[1], match[1]), match[2]
    if field in SCALARS and index is None:
        if field in ("s_min", "s_max") and scene.sizes is not None:
            raise ValueError(f"params: {name!r} needs continuous size bins; this scene has discrete sizes "
                             "(name sizes[j])")
        if field in ("s_min", "s_max") and scene.mixture == "array":
            raise ValueError(f"params: {name!r}: an array mixture's phi does not follow its bins; give a "
                             "uniform, fractions or layered mixture")
        return Parameter(field)
    if field not in INDEXED or index is None:
        raise ValueError(f"{allowed}; got {name!r}")
    values = getattr(scene, field)
    if field == "sizes" and values is None:
        raise ValueError(f"params: {name!r} needs discrete sizes; this scene has continuous bins "
                         "(name s_min or s_max)")
    if field == "fractions" and (scene.mixture != "fractions" or values is None):
        raise ValueError(f"params: {name!r} needs a fractions mixture; this scene's is {scene.mixture!r}")
    if field == "density" and (values is None or len(set(values)) == 1):
        raise ValueError(f"params: {name!r}: the scene's densities are all equal, so it has no density term; "
                         "give the classes distinct densities")
    index = int(index)
    if index >= len(values):
        raise ValueError(f"params: {name!r}: index out of range; the scene has {len(values)} {field}")
    return Parameter(field, index)


def with_values(scene: Scene, params, values) -> Scene:
    """``scene`` with each parameter set to its value (validated by the scene)."""
    changes: dict = {}
    for p, v in zip(params, values, strict=True):
        v = float(v)
        if p.index is None:
            changes[p.field] = v
            continue
        seq = list(changes.get(p.field, getattr(scene, p.field)))
        if p.field == "fractions":
            rest = 1.0 - seq[p.index]
            scale = (1.0 - v) / rest if rest > 0 else 0.0
            seq = [v if k == p.index else f * scale for k, f in enumerate(seq)]
        else:
            seq[p.index] = v
        changes[p.field] = tuple(seq)
    try:
        return scene.replace(**changes)
    except SceneError as exc:
        shown = {p.name: float(v) for p, v in zip(params, values, strict=True)}
        raise ValueError(f"params: the values {shown} give no valid scene: {exc}") from None


@dataclass(frozen=True)
class Problem:
    """What the differentiated programs need for one scene and its named parameters.

    Attributes
    ----------
    scene : Scene
    params : tuple of Parameter
    model : Model
        The scene's model, with the terms of every named parameter present:
        a diffusion term when ``D`` is named, a segregation term when ``C`` is.
    p : dict
        The model's :meth:`~polyseg_mol.model._model.Model.parameters` at the scene's values.
    y0 : ndarray, shape (nz * ns,)
        The initial state, flat.
    dp : tuple of dict
        Per parameter, the tangent of ``p`` (the same tree).
    dy0 : ndarray, shape (P, nz * ns)
        Per parameter, the tangent of ``y0``.
    """

    scene: Scene
    params: tuple[Parameter, ...]
    model: Model
    p: dict
    y0: np.ndarray
    dp: tuple
    dy0: np.ndarray

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.params)

    def sizes_tangent(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """``(ds, dw)`` of parameter ``k``: the tangents of the class sizes and weights."""
        return np.asarray(self.dp[k]["s"]), np.asarray(self.dp[k]["w"])


def _placeholder(scene: Scene, params) -> Scene:
    """The scene with a positive ``C`` or ``D`` where a named one is zero, so that its model has the term."""
    names = {p.field for p in params}
    changes = {f: 1.0 for f in ("C", "D") if f in names and getattr(scene, f) == 0}
    return scene.replace(**changes) if changes else scene


def _zeros_like(tree):
    return {"s": np.zeros_like(tree["s"]), "w": np.zeros_like(tree["w"]),
            "terms": tuple({k: np.zeros_like(v) for k, v in t.items()} for t in tree["terms"])}


def _term_leaf(tree, key):
    """The term dict of ``tree`` holding ``key`` (``"C"``, ``"D"``, ``"rho"``)."""
    for t in tree["terms"]:
        if key in t:
            return t
    raise ValueError(f"params: the model has no parameter {key!r}")  # ruled out by parse and _placeholder


def problem_of(scene: Scene, params) -> Problem:
    """The :class:`Problem` of ``scene`` and the parameters ``params`` (names or :class:`Parameter`)."""
    if not (params and all(isinstance(p, Parameter) for p in params)):
        params = parse(scene, params)
    if scene.manufactured is not None:
        raise ValueError("scene: a manufactured scene's forcing is fixed by its parameters; "
                         "derivatives need a scene without verification.manufactured")
    model = Model.from_scene(_placeholder(scene, params))
    p = model.parameters()
    p = {"s": np.array(p["s"]), "w": np.array(p["w"]), "terms": tuple(dict(t) for t in p["terms"])}
    for key in ("C", "D"):
        if any(key in t for t in p["terms"]):
            _term_leaf(p, key)[key] = np.float64(getattr(scene, key))
    phi0 = initial_phi(scene)
    nz, ns = phi0.shape
    dps, dy0 = [], np.zeros((len(params), nz * ns))
    for k, par in enumerate(params):
        dp = _zeros_like(p)
        if par.field in ("C", "D"):
            _term_leaf(dp, par.field)[par.field] = np.float64(1.0)
        elif par.field == "sizes":
            dp["s"][par.index] = 1.0
        elif par.field == "density":
            _term_leaf(dp, "rho")["rho"][par.index] = 1.0
        elif par.field in ("s_min", "s_max"):
            centre = (np.arange(ns) + 0.5) / ns
            sign = -1.0 if par.field == "s_min" else 1.0
            dp["w"][:] = sign / ns
            dp["s"][:] = 1.0 - centre if par.field == "s_min" else centre
            dy0[k] = (-phi0 * (dp["w"] / p["w"])).reshape(-1)  # every initial row is c / w, w equal bins
        elif par.field == "fractions":
            f = np.asarray(scene.fractions, dtype=float)
            rest = 1.0 - f[par.index]
            df = -f / rest if rest > 0 else np.zeros_like(f)
            df[par.index] = 1.0
            dy0[k] = np.tile(df / p["w"], (nz, 1)).reshape(-1)
        dps.append(dp)
    return Problem(scene=scene, params=tuple(params), model=model, p=p, y0=phi0.reshape(-1),
                   dp=tuple(dps), dy0=dy0)
