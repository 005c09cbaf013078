"""Error norms of finite-volume states over z and s (the definitions: :mod:`polyseg_mol.exact`)."""

from __future__ import annotations

import numpy as np

#: the error norms, in the order :func:`field_norms` returns them
NORMS = ("l1", "l2", "max")


def check_norm(norm: str) -> str:
    """``norm`` if it names one of :data:`NORMS`; else a ``ValueError`` listing them."""
    if norm not in NORMS:
        raise ValueError(f"norm: one of {', '.join(NORMS)}, got {norm!r}")
    return norm


def largest_norm(e, weights, dz, norm: str) -> float:
    """The largest ``norm`` (one of :data:`NORMS`) of errors ``e`` (..., nz, ns) over their leading axes."""
    return float(np.max(field_norms(e, weights, dz)[NORMS.index(norm)]))


def field_norms(e, weights, dz):
    """``(L1, L2, max)`` of errors ``e`` (..., nz, ns) over their last two axes (see the module docstring)."""
    e = np.asarray(e, dtype=float)
    l1 = np.sum(np.abs(e) * weights, axis=(-2, -1)) * dz
    l2 = np.sqrt(np.sum(e**2 * weights, axis=(-2, -1)) * dz)
    return l1, l2, np.max(np.abs(e), axis=(-2, -1))
