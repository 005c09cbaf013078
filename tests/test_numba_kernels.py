"""The compiled RHS kernel (``backend="numba"``) against the array-namespace reference.

``NumbaRHS`` must equal ``Model.tendency`` and the step rate of
``Model.tendency_and_rate`` to 1e-13 (of max |rhs|; exactly where the
reference is 0) on every limiter, both face fluxes, every built-in shear
profile, with and without densities, diffusion and segregation, on bins and
discrete sizes and from one class to many, on states with equal neighbours
(``den == 0``), empty classes and sharp fronts.  One kernel serves every
model (the numbers are arguments), so the module compiles it once: the
first model's first call (a few seconds from a cold disk cache).
"""

from __future__ import annotations

import dataclasses
import itertools
import logging

import numpy as np
import pytest

import polyseg_mol as pm
from polyseg_mol import LIMITERS, Model, Scene
from polyseg_mol.integrators import _backend
from polyseg_mol.model import PROFILES, TERMS, _numba
from polyseg_mol.model._numba import NumbaRHS, kernels, numba_rhs

TOL = 1e-13


def _scene(limiter, flux, shear, density, D, C, kind, ns, nz):
    if kind == "bins":
        kw = dict(s_min=0.4, s_max=1.0, ns=ns)
    else:
        kw = dict(sizes=list(np.linspace(0.2, 1.0, ns)))
    if density:  # not monotonic in s / rho: the classes' order of kappa is not theirs
        kw["density"] = list(np.roll(np.linspace(2.5, 0.7, ns), 1))
    return Scene(nz=nz, C=C, D=D, limiter=limiter, flux=flux, shear=shear, **kw)


