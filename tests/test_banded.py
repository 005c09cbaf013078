"""Lane-parallel pentadiagonal LU (``polyseg_mol.linalg._banded``) against dense solves."""

from __future__ import annotations

import numpy as np
import pytest

import polyseg_mol as pm
from polyseg_mol.linalg import _banded as banded

NZ, LANES = 13, 4


def _dense(bands, lane):
    """The lane's matrix, ``A[i, i + d] = bands[d + 2, i, lane]``."""
    nz = bands.shape[1]
    a = np.zeros((nz, nz))
    for d in range(-banded.HALF_WIDTH, banded.HALF_WIDTH + 1):
        i = np.arange(max(0, -d), min(nz, nz - d))
        a[i, i + d] = bands[d + banded.HALF_WIDTH, i, lane]
    return a


def _random_bands(seed, dominant=True):
    rng = np.random.default_rng(seed)
    bands = rng.uniform(-1.0, 1.0, (2 * banded.HALF_WIDTH + 1, NZ, LANES))
    for d in range(-banded.HALF_WIDTH, banded.HALF_WIDTH + 1):  # entries past the ends are zero
        if d > 0:
            bands[d + banded.HALF_WIDTH, NZ - d:] = 0.0
        elif d < 0:
            bands[d + banded.HALF_WIDTH, :-d] = 0.0
    if dominant:
        bands[banded.HALF_WIDTH] = 1.0 + np.abs(bands).sum(axis=0)
    return bands, rng.standard_normal((NZ, LANES))


def _dense_solution(bands, r):
    return np.stack([np.linalg.solve(_dense(bands, j), r[:, j]) for j in range(LANES)], axis=1)


def test_unpivoted_lu_solves_every_lane():
    bands, r = _random_bands(0)
    factors = banded.factor(bands)
    assert banded.stable(factors, bands)
    x = np.asarray(banded.solve(factors, r))
    np.testing.assert_allclose(x, _dense_solution(bands, r), rtol=1e-12, atol=1e-13)


def test_pivoted_fallback_solves_every_lane():
    bands, r = _random_bands(1)
    x = banded.lapack_solve(banded.lapack_factor(bands), r)
    np.testing.assert_allclose(x, _dense_solution(bands, r), rtol=1e-12, atol=1e-13)


def test_a_zero_pivot_is_detected_and_the_fallback_handles_it():
    bands, r = _random_bands(2)
    bands[banded.HALF_WIDTH, 0, 1] = 0.0  # lane 1 needs a row exchange at the first step
    assert not banded.stable(banded.factor(bands), bands)
    x = banded.lapack_solve(banded.lapack_factor(bands), r)
    np.testing.assert_allclose(x, _dense_solution(bands, r), rtol=1e-10, atol=1e-11)


@pytest.mark.parametrize("limiter", ["superbee", "upwind"])
def test_preconditioner_paths_agree(limiter, monkeypatch):
    """``P^-1 r`` by the unpivoted scans and by LAPACK (forced) agree to round-off."""
    from polyseg_mol.linalg._preconditioner import SeparablePreconditioner
    from polyseg_mol.model._mixture import initial_phi

    scene = pm.Scene.builtin("paper-fig2").replace(limiter=limiter)
    model = pm.Model.from_scene(scene)
    rng = np.random.default_rng(3)
    phi = initial_phi(scene) * (1 + 0.2 * rng.random((model.nz, model.ns)))
    pre = SeparablePreconditioner(model)
    pre.setup((phi / (phi @ model.sizes.w)[:, None]).reshape(-1))
    r = rng.standard_normal(model.n_unknowns)
    pre.factor(0.3)
    assert pre.n_pivoted == 0
    scans = pre.solve(r)
    monkeypatch.setattr(banded, "stable", lambda factors, bands: False)
    pre.factor(0.3)
    assert pre.n_pivoted == 1
    np.testing.assert_allclose(pre.solve(r), scans, rtol=1e-11, atol=1e-12 * np.abs(scans).max())


