"""Flux limiters psi(r) behind one name registry.

Each limiter is a pure, element-wise function ``psi(r, xp)`` of the ratio of
consecutive gradients ``r = (phi_i - phi_{i-1}) / (phi_{i+1} - phi_i)``,
written against an array namespace ``xp`` (numpy or jax.numpy) without
in-place writes, so the same code is traced by JAX.  All except ``upwind``
pass through ``psi(1) = 1`` (second order on smooth data) and lie in Sweby's
TVD region ``0 <= psi(r) <= min(2 r, 2)`` for ``r > 0``, ``psi(r) = 0`` for
``r <= 0``.
"""

from __future__ import annotations

from collections.abc import Callable

from ..errors import SceneError

Limiter = Callable[[object, object], object]


def upwind(r, xp):
    """First-order upwind: ``psi = 0``."""
    return xp.zeros_like(r)


def minmod(r, xp):
    """Minmod: ``max(0, min(r, 1))``."""
    return xp.maximum(0.0, xp.minimum(r, 1.0))


def superbee(r, xp):
    """Roe's SuperBee, the paper's limiter: ``max(0, min(2r, 1), min(r, 2))``."""
    return xp.maximum(0.0, xp.maximum(xp.minimum(2.0 * r, 1.0), xp.minimum(r, 2.0)))


def vanleer(r, xp):
    """Van Leer: ``(r + |r|) / (1 + |r|)``."""
    a = xp.abs(r)
    return (r + a) / (1.0 + a)


def mc(r, xp):
    """Monotonised central: ``max(0, min(2r, (1 + r)/2, 2))``."""
    return xp.maximum(0.0, xp.minimum(xp.minimum(2.0 * r, 0.5 * (1.0 + r)), 2.0))


def koren(r, xp):
    """Koren (third order on smooth data): ``max(0, min(2r, (1 + 2r)/3, 2))``."""
    return xp.maximum(0.0, xp.minimum(xp.minimum(2.0 * r, (1.0 + 2.0 * r) / 3.0), 2.0))


def vanalbada(r, xp):
    """Van Albada: ``(r^2 + r) / (r^2 + 1)`` for ``r > 0``, else 0.

    Infinitely differentiable for ``r > 0`` (no min/max kinks), which is what
    Newton iterations of implicit solvers need.
    """
    rp = xp.maximum(r, 0.0)
    return (rp * rp + rp) / (rp * rp + 1.0)


LIMITERS: dict[str, Limiter] = {
    "superbee": superbee,
    "minmod": minmod,
    "vanleer": vanleer,
    "mc": mc,
    "koren": koren,
    "vanalbada": vanalbada,
    "upwind": upwind,
}


def get_limiter(name: str) -> Limiter:
    """Return the limiter registered under ``name``.

    Raises
    ------
    SceneError
        If ``name`` is not registered; the message lists the valid names.
    """
    try:
        return LIMITERS[name]
    except (KeyError, TypeError):
        raise SceneError(
            f"numerics.limiter: unknown limiter {name!r}; choose one of {', '.join(LIMITERS)}"
        ) from None
