"""The scene's ``[mixture]`` table: which initial mixture, and the one composition field it reads.

``mixture.kind`` names the initial condition and each kind but ``uniform`` reads exactly one
composition field (``fractions``, ``layers`` or ``phi``).  A scene that gives one composition
field and no kind gets the kind that reads it; a composition field the kind does not read is
refused, never ignored, so that no run starts from a mixture other than the one written down.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._fields import _choice, _dotted, _fail, _number, _numbers

MIXTURES = ("uniform", "fractions", "layered", "array")
#: the composition field each kind reads (``uniform`` reads none)
KIND_FIELD = {"fractions": "fractions", "layered": "layers", "array": "phi"}
FIELD_KIND = {field: kind for kind, field in KIND_FIELD.items()}


@dataclass(frozen=True)
class Layer:
    """One horizontal layer of a layered initial mixture.

    Cells whose centre lies below ``top`` (and above the previous layer's
    ``top``) get this layer's composition: either volume ``fractions`` per
    size class, or ``s_range = (a, b)``, uniform by volume over the classes
    with ``a <= s_j <= b``.
    """

    top: float
    fractions: tuple[float, ...] | None = None
    s_range: tuple[float, float] | None = None

    def to_dict(self) -> dict:
        out: dict[str, Any] = {"top": self.top}
        if self.fractions is not None:
            out["fractions"] = list(self.fractions)
        if self.s_range is not None:
            out["s_range"] = list(self.s_range)
        return out


def mixture_kind(kind, given) -> str:
    """The mixture kind: ``kind`` checked against the composition fields ``given``, or inferred from them.

    ``kind=None`` (not given) means ``"uniform"`` when no composition field is given and the kind
    that reads the one given otherwise; two or more given without a kind, or a field that the given
    kind does not read, is a SceneError naming ``mixture.kind``.
    """
    names = ", ".join(_dotted(f) for f in given)
    if kind is None:
        if len(given) > 1:
            raise _fail("mixture", f"is needed when more than one composition field is given (got {names}); "
                        f"choose one of {', '.join(MIXTURES)}")
        return FIELD_KIND[given[0]] if given else "uniform"
    kind = _choice("mixture", kind, MIXTURES)
    extra = [f for f in given if f != KIND_FIELD.get(kind)]
    if extra:
        wanted = f"reads only {_dotted(KIND_FIELD[kind])}" if kind in KIND_FIELD else "reads no composition field"
        raise _fail("mixture", f"{kind!r} {wanted}, got also {', '.join(_dotted(f) for f in extra)}; drop it or set "
                    f"mixture.kind = {FIELD_KIND[extra[0]]!r}")
    return kind


def composition(scene, nz: int, ns: int) -> dict:
    """The validated ``[mixture]`` fields of ``scene``: kind, fractions, layers and phi."""
    if scene.mixture is not None:
        _choice("mixture", scene.mixture, MIXTURES)
    fr = _numbers("fractions", scene.fractions, nonneg=True)
    if fr is not None and len(fr) != ns:
        raise _fail("fractions", f"needs one value per size class ({ns}), got {len(fr)}")
    phi = None
    if scene.phi is not None:
        try:
            arr = np.asarray(scene.phi, dtype=float)
        except (TypeError, ValueError):
            raise _fail("phi", "must be a numeric array of shape (nz, ns)") from None
        if arr.shape != (nz, ns):
            raise _fail("phi", f"must have shape (nz, ns) = ({nz}, {ns}), got {arr.shape}")
        phi = tuple(map(tuple, arr.tolist()))
    out = {"fractions": fr, "layers": layers(scene.layers, ns), "phi": phi}
    kind = mixture_kind(scene.mixture, [f for f in ("fractions", "layers", "phi") if out[f] is not None])
    if kind in KIND_FIELD and out[KIND_FIELD[kind]] is None:
        raise _fail(KIND_FIELD[kind], f"is required when mixture.kind = {kind!r}")
    return {"mixture": kind, **out}


def replace_changes(changes: dict) -> dict:
    """``changes`` to a scene's fields with the ``[mixture]`` table kept consistent, for ``Scene.replace``.

    Giving a composition field without ``mixture`` lets the kind follow it (the other composition
    fields are cleared); giving ``mixture`` clears the composition fields the new kind does not read;
    ``mixture=None`` asks for the kind to be inferred again.
    Fields named in ``changes`` are kept as given.
    """
    fields = ("fractions", "layers", "phi")
    kind = changes.get("mixture")
    if isinstance(kind, str):
        return {**{f: None for f in fields if f != KIND_FIELD.get(kind)}, **changes}
    if "mixture" not in changes and any(changes.get(f) is not None for f in fields):
        return {"mixture": None, **{f: None for f in fields}, **changes}
    return changes


def layers(value, ns):
    """``mixture.layers`` as a tuple of :class:`Layer`, validated (None if not given)."""
    if value is None:
        return None
    if isinstance(value, (str, bytes, Mapping)) or not hasattr(value, "__iter__"):
        raise _fail("layers", "must be a list of tables with 'top' and 'fractions' or 's_range'")
    out = []
    for item in value:
        if isinstance(item, Layer):
            item = item.to_dict()
        if not isinstance(item, Mapping):
            raise _fail("layers", f"each layer must be a table, got {item!r}")
        extra = set(item) - {"top", "fractions", "s_range"}
        if extra:
            raise _fail("layers", f"unknown layer key(s) {sorted(extra)}; allowed: top, fractions, s_range")
        top = _number("layers", item.get("top"), positive=True)
        fr = _numbers("layers", item.get("fractions"), nonneg=True)
        sr = _numbers("layers", item.get("s_range"))
        if (fr is None) == (sr is None):
            raise _fail("layers", "each layer needs exactly one of 'fractions' or 's_range'")
        if fr is not None and len(fr) != ns:
            raise _fail("layers", f"layer fractions need one value per size class ({ns}), got {len(fr)}")
        if sr is not None and (len(sr) != 2 or sr[1] < sr[0]):
            raise _fail("layers", f"s_range must be [low, high] with low <= high, got {list(sr)}")
        out.append(Layer(top=top, fractions=fr, s_range=sr))
    if not out:
        raise _fail("layers", "must hold at least one layer")
    tops = [lay.top for lay in out]
    if any(b <= a for a, b in zip(tops, tops[1:], strict=False)) or tops[-1] != 1.0:
        raise _fail("layers", f"layer tops must increase from the base and end at 1, got {tops}")
    return tuple(out)