def test_numpy_preconditioner_matches_the_compiled_one():
    """Coloured one-sided differences of the numpy tendency give ``J_sep`` to about sqrt(eps)
    of the AD values, and LAPACK's solve then agrees with the scans to the same order."""
    from polyseg_mol.linalg._preconditioner import SeparablePreconditioner
    from polyseg_mol.model._mixture import initial_phi

    scene = pm.Scene.builtin("paper-fig2")  # superbee is piecewise linear: no kink within h of these states
    model = pm.Model.from_scene(scene)
    rng = np.random.default_rng(4)
    phi = initial_phi(scene) * (1 + 0.2 * rng.random((model.nz, model.ns)))
    y = (phi / (phi @ model.sizes.w)[:, None]).reshape(-1)
    pres = {b: SeparablePreconditioner(model, b) for b in ("jax", "numpy")}
    for pre in pres.values():
        pre.setup(y)
        pre.factor(0.3)
    exact, approx = pres["jax"]._bands, pres["numpy"]._bands
    assert np.max(np.abs(approx - exact)) <= 1e-6 * np.max(np.abs(exact))
    r = rng.standard_normal(model.n_unknowns)
    scans, lapack = pres["jax"].solve(r), pres["numpy"].solve(r)
    np.testing.assert_allclose(lapack, scans, rtol=0, atol=1e-6 * np.abs(scans).max())


# -- the compiled loops (numba) of the numpy back end --------------------------------------------

def _jacobian_bands(seed, nz, lanes):
    """``J``-like bands (diagonal negative and dominant, nothing past the ends) and a ``gamma``:
    ``P = I - gamma J`` is column diagonally dominant, as for an upwind operator."""
    rng = np.random.default_rng(seed)
    bands = rng.uniform(-1.0, 1.0, (2 * banded.HALF_WIDTH + 1, nz, lanes))
    for d in range(-banded.HALF_WIDTH, banded.HALF_WIDTH + 1):
        if d > 0:
            bands[d + banded.HALF_WIDTH, max(nz - d, 0):] = 0.0
        elif d < 0:
            bands[d + banded.HALF_WIDTH, : min(-d, nz)] = 0.0
    bands[banded.HALF_WIDTH] = -np.abs(bands).sum(axis=0) - rng.uniform(0.0, 1.0, (nz, lanes))
    return bands, float(rng.uniform(0.05, 3.0))


def _p(bands, gamma):
    p = -gamma * bands
    p[banded.HALF_WIDTH] += 1.0
    return p


def _with_sums(x, w):
    from polyseg_mol.linalg._preconditioner import _with_exact_sums

    return _with_exact_sums(x, w, np).reshape(-1)


