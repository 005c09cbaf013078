"""Scene field names (dotted TOML paths) and the validators that name them in errors."""

from __future__ import annotations

import math

import numpy as np

from ..errors import SceneError

# field name -> (TOML section, TOML key); None section = top level.
_PATHS: dict[str, tuple[str | None, str]] = {
    "name": (None, "name"),
    "description": (None, "description"),
    "nz": ("grid", "nz"),
    "s_min": ("sizes", "s_min"),
    "s_max": ("sizes", "s_max"),
    "ns": ("sizes", "ns"),
    "sizes": ("sizes", "values"),
    "mixture": ("mixture", "kind"),
    "fractions": ("mixture", "fractions"),
    "layers": ("mixture", "layers"),
    "phi": ("mixture", "phi"),
    "normalise": ("mixture", "normalise"),
    "C": ("physics", "C"),
    "D": ("physics", "D"),
    "density": ("physics", "density"),
    "theta": ("physics", "theta"),
    "mu_c": ("physics", "mu_c"),
    "k": ("physics", "k"),
    "shear": ("physics", "shear"),
    "terms": ("physics", "terms"),
    "t_end": ("time", "t_end"),
    "outputs": ("time", "outputs"),
    "limiter": ("numerics", "limiter"),
    "flux": ("numerics", "flux"),
    "manufactured": ("verification", "manufactured"),
}
_DOTTED = {f"{sec}.{key}" if sec else key: field for field, (sec, key) in _PATHS.items()}
_BIN_FIELDS = ("s_min", "s_max", "ns")


#: largest values: cells in z (beyond, one field of phi would not fit in memory); the end time (the
#: paper's runs end at t ~ 25; beyond, step counts t_end / dt overflow)
MAXIMA = {"nz": 10**7, "t_end": 1e9}

#: most unknowns ``nz * ns`` a scene may have: a fixed cap, not a share of this machine's memory, so
#: that a scene valid here is valid on every machine (a sweep worker, CI).  One state of 10^7 float64
#: values takes 80 MB; a run holds many (its outputs, the integrator's stages and Jacobian).
MAX_UNKNOWNS = 10**7


class UnknownFieldError(SceneError, TypeError):
    """A scene was given a keyword that is not one of its fields; the message lists the valid ones.

    Both a :class:`~polyseg_mol.SceneError` and, as the dataclass constructor's own error was, a
    ``TypeError``.
    """


def _check_keywords(args, kwargs) -> None:
    """Refuse positional arguments and unknown keywords of ``Scene(...)``, listing the fields."""
    valid = ", ".join(_PATHS)
    if args:
        raise UnknownFieldError(f"Scene takes keyword arguments only, got {len(args)} positional; "
                                f"valid fields are {valid}")
    unknown = sorted(set(kwargs) - set(_PATHS))
    if unknown:
        name = unknown[0]
        field = {key: f for f, (_, key) in _PATHS.items()}.get(name)
        hint = f" ({_dotted(field)} is the field {field})" if field else ""
        raise UnknownFieldError(f"{name}: unknown scene field{hint}; valid fields are {valid}")


def keywords_listed(cls):
    """Class decorator: ``cls(...)`` with a positional argument or an unknown keyword lists the valid fields.

    Wraps the dataclass constructor (its signature stays visible to ``inspect`` and ``help``); the
    check runs once per construction, before any field is validated.
    """
    import functools

    init = cls.__init__

    @functools.wraps(init)
    def __init__(self, *args, **kwargs):
        _check_keywords(args, kwargs)
        init(self, *args, **kwargs)

    cls.__init__ = __init__
    return cls


def _check_size(nz: int, ns: int, discrete: bool) -> None:
    """Refuse a grid of more than :data:`MAX_UNKNOWNS` unknowns before anything is allocated."""
    unknowns = nz * ns
    if unknowns > MAX_UNKNOWNS:
        prefix, what = ("grid.nz x len(sizes.values)", f"{ns} sizes.values") if discrete else \
            ("grid.nz x sizes.ns", f"sizes.ns = {ns}")
        size, unit = float(unknowns * 8), "B"
        for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"):
            if size < 1024 or unit == "EiB":
                break
            size /= 1024
        raise SceneError(f"{prefix}: grid.nz = {nz} cells times {what} is {unknowns:.3g} unknowns; "
                         f"one state of phi would need {size:.3g} {unit} (float64); at most {MAX_UNKNOWNS:.0e} "
                         "unknowns are allowed: lower grid.nz or sizes.ns")


def _dotted(field: str) -> str:
    sec, key = _PATHS[field]
    return f"{sec}.{key}" if sec else key


def _fail(field: str, message: str) -> SceneError:
    return SceneError(f"{_dotted(field)}: {message}")


def _number(field, value, *, positive=False, nonneg=False, allow_none=False):
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise _fail(field, f"must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise _fail(field, f"must be finite, got {value!r}")
    if positive and value <= 0:
        raise _fail(field, f"must be > 0, got {value!r}")
    if nonneg and value < 0:
        raise _fail(field, f"must be >= 0, got {value!r}")
    if value > MAXIMA.get(field, math.inf):
        raise _fail(field, f"must be <= {MAXIMA[field]:g}, got {value!r}")
    return value


def _integer(field, value, minimum, allow_none=False):
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise _fail(field, f"must be an integer, got {value!r}")
    maximum = MAXIMA.get(field)
    if value < minimum or (maximum is not None and value > maximum):
        bounds = f">= {minimum}" if maximum is None else f"in [{minimum}, {maximum:.0e}]"
        raise _fail(field, f"must be an integer {bounds}, got {value!r}")
    return int(value)


def _mapping(what, value):
    """``value`` if it is a mapping, else a SceneError naming ``what``."""
    from collections.abc import Mapping

    if not isinstance(value, Mapping):
        raise SceneError(f"{what}: expected a mapping, got {type(value).__name__}")
    return value


def _numbers(field, value, allow_none=True, **kw):
    if value is None and allow_none:
        return None
    if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
        raise _fail(field, f"must be a list of numbers, got {value!r}")
    return tuple(_number(field, v, **kw) for v in value)


def _choice(field, value, allowed):
    if value not in allowed:
        raise _fail(field, f"unknown value {value!r}; choose one of {', '.join(allowed)}")
    return value


def _toml_value(field: str, value):
    """A validated field's value as TOML holds it (lists for tuples, tables for layers and terms)."""
    if field == "layers":
        return [lay.to_dict() for lay in value]
    if field == "phi":
        return [list(row) for row in value]
    if field == "terms":
        return {name: dict(params) for name, params in value}
    return list(value) if isinstance(value, tuple) else value
