"""The one right-hand side on compiled loops (numba): which models the kernel serves, and its glue.

:func:`numba_rhs` gives a model's flat tendency ``f(y, t=None)`` computed by
the kernel of :mod:`polyseg_mol.model._numba_kernels`, or None (with the
reason logged at DEBUG) where the kernel does not compute the model
(:func:`unsupported`): a term registered outside the package, a shear
profile defined outside it, a limiter replaced in the registry, or a
manufactured scene's time-dependent forcing.  Those keep the
array-namespace reference :meth:`~polyseg_mol.model._model.Model.tendency`,
which the kernel equals to round-off (``tests/test_numba_kernels.py``).

numba is imported only when a kernel is first asked for; numba's on-disk
cache of compiled kernels is then pointed at
:func:`polyseg_mol.cache.numba_directory`, unless the user has set
``NUMBA_CACHE_DIR``.  The kernel takes every number of the model as an
argument, so it is compiled (or loaded from that cache) once per process
and serves every scene.
"""

from __future__ import annotations

import functools
import logging

import numpy as np

from . import _limiters
from ._numba_setup import FLUX_CODES, LIMITER_CODES, SHEAR_CODES, disk_cache, installed, kernels_fingerprint
from ._terms import Diffusion, Segregation

__all__ = ["FLUX_CODES", "LIMITER_CODES", "PARALLEL_FROM_UNKNOWNS", "SHEAR_CODES", "NumbaRHS", "disk_cache",
           "installed", "kernels", "kernels_fingerprint", "numba_rhs", "unsupported"]

log = logging.getLogger(__name__)

#: unknowns from which the cells are split between numba's threads (NUMBA_NUM_THREADS, default one per core).
#: Threads pay only where a call's work dwarfs waking them, and only on cores that are free: on a machine
#: whose cores are all busy a call waits for the scheduler to run its other threads and is several times
#: slower than on one thread (set NUMBA_NUM_THREADS=1 there).  Serial and split kernels give the same
#: numbers.  comparisons/bench_kernels.py times the kernel a model gets, comparisons/bench_threads.py whole
#: solves on either side of this switch (which also splits cvode-gmres's product and preconditioner solve):
#: on this project's shared 2-core machine threads won or lost by up to 20 % from run to run at 40 000 and
#: 100 000 unknowns, and saved about a fifth of a cvode-gmres solve at 1e6 (docs/performance.md)
PARALLEL_FROM_UNKNOWNS = 200_000


def unsupported(model) -> str | None:
    """Why the kernel cannot compute ``model``'s tendency, or None when it can."""
    if model.forcing is not None:
        return "a manufactured scene's forcing is evaluated with numpy"
    for term in model.terms:
        if type(term) is Segregation:
            if type(term.shear) not in SHEAR_CODES:
                return f"the shear profile {term.shear.name!r} is defined outside the package"
            if getattr(_limiters, term.limiter, None) is not _limiters.LIMITERS.get(term.limiter) or \
                    term.limiter not in LIMITER_CODES:
                return f"the limiter {term.limiter!r} is not the package's own"
        elif type(term) is not Diffusion:
            return f"the term {term.name!r} is not one of the package's own (segregation, diffusion)"
    if not installed():
        return "numba is not installed (pip install numba)"
    return None


@functools.cache
def kernels():
    """The kernels module (:mod:`polyseg_mol.model._numba_kernels`); importing it imports numba."""
    from . import _numba_kernels

    log.debug("numba kernels cached in %s", _numba_kernels.numba.config.CACHE_DIR if _numba_kernels.CACHE
              else "no directory")
    return _numba_kernels


def _array(values, dtype=float) -> np.ndarray:
    """A fresh writable C-ordered copy: numba compiles one kernel for writable contiguous arrays."""
    return np.array(values, dtype=dtype, order="C", copy=True)


