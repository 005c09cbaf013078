"""The one right-hand side evaluated with jax.numpy: jitted, float64.

The jitted functions take the model's parameters (``C``, ``D``, sizes,
weights, densities) as arguments and are held by the
:attr:`~polyseg_mol.model._model.Model.shape_programs` of its skeleton, so every
model of one grid and set of terms (a sweep over ``C``, say) shares one
compilation; each model holds them bound to its own values.
"""

from __future__ import annotations

import functools
import logging

from ._operators import PREFIX_SUMS

log = logging.getLogger(__name__)  # the persistent cache's hits and misses, at DEBUG

SCAN_BELOW = 128  # classes below which XLA gets a prefix scan instead of its cumsum

#: programs loaded from / compiled past the persistent cache in this process (JAX's monitoring events)
CACHE_EVENTS = {"cache_hits": 0, "cache_misses": 0}
_EVENTS = {f"/jax/compilation_cache/{key}": key for key in CACHE_EVENTS}


def _count_cache_event(event, **kwargs):
    key = _EVENTS.get(event)
    if key is not None:
        CACHE_EVENTS[key] += 1
        log.debug("persistent cache: %s", "program loaded" if key == "cache_hits" else "program compiled")


@functools.cache
def jax_modules():
    """Import jax with float64 enabled; return ``(jax, jax.numpy)``.

    Points JAX's persistent compilation cache at :func:`polyseg_mol.cache.directory`
    and counts its hits and misses in :data:`CACHE_EVENTS`.

    Registers jax.numpy's prefix sum for :func:`polyseg_mol.model._operators.prefix_sum`:
    XLA on CPU lowers ``cumsum`` to a windowed reduction, which is slower than
    a parallel prefix scan on short axes and faster on long ones; below
    :data:`SCAN_BELOW` classes the scan is used.
    """
    import jax

    from .. import cache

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


KINDS = ("rhs", "jvp", "jvp_batch", "jvp_batch_decoupled")


def _build(model, kind):
    """The jitted ``kind`` of the model's skeleton: ``fn(parameters, y, ...)``."""
    jax, jnp = jax_modules()
    shape = (model.nz, model.ns)

    def f(p, y):
        return model.bind(p, jnp).flat_rhs(jnp)(y)

    def batched_jvp(fn):
        return jax.jit(lambda p, y, V: jax.vmap(lambda v: jax.jvp(lambda u: fn(p, u, y), (y,), (v,))[1],
                                                in_axes=1, out_axes=1)(V))

    if kind == "rhs":
        return jax.jit(f)
    if kind == "jvp":
        return jax.jit(lambda p, y, v: jax.jvp(lambda u: f(p, u), (y,), (v,))[1])
    if kind == "jvp_batch":
        return batched_jvp(lambda p, u, y: f(p, u))
    return batched_jvp(lambda p, u, y: model.bind(p, jnp).decoupled_tendency(
        jnp.reshape(u, shape), jnp.reshape(y, shape), jnp).reshape(-1))


def device_parameters(model):
    """The model's :meth:`~polyseg_mol.model._model.Model.parameters` as JAX arrays, made once per model."""
    def build():
        jax, jnp = jax_modules()
        return jax.tree.map(jnp.asarray, model.parameters())

    return model.programs.get("jax-parameters", build)


def parameter_shapes(model):
    """Shapes and dtypes of the model's parameters, for lowering a program ahead of time."""
    import numpy as np

    jax, jnp = jax_modules()
    return jax.tree.map(lambda a: jax.ShapeDtypeStruct(np.shape(a), jnp.float64), model.parameters())


def compiled(model, kind: str = "rhs"):
    """A jitted function of ``model``'s flat RHS, compiled once per skeleton.

    ``kind`` is ``"rhs"`` (``f(y)``), ``"jvp"`` (``f'(y) v``),
    ``"jvp_batch"`` (``f'(y) V`` for the columns of ``V``) or
    ``"jvp_batch_decoupled"`` (the same with the coupling between sizes
    frozen: the size-separable part of the Jacobian, see
    :meth:`~polyseg_mol.model._terms.Term.decoupled_flux`).  The function is
    bound to the model's parameters.
    """
    if kind not in KINDS:
        raise ValueError(f"kind: unknown compiled function {kind!r}; one of {', '.join(KINDS)}")

    def bound():
        fn = model.shape_programs.get(("jax", kind), lambda: _build(model, kind))
        return functools.partial(fn, device_parameters(model))

    return model.programs.get(("jax", kind), bound)