def _states(model, rng):
    """Valid states (every cell holds material, sum_j phi_j w_j = 1): random, with empty classes, with
    equal neighbours, and a sharp front between two pure layers."""
    nz, ns, w = model.nz, model.ns, model.sizes.w
    random = rng.random((nz, ns)) + 0.05
    sparse = np.where(rng.random((nz, ns)) < 0.4, 0.0, random)
    sparse[np.arange(nz), rng.integers(0, ns, nz)] = 1.0  # no cell empty
    plateau = random.copy()
    plateau[1:nz // 2 + 1] = random[1]
    front = np.zeros((nz, ns))
    front[: nz // 2, -1] = 1.0
    front[nz // 2:, 0] = 1.0
    for phi in (random, sparse, plateau, front):
        yield phi / (phi @ w)[:, None]


def _check(model, rng):
    f = numba_rhs(model)
    assert isinstance(f, NumbaRHS)
    for phi in _states(model, rng):
        ref, ref_rate = model.tendency_and_rate(phi, np)
        got, rate = f.tendency_and_rate(phi)
        scale = float(np.max(np.abs(ref)))
        np.testing.assert_allclose(got, ref, rtol=0, atol=TOL * scale)
        np.testing.assert_allclose(rate, ref_rate, rtol=TOL, atol=0)
        np.testing.assert_array_equal(f(phi.reshape(-1)), got.reshape(-1))


#: the package's own shear profiles (another test module registers one of its own)
OWN_PROFILES = [name for name, cls in PROFILES.items() if cls.__module__.startswith("polyseg_mol.")]
# every limiter x flux x profile x densities x diffusion, on bins and discrete sizes; segregation off,
# one class, and many classes on fewer combinations
CASES = [dict(limiter=lim, flux=flux, shear=shear, density=dens, D=D, C=0.7, kind=kind, ns=4, nz=7)
         for lim, flux, shear, dens, D, kind in itertools.product(
             sorted(LIMITERS), ("consistent", "paper"), sorted(OWN_PROFILES), (False, True), (0.0, 0.01),
             ("bins", "discrete"))]
CASES += [dict(limiter="superbee", flux="consistent", shear="bagnold", density=False, D=0.01, C=0.0,
               kind="bins", ns=3, nz=5),
          dict(limiter="mc", flux="consistent", shear="bagnold", density=False, D=0.01, C=0.7, kind="discrete",
               ns=1, nz=4)]
CASES += [dict(limiter=lim, flux=flux, shear="bagnold", density=dens, D=0.003, C=1.3, kind=kind, ns=ns, nz=nz)
          for (lim, flux, dens, kind), (ns, nz) in zip(
              itertools.product(("vanalbada", "koren"), ("consistent", "paper"), (False, True), ("bins", "discrete")),
              itertools.cycle([(2, 3), (5, 12), (3, 9), (5, 4)]))]


def test_the_kernel_equals_the_reference_on_every_combination():
    rng = np.random.default_rng(20)
    for case in CASES:
        model = Model.from_scene(_scene(**case))
        try:
            _check(model, rng)
        except AssertionError as exc:
            raise AssertionError(f"{case}: {exc}") from None


def test_the_kernel_handles_read_only_and_strided_states():
    model = Model.from_scene(_scene("superbee", "consistent", "bagnold", True, 0.01, 0.7, "bins", 4, 6))
    phi = next(_states(model, np.random.default_rng(1)))
    fixed = np.asfortranarray(phi)
    fixed.setflags(write=False)
    np.testing.assert_array_equal(numba_rhs(model).tendency(fixed), numba_rhs(model).tendency(phi))


def test_the_fused_step_and_jacobian_vector_product_repeat_the_kernel_calls_bit_for_bit():
    """``NumbaRHS.step`` (a Shu-Osher step in one call) and ``difference_quotient`` (cvode-gmres's product)
    give exactly the numpy expressions around the kernel's tendency; the step's state range is the state's
    minimum and maximum, NaN where an entry is not finite."""
    from polyseg_mol.integrators._tvd import SSPRK3
    from polyseg_mol.integrators.sundials._cvode_linear import difference_quotient

    model = Model.from_scene(_scene("vanalbada", "consistent", "bagnold", True, 0.01, 0.7, "bins", 5, 9))
    f = numba_rhs(model)
    assert f.fused
    phi = next(_states(model, np.random.default_rng(3)))
    dphi, _ = f.tendency_and_rate(phi)
    dt, stages = 0.01, np.array([(a, b) for a, b, _ in SSPRK3[1:]])
    u = phi + dt * dphi
    for a, b in stages:
        u = a * phi + b * (u + dt * f.tendency(u))
    want, want_rate = f.tendency_and_rate(u)
    out, dout, rate, (lo, hi) = f.step(phi, dphi, dt, stages)
    np.testing.assert_array_equal(out, u)
    np.testing.assert_array_equal(dout, want)
    assert (rate, lo, hi) == (want_rate, u.min(), u.max())
    given, work = dphi.copy(), (np.empty_like(phi), np.empty_like(phi))  # the tendency in place, as tvd does
    again = f.step(phi, given, dt, stages, np.empty_like(phi), given, work)
    np.testing.assert_array_equal(again[0], u)
    np.testing.assert_array_equal(given, want)
    bad = phi.copy()
    bad[2, 1] = np.inf
    assert all(np.isnan(f.step(bad, dphi, dt, stages[:0])[3]))
    y, fy, v = phi.reshape(-1), f(phi.reshape(-1)), np.random.default_rng(4).standard_normal(phi.size)
    for a in (y, fy, v):  # read-only, as CVODE passes them (one compiled signature)
        a.setflags(write=False)
    fused, plain = difference_quotient(f), difference_quotient(lambda x, t: f(x))
    assert fused is not plain and f.product_fused
    # the kernel's sigma is sqrt(eps) (1 + |y|) / |v| with its own sums; with that sigma, the numpy expressions
    module, outs = kernels(), {}
    for chunks in (1, 2):  # one thread, and the kernel split between threads
        out = outs[chunks] = np.empty(y.size)
        if chunks == 1:
            sigma = module.difference_quotient(y, fy, v, out, np.empty(y.size), *f._args)
        else:
            sigma = module.difference_quotient_parallel(y, fy, v, out, np.empty(y.size), *f._args, chunks)
        assert sigma == pytest.approx(module.ROOT_EPS * (1 + np.linalg.norm(y)) / np.linalg.norm(v), rel=1e-15)
        np.testing.assert_array_equal(out, (f(v * sigma + y) - fy) / sigma)
    assert not f.parallel
    np.testing.assert_array_equal(fused(y, fy, v, 0.0), outs[1])
    # against numpy's norms: the product moves by what the last bits of sigma do to a difference quotient
    np.testing.assert_allclose(fused(y, fy, v, 0.0), plain(y, fy, v, 0.0), rtol=0,
                               atol=1e-6 * np.max(np.abs(plain(y, fy, v, 0.0))))
    zero = np.zeros(y.size)
    zero.setflags(write=False)
    np.testing.assert_array_equal(fused(y, fy, zero, 0.0), np.zeros(y.size))


def test_what_the_kernel_does_not_compute_keeps_numpy(caplog):
    """A manufactured forcing, a term or shear profile defined outside the package: no kernel (a DEBUG
    line says why), ``auto`` stays on numpy, ``"numba"`` is refused naming the option and the reason."""
    from types import SimpleNamespace

    from polyseg_mol.model._shear import Uniform

    class Tilted(Uniform):  # a profile of a user's (no name: not registered)
        pass

    base = Model.from_scene(_scene("superbee", "consistent", "uniform", False, 0.01, 0.7, "bins", 3, 5))
    tilted = dataclasses.replace(base.segregation, shear=Tilted())
    models = [(dataclasses.replace(base, forcing=SimpleNamespace()), "forcing"),
              (dataclasses.replace(base, terms=(tilted, *base.terms[1:])), "shear profile")]
    for model, why in models:
        with caplog.at_level(logging.DEBUG, logger="polyseg_mol"):
            assert numba_rhs(model) is None
        assert why in caplog.records[-1].getMessage()
        assert _backend.resolve(model, "auto") in ("numpy", "jax")
        with pytest.raises(ValueError, match=f"option 'backend': 'numba' cannot evaluate.*{why}"):
            _backend.resolve(model, "numba")


def test_a_term_of_a_user_keeps_numpy():
    from polyseg_mol.model._terms import Diffusion

    class Drift(Diffusion):  # a subclass is not the package's term
        name = "test-numba-drift"
        slot = True

        @classmethod
        def from_physics(cls, physics, grid):
            return None

    try:
        base = Model.from_scene(_scene("minmod", "paper", "bagnold", False, 0.01, 0.7, "bins", 3, 5))
        model = Model(grid=base.grid, sizes=base.sizes, terms=(base.terms[0], Drift(grid=base.grid, D=0.01)))
        assert "test-numba-drift" in _numba.unsupported(model)
        assert _backend.resolve(model, "auto") == "numpy"
    finally:
        TERMS.remove("test-numba-drift")


def test_tvd_on_the_kernel_matches_numpy_and_counts_its_compilation(monkeypatch):
    """The tvd schemes on either backend agree to round-off; a first use times ``"numba rhs"`` as
    compile time (simulated here: the kernel may be compiled by an earlier test), and a forced numba
    backend is refused for a model it does not compute, before any work."""
    scene = Scene.builtin("paper-fig2").override({"nz": 12, "t_end": 1.0})
    runs = {b: pm.solve(scene, "tvd-ssprk3", backend=b) for b in ("numpy", "numba")}
    assert {b: r.backend for b, r in runs.items()} == {"numpy": "numpy", "numba": "numba"}
    assert runs["numpy"].stats["steps"] == runs["numba"].stats["steps"]
    np.testing.assert_allclose(runs["numba"].phi, runs["numpy"].phi, rtol=0, atol=1e-12)
    monkeypatch.setattr(NumbaRHS, "compiled", property(lambda self: False))
    again = pm.solve(scene, "tvd", backend="numba")
    assert "numba rhs" in again.compile_times and again.stats["compile_time"] >= again.compile_times["numba rhs"]


def test_auto_picks_numba_numpy_or_jax_as_documented(monkeypatch):
    small = Model.from_scene(Scene.builtin("paper-fig2"))
    assert small.n_unknowns < _backend.NUMBA_FROM_UNKNOWNS <= _backend.STIFF_NUMBA_FROM_UNKNOWNS
    assert _backend.STIFF_NUMBA_FROM_UNKNOWNS <= _backend.JAX_FROM_UNKNOWNS
    assert _backend.resolve(small, "auto") == "numpy"
    monkeypatch.setattr(_backend, "NUMBA_FROM_UNKNOWNS", small.n_unknowns)
    assert _backend.resolve(small, "auto") == "numba"
    assert _backend.resolve(small, "auto", implicit=True) == "numpy"
    monkeypatch.setattr(_backend, "STIFF_NUMBA_FROM_UNKNOWNS", small.n_unknowns)
    result = pm.solve(Scene.builtin("paper-fig2").override({"t_end": 0.5}), "cvode")
    assert result.backend == "numba"
    with pytest.raises(ValueError, match="option 'backend' is not understood by method 'cvode-sparse'"):
        pm.solve(Scene.builtin("paper-fig2"), "cvode-sparse", backend="numba")  # always JAX


def test_cached_kernels_are_kept_per_set_of_kernel_sources(tmp_path):
    """numba checks a cached kernel against its own file's time stamp only: a kernel calling a function
    of another module would be loaded stale after that module changed.  The cache directory is named
    by a digest of every kernel module's source, so changing any of them gives a new directory."""
    from polyseg_mol.model._numba import kernels_fingerprint

    (tmp_path / "model").mkdir()
    (tmp_path / "linalg").mkdir()
    (tmp_path / "model" / "_numba_kernels.py").write_text("def f(): return g()\n")
    (tmp_path / "linalg" / "_banded_numba.py").write_text("def g(): return 1\n")
    (tmp_path / "model" / "_terms.py").write_text("x = 1\n")
    before = kernels_fingerprint("0.68.1", tmp_path)
    (tmp_path / "model" / "_terms.py").write_text("x = 2\n")  # not a kernel module
    assert kernels_fingerprint("0.68.1", tmp_path) == before
    (tmp_path / "linalg" / "_banded_numba.py").write_text("def g(): return 2\n")  # a callee changed
    assert kernels_fingerprint("0.68.1", tmp_path) != before
    assert kernels_fingerprint("0.69.0", tmp_path) != kernels_fingerprint("0.68.1", tmp_path)