class NumbaRHS:
    """A model's tendency on the compiled kernel: ``f(y, t=None)`` on the flat state.

    Made by :func:`numba_rhs`; holds the model's numbers as the kernel's
    arguments.  :meth:`tendency_and_rate` also gives the explicit step rate
    of :meth:`~polyseg_mol.model._model.Model.tendency_and_rate`.
    """

    def __init__(self, model):
        self.shape = (model.nz, model.ns)
        ns = model.ns
        seg = model.segregation
        diffusion = model.term(Diffusion)
        s, w = _array(model.sizes.s), _array(model.sizes.w)
        if seg is not None:
            order, kappa, inverse, _, weights = seg._kappa_tables
            rho = None if seg.rho is None else _array(seg.rho)
            table = seg.depth if SHEAR_CODES[type(seg.shear)] == 1 else np.zeros(1)
            codes = (LIMITER_CODES[seg.limiter], FLUX_CODES[seg.flux_kind], SHEAR_CODES[type(seg.shear)], 1)
            C = float(seg.C)
        else:
            order = inverse = np.arange(ns)
            kappa, weights, rho, table, codes, C = s, np.ones((2, ns)), None, np.zeros(1), (0, 0, 0, 0), 0.0
        codes = codes + (int(diffusion is not None), int(rho is not None))
        self.D = 0.0 if diffusion is None else float(diffusion.D)
        self.dz = model.grid.dz
        self.empty = not model.terms
        # the rates of Model.tendency_and_rate, term by term in the model's order
        self._rates = tuple("segregation" if isinstance(t, Segregation) else "diffusion" for t in model.terms)
        self._args = (_array(codes, np.int64), C, self.D, self.dz, _array(table), s, w,
                      _array(model.sizes.w * model.sizes.s), w.copy() if rho is None else _array(model.sizes.w * rho),
                      np.ones(ns) if rho is None else rho, _array(kappa), _array(order, np.int64),
                      _array(inverse, np.int64), _array(weights[0]), _array(weights[1]))
        module = kernels()
        self.parallel = model.n_unknowns >= PARALLEL_FROM_UNKNOWNS and module.numba.config.NUMBA_NUM_THREADS > 1
        self._kernel = module.tendency_parallel if self.parallel else module.tendency
        self._step = module.shu_osher_step
        self._dq = module.difference_quotient_parallel if self.parallel else module.difference_quotient
        self._numba = module.numba

    @property
    def compiled(self) -> bool:
        """Whether the kernel is compiled (or loaded from the disk cache) in this process."""
        return bool(self._kernel.signatures)

    def _state(self, phi) -> np.ndarray:
        """``phi`` as a read-only C-ordered float64 view of the state's shape (copied only where it is not
        such an array already): one compiled tendency serves every caller, CVODE's read-only states too."""
        phi = np.asarray(phi)
        if not (phi.dtype == np.float64 and phi.flags.c_contiguous):
            phi = _array(phi)
        phi = phi.reshape(self.shape)
        if phi.flags.writeable:
            phi = phi.view()
            phi.flags.writeable = False
        return phi

    def tendency_and_rate(self, phi):
        """``(dphi/dt, rate)`` of the state ``phi`` (nz, ns), as :meth:`Model.tendency_and_rate`."""
        phi = self._state(phi)
        out = np.empty(self.shape)
        if self.empty:
            out[:] = 0.0
            return out, 0.0
        return out, self._rate(self._tendency_into(phi, out))

    def _tendency_into(self, phi, out):
        """The kernel's tendency of the state view ``phi`` into ``out`` (nz, ns), on numba's threads where
        :attr:`parallel`; the largest ``|v|``."""
        if self.parallel:
            return self._kernel(phi, out, *self._args, self._numba.get_num_threads())
        return self._kernel(phi, out, *self._args)

    def _rate(self, vmax):
        rate = 0.0
        for kind in self._rates:
            rate = rate + (vmax / self.dz if kind == "segregation" else 2.0 * self.D / self.dz**2)
        return rate

    @property
    def step_compiled(self) -> bool:
        """Whether :meth:`step`'s kernel is compiled (or loaded from the disk cache) in this process."""
        return bool(self._step.signatures)

    @property
    def fused(self) -> bool:
        """Whether :meth:`step` serves this model (one thread, a term)."""
        return not (self.parallel or self.empty)

    @property
    def product_fused(self) -> bool:
        """Whether :meth:`difference_quotient` serves this model (one with a term; on numba's threads
        where the tendency is split between them)."""
        return not self.empty

    @property
    def difference_quotient_compiled(self) -> bool:
        """Whether :meth:`difference_quotient`'s kernel is compiled (or loaded from the disk cache)."""
        return bool(self._dq.signatures)

    def difference_quotient(self, y, fy, v, out, work=None):
        """``(f(y + sigma v) - fy) / sigma`` into ``out`` (flat float64 arrays, ``out`` writable), ``fy``
        the tendency of ``y`` and ``sigma = sqrt(eps) (1 + |y|) / |v|`` (2-norms; ``out = 0`` where
        ``v = 0``), on the kernel in one call, the norms summed there too (no BLAS call, whose threads
        would compete with numba's); only where :attr:`product_fused`.  ``work``, a flat float64 array
        of the state's size, holds ``y + sigma v`` (made where not given).  The kernel is compiled for
        each combination of read-only and writable inputs it sees."""
        u = np.empty(y.size) if work is None else work
        if self.parallel:
            self._dq(y, fy, v, out, u, *self._args, self._numba.get_num_threads())
        else:
            self._dq(y, fy, v, out, u, *self._args)
        return out

    def into(self, y, out):
        """The flat tendency of the flat state ``y`` into the flat writable float64 ``out``, with no array
        made for it (CVODE's right-hand side)."""
        if self.empty:
            out[:] = 0.0
        else:
            self._tendency_into(self._state(y), out.reshape(self.shape))
        return out

    def step(self, phi, dphi, dt, stages, out=None, dout=None, work=None):
        """One explicit step in Shu-Osher form on the kernel: ``(out, dout, rate, (lo, hi))``, the new
        state and its tendency, ``lo`` and ``hi`` the smallest and largest entry of the state (NaN where
        one is not finite).

        ``phi`` (nz, ns) and its tendency ``dphi`` are C-ordered float arrays; ``stages`` is a float
        array (n, 2) of the rows ``(a, b)`` after the first forward-Euler stage
        (:func:`~polyseg_mol.model._numba_kernels.shu_osher_step`).  ``out``, ``dout`` and the pair of
        ``work`` arrays, of the state's shape, are made where not given; ``dout`` may be ``dphi``, which
        is then overwritten.  Only where :attr:`fused`.
        """
        out = np.empty(self.shape) if out is None else out
        dout = np.empty(self.shape) if dout is None else dout
        u, du = (np.empty(self.shape), np.empty(self.shape)) if work is None else work
        vmax, lo, hi = self._step(phi, dphi, dt, stages, out, dout, u, du, *self._args)
        return out, dout, self._rate(vmax), (lo, hi)

    def tendency(self, phi):
        """``dphi/dt`` (nz, ns) of the state ``phi``."""
        return self.tendency_and_rate(phi)[0]

    def __call__(self, y, t=None):
        """The flat tendency of the flat state ``y`` (``t`` is ignored: the model is autonomous)."""
        return self.tendency_and_rate(y)[0].reshape(-1)


def numba_rhs(model) -> NumbaRHS | None:
    """The model's flat tendency ``f(y, t=None)`` on the compiled kernel, or None where it is unsupported.

    Imports numba the first time (:func:`kernels`); made once per model
    (held in its :attr:`~polyseg_mol.model._model.Model.programs`).  The
    kernel itself compiles, or loads from numba's disk cache, at its first
    call in the process.
    """
    reason = unsupported(model)
    if reason is not None:
        log.debug("no numba kernel for this model: %s", reason)
        return None
    return model.programs.get("numba-rhs", lambda: NumbaRHS(model))
