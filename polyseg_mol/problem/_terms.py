"""The scene's slot for extra terms, ``[physics.terms.<name>]``: validated against the table of terms."""

from __future__ import annotations

import math

import numpy as np

from ..errors import SceneError
from ..model._term import slot_term
from ._fields import _fail


def _extra_terms(value) -> tuple:
    """``physics.terms`` as ``((name, ((parameter, value), ...)), ...)``, both levels sorted by name.

    Takes a mapping ``{name: {parameter: number}}`` (the TOML tables
    ``[physics.terms.<name>]``) or that normalised form.  Each name must be a
    registered term that a scene switches on, with exactly the parameters it
    declares (:attr:`~polyseg_mol.model._term.Term.parameter_names`).
    """
    from collections.abc import Mapping

    if value is None:
        return ()
    if not isinstance(value, Mapping):
        try:
            value = {name: dict(params) for name, params in value}
        except (TypeError, ValueError):
            raise _fail("terms", "must be a table of tables, [physics.terms.<name>] with number-valued "
                        f"parameters, got {value!r}") from None
    out = []
    for name, params in value.items():
        try:
            cls = slot_term(name)
        except ValueError as exc:
            raise SceneError(str(exc)) from None
        if isinstance(params, (str, bytes)) or not isinstance(params, Mapping):
            raise SceneError(f"physics.terms.{name}: must be a table of number-valued parameters, got {params!r}")
        declared = set(cls.parameter_names)
        if set(params) != declared:
            raise SceneError(f"physics.terms.{name}: takes the parameters {', '.join(sorted(declared)) or 'none'}, "
                             f"got {', '.join(sorted(map(str, params))) or 'none'}")
        numbers = []
        for key in sorted(params):
            number = params[key]
            if isinstance(number, bool) or not isinstance(number, (int, float, np.integer, np.floating)) \
                    or not math.isfinite(number):
                raise SceneError(f"physics.terms.{name}.{key}: must be a finite number, got {number!r}")
            numbers.append((key, float(number)))
        out.append((name, tuple(numbers)))
    return tuple(sorted(out))