@pytest.mark.parametrize(("nz", "lanes"), [(1, 2), (2, 3), (5, 2), (13, 5), (40, 11)])
def test_compiled_lu_equals_lapack_to_round_off(nz, lanes):
    """The compiled factor and solve, cell-sum correction included, against LAPACK's pivoted LU."""
    bands, gamma = _jacobian_bands(nz * 100 + lanes, nz, lanes)
    rng = np.random.default_rng(lanes)
    w, r = rng.uniform(0.1, 1.0, lanes - 1), rng.standard_normal(nz * (lanes - 1))
    factors, ok = banded.numba_factor(bands, gamma)
    assert ok
    x = banded.numba_solve(factors, r, w)
    for chunks in (2, 3):  # split between threads: the same numbers
        np.testing.assert_array_equal(banded.numba_solve(factors, r, w, chunks=chunks), x)
    rz = r.reshape(nz, lanes - 1)
    lapack = banded.lapack_solve(banded.lapack_factor(_p(bands, gamma)), np.concatenate([rz, (rz @ w)[:, None]], 1))
    want = _with_sums(lapack, w)
    np.testing.assert_allclose(x, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
    # the w-sum of every cell is the solution of the cell-sum lane
    np.testing.assert_allclose(x.reshape(nz, -1) @ w, lapack[:, -1], rtol=1e-12, atol=1e-12 * np.abs(want).max())


def test_compiled_lu_equals_the_scans():
    """The same unpivoted elimination as the JAX scans: equal factors (the compiled ones keep 1/u0)."""
    bands, gamma = _jacobian_bands(7, 17, 6)
    factors, ok = banded.numba_factor(bands, gamma)
    l1, l2, u0, u1, u2 = (np.asarray(f) for f in banded.factor(_p(bands, gamma)))
    assert ok and banded.stable((l1, l2, u0), _p(bands, gamma))
    for got, want in zip(factors[2:].transpose(1, 0, 2), (l1, l2, 1.0 / u0, u1, u2), strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-14)
    identity = np.zeros((2, banded.FACTOR_ROWS, 6))
    identity[:, 2] = 1.0  # the two rows in front: 1/u0 = 1, the rest 0
    np.testing.assert_array_equal(factors[:2], identity)


@pytest.mark.parametrize("case", ["zero pivot", "growth", "nan"])
def test_compiled_stability_check_is_that_of_stable(case):
    """Breakdown, growth and a NaN fail the compiled factor's check as they fail :func:`stable`."""
    bands, gamma = _jacobian_bands(8, 13, 4)
    if case == "zero pivot":
        bands[banded.HALF_WIDTH, 0, 1] = 1.0 / gamma  # P[0, 0] = 0 in lane 1
    elif case == "growth":
        bands[banded.HALF_WIDTH, 0, 2] = (1.0 - 1e-6) / gamma  # P[0, 0] = 1e-6: row 1's multiplier is large
        bands[banded.HALF_WIDTH - 1, 1, 2] = -1.0
    else:
        bands[banded.HALF_WIDTH - 1, 5, 0] = np.nan
    _, ok = banded.numba_factor(bands, gamma)
    assert not ok
    assert not banded.stable(banded.factor(_p(bands, gamma)), _p(bands, gamma))


def _fig2_state(scene, model, seed):
    from polyseg_mol.model._mixture import initial_phi

    rng = np.random.default_rng(seed)
    phi = initial_phi(scene) * (1 + 0.2 * rng.random((model.nz, model.ns)))
    return (phi / (phi @ model.sizes.w)[:, None]).reshape(-1), rng.standard_normal(model.n_unknowns)


def test_numpy_set_up_keeps_the_difference_quotients_of_the_decoupled_flux():
    """``J_sep`` on numpy, each term's frozen part evaluated once, equals bit for bit the one-sided
    differences of :meth:`Term.decoupled_flux` it replaced."""
    from polyseg_mol.linalg._preconditioner import ROOT_EPS, SeparablePreconditioner
    from polyseg_mol.model._operators import divergence

    scene = pm.Scene.builtin("paper-fig2").replace(limiter="vanalbada", nz=11)
    model = pm.Model.from_scene(scene)
    y, _ = _fig2_state(scene, model, 6)
    pre = SeparablePreconditioner(model, "numpy")
    pre.setup(y)
    shape, at, period = (model.nz, model.ns), y.reshape(model.nz, model.ns), 5
    colour = np.repeat(np.arange(model.nz), model.ns) % period
    flux = lambda u: sum(t.decoupled_flux(u.reshape(shape), at, np) for t in model.terms)  # noqa: E731
    h = ROOT_EPS * max(1.0, float(np.max(np.abs(y))))
    for c in range(period):
        col = divergence((flux(y + h * (colour == c)) - flux(y)) / h, model.grid.dz, np)
        for d in range(-2, 3):  # J_sep[(i, j), (i + d, j)] with (i + d) % period == c
            i = np.arange(max(0, -d), min(model.nz, model.nz - d))
            i = i[(i + d) % period == c]
            np.testing.assert_array_equal(pre._bands[d + 2, i, : model.ns], col[i])


def test_numpy_preconditioner_compiled_loops_equal_lapack(monkeypatch):
    """The numpy back end's ``P^-1 r`` by the compiled loops equals LAPACK's to round-off, cell-sum
    lane (with diffusion) included, and falls back to LAPACK where the compiled check fails."""
    from polyseg_mol.linalg._preconditioner import SeparablePreconditioner

    scene = pm.Scene.builtin("paper-fig2").replace(limiter="vanalbada")
    model = pm.Model.from_scene(scene)
    y, r = _fig2_state(scene, model, 7)
    pres = {c: SeparablePreconditioner(model, "numpy", compiled_loops=c) for c in (True, False)}
    pres[False].setup(y)
    pres[True]._bands[:] = pres[False]._bands  # the same J_sep (the compiled set-up's is tested below)
    for pre in pres.values():
        pre.factor(0.3)
    assert pres[True].compiled_loops and not pres[False].compiled_loops
    want = pres[False].solve(r)
    got = pres[True].solve(r, out=np.empty_like(r))
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
    assert pres[True].n_pivoted == 0
    solve, ro = pres[True].solver(), banded.read_only(r)  # CVODE's callback: rvec read-only, out writable
    np.testing.assert_array_equal(solve(ro, np.empty_like(r)), got)
    monkeypatch.setattr(banded, "numba_factor", lambda bands, gamma, out=None: (out, False))
    pres[True].factor(0.3)
    assert pres[True].n_pivoted == 1
    np.testing.assert_array_equal(pres[True].solve(r), want)
    np.testing.assert_array_equal(solve(ro, np.empty_like(r)), want)  # the solver follows the fallback


def test_cvode_gmres_on_the_compiled_loops(monkeypatch, fig2_scene):
    """cvode-gmres with the compiled loops solves as with LAPACK; loading them is compile time, once."""
    from polyseg_mol.linalg import _preconditioner

    tiny = fig2_scene.replace(t_end=2.0, outputs=[0.0, 2.0])
    lapack = pm.solve(tiny, "cvode-gmres", backend="numpy", rtol=1e-7, atol=1e-10)
    first_use = not banded.numba_ready()
    monkeypatch.setattr(_preconditioner, "COMPILED_FROM_UNKNOWNS", 0)
    runs = [pm.solve(tiny, "cvode-gmres", backend="numpy", rtol=1e-7, atol=1e-10) for _ in range(2)]
    assert ("banded (numba)" in runs[0].compile_times) == first_use
    assert "banded (numba)" not in runs[1].compile_times and runs[1].stats["compile_time"] == 0.0
    for run in runs:  # the preconditioners agree to round-off: the same steps, the same solution
        np.testing.assert_allclose(run.phi, lapack.phi, rtol=0, atol=1e-7 * np.abs(lapack.phi).max())
        assert abs(run.stats["steps"] - lapack.stats["steps"]) <= 1
        assert abs(run.stats["linear_solves"] - lapack.stats["linear_solves"]) <= 0.05 * lapack.stats["linear_solves"]
        assert run.partition_error.max() <= 1e-9


def test_compiled_loops_refuse_arrays_of_the_wrong_shape():
    """The kernels check no bounds, so their wrappers check every shape."""
    bands, gamma = _jacobian_bands(9, 6, 3)
    factors, _ = banded.numba_factor(bands, gamma)
    with pytest.raises(ValueError, match="r, w: shapes"):
        banded.numba_solve(factors, np.ones(13), np.ones(2))
    with pytest.raises(ValueError, match="out: needs .* shape \\(12,\\)"):
        banded.numba_solve(factors, np.ones(12), np.ones(2), out=np.empty((6, 2)))
    with pytest.raises(ValueError, match="out: needs"):
        banded.numba_factor(bands, gamma, out=np.empty((6, 5, 3)))


def _separable_cases():
    from polyseg_mol.model._shear import PROFILES

    for limiter in pm.LIMITERS:
        for flux in ("consistent", "paper"):
            for shear in [n for n, cls in PROFILES.items() if cls.__module__.startswith("polyseg_mol.")]:
                for density in (None, (1.0, 1.5, 2.0)):
                    yield limiter, flux, shear, density


def test_compiled_set_up_equals_the_numpy_differences():
    """``J_sep`` by the compiled pass equals the numpy set-up's differences to their round-off
    (``eps / h`` of the largest entry), on every limiter, flux, shear profile, with and without
    densities and diffusion."""
    from polyseg_mol.linalg._preconditioner import SeparablePreconditioner

    for limiter, flux, shear, density in _separable_cases():
        for D in (0.0, 0.007):
            kw = dict(sizes=[0.5, 0.7, 1.0], density=density) if density else {}
            scene = pm.Scene.builtin("paper-fig2").replace(nz=9, limiter=limiter, flux=flux, shear=shear, D=D, **kw)
            model = pm.Model.from_scene(scene)
            y, _ = _fig2_state(scene, model, 8)
            numpy_, compiled = (SeparablePreconditioner(model, "numpy", compiled_loops=c) for c in (False, True))
            assert compiled._kernel_rhs is not None
            numpy_.setup(y)
            compiled.setup(y)
            scale = np.abs(numpy_._bands).max()
            np.testing.assert_allclose(compiled._bands, numpy_._bands, rtol=0, atol=1e-7 * scale,
                                       err_msg=f"{limiter} {flux} {shear} {density} D={D}")
