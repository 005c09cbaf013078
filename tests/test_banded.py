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
