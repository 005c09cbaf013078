"""The one right-hand side evaluated with jax.numpy: jitted, float64.

Compiled functions are held by the model's own :class:`~polyseg_mol._model.ProgramCache`,
so runs and tests on equal models share one compilation.
"""

from __future__ import annotations

import functools

from ._operators import PREFIX_SUMS

SCAN_BELOW = 128  # classes below which XLA gets a prefix scan instead of its cumsum

#: programs loaded from / compiled past the persistent cache in this process (JAX's monitoring events)
CACHE_EVENTS = {"cache_hits": 0, "cache_misses": 0}
_EVENTS = {f"/jax/compilation_cache/{key}": key for key in CACHE_EVENTS}


def _count_cache_event(event, **kwargs):
    key = _EVENTS.get(event)
    if key is not None:
        CACHE_EVENTS[key] += 1


@functools.cache
def jax_modules():
    """Import jax with float64 enabled; return ``(jax, jax.numpy)``.

    Points JAX's persistent compilation cache at :func:`polyseg_mol.cache.directory`
    and counts its hits and misses in :data:`CACHE_EVENTS`.

    Registers jax.numpy's prefix sum for :func:`polyseg_mol._operators.prefix_sum`:
    XLA on CPU lowers ``cumsum`` to a windowed reduction, which is slower than
    a parallel prefix scan on short axes (measured on (2, 199, n) arrays: 90 vs
    160 us at n = 40 and 375 vs 420 us at 120, but 490 vs 300 us at 160).
    """
    import jax

    from . import cache

    jax.config.update("jax_enable_x64", True)
    cache.apply()
    jax.monitoring.register_event_listener(_count_cache_event)
    import jax.numpy as jnp
    from jax.lax import associative_scan

    def prefix_sum(a):
        if a.shape[-1] < SCAN_BELOW:
            return associative_scan(jnp.add, a, axis=a.ndim - 1)
        return jnp.cumsum(a, axis=-1)

    PREFIX_SUMS[jnp] = prefix_sum
    return jax, jnp


def _build(model, kind):
    jax, jnp = jax_modules()
    f = model.flat_rhs(jnp)
    shape = (model.nz, model.ns)

    def batched_jvp(fn):
        return jax.jit(lambda y, V: jax.vmap(lambda v: jax.jvp(lambda u: fn(u, y), (y,), (v,))[1],
                                             in_axes=1, out_axes=1)(V))

    if kind == "rhs":
        return jax.jit(f)
    if kind == "jvp":
        return jax.jit(lambda y, v: jax.jvp(f, (y,), (v,))[1])
    if kind == "jvp_batch":
        return batched_jvp(lambda u, y: f(u))
    if kind == "jvp_batch_decoupled":
        return batched_jvp(lambda u, y: model.decoupled_tendency(
            jnp.reshape(u, shape), jnp.reshape(y, shape), jnp).reshape(-1))
    raise ValueError(f"kind: unknown compiled function {kind!r}")


def compiled(model, kind: str = "rhs"):
    """A jitted function of ``model``'s flat RHS, built once per model.

    ``kind`` is ``"rhs"`` (``f(y)``), ``"jvp"`` (``f'(y) v``),
    ``"jvp_batch"`` (``f'(y) V`` for the columns of ``V``) or
    ``"jvp_batch_decoupled"`` (the same with the coupling between sizes
    frozen: the size-separable part of the Jacobian, see
    :meth:`~polyseg_mol._terms.Term.decoupled_flux`).
    """
    return model.programs.get(("jax", kind), lambda: _build(model, kind))
