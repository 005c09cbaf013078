"""Scenes: frozen, validated descriptions of one segregation problem.

A scene says which grid, grainsizes, initial mixture, physics and output times
a run uses.  It reads from and writes to TOML (schema in ``docs/scenes.md``);
every field has a dotted name ``section.key`` (e.g. ``physics.C``) used by
TOML files, overrides and error messages.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import SceneError
from ..model._limiters import LIMITERS
from ..model._shear import PROFILES
from ._composition import MIXTURES, Layer, composition, replace_changes
from ._display import abbreviated, html_summary, number, text_summary
from ._fields import (
    _BIN_FIELDS,
    _DOTTED,
    _PATHS,
    _check_size,
    _choice,
    _fail,
    _integer,
    _mapping,
    _number,
    _numbers,
    _toml_value,
    keywords_listed,
)
from ._terms import _extra_terms
from ._toml import read_toml

FLUXES = ("consistent", "paper")

@keywords_listed
@dataclass(frozen=True, kw_only=True)
class Scene:
    """A frozen, validated segregation problem (paper eq. 3.2 on a (z, s) grid).

    Parameters
    ----------
    name, description : str
        Labels carried into results and files.
    nz : int
        Number of finite-volume cells in ``z`` (``grid.nz``, 3 ... 10^7); the unknowns ``nz * ns`` are at
        most 10^7 too, a fixed cap checked before anything is allocated.
    s_min, s_max, ns : float, float, int
        Continuous grainsize bins: ``ns`` equal bins on ``[s_min, s_max]``
        (``sizes.*``).  Give these *or* ``sizes``.
    sizes : sequence of float
        Discrete grainsizes, strictly increasing in (0, 1] (``sizes.values``):
        a bimixture (paper eq. 4.3) or multicomponent mixture (eq. 4.5).
    mixture : {"uniform", "fractions", "layered", "array"}, optional
        Initial condition (``mixture.kind``): uniform by volume over the size
        classes; the same volume ``fractions`` in every cell; horizontal
        ``layers``; or a user array ``phi`` of shape ``(nz, ns)``.  Not given,
        it is the kind that reads the one composition field given, else
        uniform; a composition field the kind does not read is refused.
    fractions : sequence of float
        Volume fraction of each size class (sums to 1).
    layers : sequence of Layer or dict
        Layers from the base up, the last with ``top = 1``.
    phi : array_like, shape (nz, ns)
        Initial ``phi`` for ``mixture = "array"`` (a density in s: the volume
        fraction of class j is ``phi[:, j] * w_j``).
    normalise : bool
        Rescale each cell of the initial condition to the partition of unity
        instead of rejecting sums that miss 1 by more than 1e-12.
    C, D : float
        Segregation rate and diffusion coefficient (>= 0).
    density : sequence of float, optional
        Intrinsic density ``rho*`` per size class (> 0); omitted or all equal
        means no buoyancy term.
    theta, mu_c, k : float, optional
        Slope angle in degrees, friction coefficient and rheology constant of
        eq. 2.19, used only for the shear rate and velocity; all three or none.
    shear : str
        Registered shear-rate profile (``physics.shear``): ``"bagnold"``, ``K sqrt(1 - z) / sbar`` (eq. 2.20,
        default), or ``"uniform"``, a uniform ``K``; it scales the segregation velocity as ``gammadot / K``.
    terms : mapping of str to mapping of str to float
        Extra registered terms with their parameters (``[physics.terms.<name>]``); default none.
    t_end : float
        End of the run, in (0, 1e9].
    outputs : sequence of float, optional
        Output times in [0, t_end], increasing; default 51 equally spaced.
    limiter : str
        Flux limiter name (``numerics.limiter``), default ``"superbee"``.
    flux : {"consistent", "paper"}
        Face flux: ``consistent`` keeps the partition of unity to round-off;
        ``paper`` upwinds each size on its own as in the paper's scheme.
    manufactured : str, optional
        A manufactured solution of :mod:`polyseg_mol.exact`
        (``verification.manufactured``): the run starts from it and carries
        the source and wall fluxes that make it exact; ``mixture`` is left unset.
    """

    name: str = "scene"
    description: str = ""
    nz: int = 20
    s_min: float | None = None
    s_max: float | None = None
    ns: int | None = None
    sizes: tuple[float, ...] | None = None
    mixture: str | None = None
    fractions: tuple[float, ...] | None = None
    layers: tuple[Layer, ...] | None = None
    phi: tuple[tuple[float, ...], ...] | None = None
    normalise: bool = False
    C: float = 0.2
    D: float = 0.007
    density: tuple[float, ...] | None = None
    theta: float | None = None
    mu_c: float | None = None
    k: float | None = None
    shear: str = "bagnold"
    terms: tuple = ()
    t_end: float = 25.0
    outputs: tuple[float, ...] | None = None
    limiter: str = "superbee"
    flux: str = "consistent"
    manufactured: str | None = None

    def __post_init__(self):
        set_ = lambda f, v: object.__setattr__(self, f, v)  # noqa: E731
        for f in ("name", "description"):
            if not isinstance(getattr(self, f), str):
                raise _fail(f, f"must be a string, got {getattr(self, f)!r}")
        set_("nz", _integer("nz", self.nz, 3))
        self._validate_sizes(set_)
        ns = self.n_sizes
        _check_size(self.nz, ns, self.sizes is not None)
        if self.mixture is not None:
            _choice("mixture", self.mixture, MIXTURES)
        if not isinstance(self.normalise, bool):
            raise _fail("normalise", f"must be true or false, got {self.normalise!r}")
        for field, value in composition(self, self.nz, ns).items():
            set_(field, value)
        set_("C", _number("C", self.C, nonneg=True))
        set_("D", _number("D", self.D, nonneg=True))
        dens = _numbers("density", self.density, positive=True)
        if dens is not None and len(dens) != ns:
            raise _fail("density", f"needs one value per size class ({ns}), got {len(dens)}")
        set_("density", dens)
        self._validate_rheology(set_)
        set_("shear", _choice("shear", self.shear, tuple(PROFILES)))
        set_("terms", _extra_terms(self.terms))
        set_("t_end", _number("t_end", self.t_end, positive=True))
        out = _numbers("outputs", self.outputs, nonneg=True)
        if out is not None:
            if len(out) == 0:
                raise _fail("outputs", "must hold at least one time")
            if any(b <= a for a, b in zip(out, out[1:], strict=False)):
                raise _fail("outputs", "must be strictly increasing")
            if out[-1] > self.t_end:
                raise _fail("outputs", f"times must lie in [0, t_end = {self.t_end}], got {out[-1]}")
        set_("outputs", out)
        set_("limiter", _choice("limiter", self.limiter, tuple(LIMITERS)))
        set_("flux", _choice("flux", self.flux, FLUXES))
        if self.manufactured is not None:
            from ..model._forcing import SOLUTIONS

            set_("manufactured", _choice("manufactured", self.manufactured, tuple(SOLUTIONS)))
            if self.mixture != "uniform":
                raise _fail("mixture", "a manufactured scene starts from its solution; leave the [mixture] table unset")
        # Build the initial condition once so that a bad mixture fails here.
        from ..model._mixture import initial_phi

        initial_phi(self)

    # -- validation helpers -------------------------------------------------
    def _validate_sizes(self, set_):
        bins = [getattr(self, f) for f in _BIN_FIELDS]
        if self.sizes is not None:
            if any(b is not None for b in bins):
                raise _fail("sizes", "give either sizes.values or sizes.s_min/s_max/ns, not both")
            vals = _numbers("sizes", self.sizes)
            if len(vals) == 0:
                raise _fail("sizes", "must hold at least one size")
            if any(v <= 0 or v > 1 for v in vals):
                raise _fail("sizes", f"sizes must lie in (0, 1], got {list(vals)}")
            if any(b <= a for a, b in zip(vals, vals[1:], strict=False)):
                raise _fail("sizes", f"sizes must be strictly increasing, got {list(vals)}")
            set_("sizes", vals)
            return
        if any(b is None for b in bins):
            raise _fail("sizes", "give sizes.values or all of sizes.s_min, sizes.s_max, sizes.ns")
        s_min = _number("s_min", self.s_min)
        s_max = _number("s_max", self.s_max)
        if not (0 < s_min < s_max <= 1):
            raise _fail("s_min", f"need 0 < s_min < s_max <= 1, got s_min={s_min}, s_max={s_max}")
        set_("s_min", s_min)
        set_("s_max", s_max)
        set_("ns", _integer("ns", self.ns, 1))

    def _validate_rheology(self, set_):
        given = [f for f in ("theta", "mu_c", "k") if getattr(self, f) is not None]
        if not given:
            return
        if len(given) != 3:
            missing = [f for f in ("theta", "mu_c", "k") if f not in given]
            raise _fail(missing[0], "physics.theta, physics.mu_c and physics.k go together; give all three or none")
        theta = _number("theta", self.theta, positive=True)
        if theta >= 90:
            raise _fail("theta", f"slope angle in degrees must lie in (0, 90), got {theta}")
        mu_c = _number("mu_c", self.mu_c, nonneg=True)
        k = _number("k", self.k, positive=True)
        if math.tan(math.radians(theta)) <= mu_c:
            raise _fail("mu_c", f"the flow needs tan(theta) > mu_c, got tan({theta} deg) = "
                        f"{math.tan(math.radians(theta)):.4g} <= {mu_c}")
        set_("theta", theta)
        set_("mu_c", mu_c)
        set_("k", k)

    # -- derived quantities -------------------------------------------------
    @property
    def n_sizes(self) -> int:
        """Number of size classes."""
        return len(self.sizes) if self.sizes is not None else self.ns

    @property
    def output_times(self) -> np.ndarray:
        """The output times, default 51 equally spaced in [0, t_end]."""
        if self.outputs is None:
            return np.linspace(0.0, self.t_end, 51)
        return np.asarray(self.outputs, dtype=float)

    # -- display ------------------------------------------------------------
    def _summary(self) -> list[tuple[str, str]]:
        """The rows of :meth:`__repr__` and :meth:`_repr_html_`."""
        if self.sizes is not None:
            sizes = f"sizes {abbreviated(self.sizes)}"
        else:
            sizes = f"{self.ns} bins on [{number(self.s_min)}, {number(self.s_max)}]"
        mixture = self.mixture
        if self.manufactured is not None:
            mixture = f"manufactured solution {self.manufactured}"
        elif self.layers is not None:
            mixture += f" ({len(self.layers)} layer{'s' if len(self.layers) != 1 else ''})"
        physics = f"C {number(self.C)}, D {number(self.D)}, shear {self.shear}"
        if self.density is not None:
            physics += f", density {abbreviated(self.density)}"
        if self.terms:
            physics += f", terms {', '.join(name for name, _ in self.terms)}"
        outputs = self.output_times
        return [("grid", f"nz {self.nz} x ns {self.n_sizes}; {sizes}"), ("mixture", mixture), ("physics", physics),
                ("time", f"t_end {number(self.t_end)}, {len(outputs)} outputs ({abbreviated(outputs)})"),
                ("numerics", f"limiter {self.limiter}, flux {self.flux}")]

    def __repr__(self) -> str:
        """A few lines: name, grid, sizes, mixture kind, physics, end time and outputs, numerics."""
        return text_summary(f"Scene {self.name!r}", self._summary())

    def _repr_html_(self) -> str:
        """The summary of :meth:`__repr__` as a small HTML table, for notebooks."""
        return html_summary(f"Scene {self.name!r}", self._summary())

    # -- construction -------------------------------------------------------
    def replace(self, **changes) -> Scene:
        """Return a copy with fields changed (and validated).

        Giving ``sizes`` clears ``s_min``, ``s_max`` and ``ns`` and vice versa,
        so a sweep can switch between bins and discrete sizes; likewise giving one of ``fractions``,
        ``layers`` or ``phi`` without ``mixture`` sets the kind that reads it, and giving ``mixture``
        clears the composition fields it does not read.  A ``t_end``
        below some output times (``outputs`` not given) drops them and ends the outputs at ``t_end``.
        """
        unknown = set(changes) - set(_PATHS)
        if unknown:
            name = sorted(unknown)[0]
            raise SceneError(f"{name}: unknown scene field; valid fields are {', '.join(_PATHS)}")
        if "sizes" in changes and changes["sizes"] is not None:
            changes = {**{f: None for f in _BIN_FIELDS}, **changes}
        elif any(changes.get(f) is not None for f in _BIN_FIELDS):
            changes = {"sizes": None, **changes}
            for f in _BIN_FIELDS:
                changes.setdefault(f, getattr(self, f))
        changes = replace_changes(changes)
        t_end = changes.get("t_end")
        if isinstance(t_end, (int, float)) and "outputs" not in changes and self.outputs is not None:
            if self.outputs[-1] > t_end:
                changes["outputs"] = (*(t for t in self.outputs if t < t_end), float(t_end))
        return dataclasses.replace(self, **changes)

    def override(self, overrides: Mapping[str, Any]) -> Scene:
        """Return a copy with dotted overrides applied, e.g. ``{"physics.C": 0.5}``.

        Keys are dotted TOML names (``section.key``) or plain field names.
        """
        changes = {}
        for key, value in _mapping("overrides", overrides).items():
            field = _DOTTED.get(key, key if key in _PATHS else None)
            if field is None:
                raise SceneError(f"{key}: unknown scene key; valid keys are {', '.join(_DOTTED)}")
            changes[field] = value
        return self.replace(**changes)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Scene:
        """Build a scene from a nested mapping with the TOML layout."""
        kwargs = {}
        lookup = {(sec, key): field for field, (sec, key) in _PATHS.items()}
        for sec, body in _mapping("scene", data).items():
            if (None, sec) in lookup:
                kwargs[lookup[(None, sec)]] = body
                continue
            if not isinstance(body, Mapping):
                known = sec in {s for s, _ in lookup if s is not None}
                raise SceneError(f"{sec}: must be a table" if known else f"{sec}: unknown top-level key or not a "
                                 "table; sections are grid, sizes, mixture, physics, time, numerics, verification")
            for key, value in body.items():
                field = lookup.get((sec, key))
                if field is None:
                    raise SceneError(f"{sec}.{key}: unknown scene key; valid keys are {', '.join(_DOTTED)}")
                kwargs[field] = value
        return cls(**kwargs)

    @classmethod
    def from_toml(cls, path) -> Scene:
        """Read a scene from a UTF-8 TOML file (schema in ``docs/scenes.md``); a leading byte-order mark is skipped."""
        data = read_toml(path)
        return cls.from_dict(data)

    @classmethod
    def builtin(cls, name: str) -> Scene:
        """Return a built-in scene by name (see :func:`builtin_scenes`)."""
        names = builtin_scenes()
        if name not in names:
            raise SceneError(f"unknown built-in scene {name!r}; choose one of {', '.join(names)}")
        import tomllib

        return cls.from_dict(tomllib.loads(_scene_files()[name].read_text()))

    def to_dict(self) -> dict:
        """The scene as a nested mapping with the TOML layout (unset fields omitted)."""
        out: dict[str, Any] = {}
        for field, (sec, key) in _PATHS.items():
            value = getattr(self, field)
            if value is None or (field == "terms" and not value):
                continue
            value = _toml_value(field, value)
            if sec is None:
                out[key] = value
            else:
                out.setdefault(sec, {})[key] = value
        return out

    def to_toml(self, path=None) -> str:
        """Write the scene as TOML; return the text.  ``path=None`` only returns it."""
        import tomli_w

        text = tomli_w.dumps(self.to_dict())
        if path is not None:
            with open(path, "w") as fh:
                fh.write(text)
        return text


def builtin_scenes() -> list[str]:
    """Names of the built-in scenes."""
    return sorted(_scene_files())


def _scene_files() -> dict:
    from importlib import resources

    files = resources.files("polyseg_mol.problem.scenes").iterdir()
    return {f.name[:-5]: f for f in files if f.name.endswith(".toml")}
