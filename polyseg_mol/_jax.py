"""The one right-hand side evaluated with jax.numpy: jitted, float64.

Compiled functions are cached per model key, so runs and tests on the same
problem share one compilation.
"""

from __future__ import annotations

import functools
import time

import numpy as np


def jax_modules():
    """Import jax with float64 enabled; return ``(jax, jax.numpy)``."""
    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    return jax, jnp


def model_key(model) -> tuple:
    """A hashable key that identifies a model's discrete problem."""
    dens = None if model.density is None else tuple(model.density.tolist())
    return (model.nz, tuple(model.sizes.s.tolist()), tuple(model.sizes.w.tolist()), model.C,
            model.D, dens, model.limiter, model.flux, model.shear_prefactor)


_MODELS: dict[tuple, object] = {}


def _model_for(key):
    return _MODELS[key]


@functools.lru_cache(maxsize=64)
def _compiled(key, kind):
    jax, jnp = jax_modules()
    from ._operators import tendency

    model = _model_for(key)
    shape = (model.nz, model.ns)

    def f(y):
        return tendency(model, jnp.reshape(y, shape), jnp).reshape(-1)

    def f_separable(y):
        phi = jnp.reshape(y, shape)
        return tendency(model, phi, jnp, freeze=jax.lax.stop_gradient).reshape(-1)

    def batched_jvp(fn):
        return jax.jit(lambda y, V: jax.vmap(lambda v: jax.jvp(fn, (y,), (v,))[1],
                                             in_axes=1, out_axes=1)(V))

    if kind == "rhs":
        return jax.jit(f)
    if kind == "jvp":
        return jax.jit(lambda y, v: jax.jvp(f, (y,), (v,))[1])
    if kind == "jvp_batch":
        return batched_jvp(f)
    if kind == "jvp_batch_separable":
        return batched_jvp(f_separable)
    raise ValueError(kind)


def compiled(model, kind: str = "rhs"):
    """A jitted function of ``model``'s flat RHS.

    ``kind`` is ``"rhs"`` (``f(y)``), ``"jvp"`` (``f'(y) v``) or
    ``"jvp_batch"`` (``f'(y) V`` for the columns of ``V``) or
    ``"jvp_batch_separable"`` (the same with the face mean size frozen: the
    size-separable part of the Jacobian).
    """
    key = model_key(model)
    _MODELS.setdefault(key, model)
    return _compiled(key, kind)


def warm(fn, *args) -> float:
    """Call ``fn`` once to compile it; return the seconds it took."""
    start = time.perf_counter()
    out = fn(*args)
    np.asarray(out)
    return time.perf_counter() - start
