"""Observed orders of accuracy: a long study, run with ``pytest -m slow``.

Temporal: the TVD schemes at halving ``cfl`` on a fixed grid, against SSPRK3 at
a tiny ``cfl`` (forward Euler 1, SSPRK2 2, SSPRK3 3).  Spatial: the smooth van
Albada limiter on grids refined by 2, against a fine grid whose cell averages
are averaged onto the coarse cells (second order away from extrema).  Both on
a smooth, diffusive bimixture, whose solution stays smooth.
"""

from __future__ import annotations

import numpy as np
import pytest

import polyseg_mol as pm

pytestmark = pytest.mark.slow

SMOOTH = pm.Scene(name="smooth-bi", sizes=[0.6, 1.0], fractions=[0.5, 0.5], C=0.5, D=0.02,
                  limiter="vanalbada", nz=40, t_end=0.5, outputs=[0.0, 0.5])


def _orders(errors):
    errors = np.asarray(errors)
    return np.log2(errors[:-1] / errors[1:])


@pytest.mark.parametrize(("method", "order"), [("tvd", 1), ("tvd-ssprk2", 2), ("tvd-ssprk3", 3)])
def test_temporal_order_of_the_tvd_schemes(method, order):
    ref = pm.solve(SMOOTH, "tvd-ssprk3-jax", cfl=0.005).phi[-1]
    cfls = [0.4, 0.2, 0.1]
    errors = [np.abs(pm.solve(SMOOTH, f"{method}-jax", cfl=c).phi[-1] - ref).max() for c in cfls]
    observed = _orders(errors)
    print(f"{method}: errors {errors}, observed orders {observed}")
    assert np.all(observed > order - 0.3), observed


def _coarsened(phi, factor):
    return phi.reshape(phi.shape[0] // factor, factor, -1).mean(axis=1)


def test_spatial_order_of_a_smooth_limiter():
    fine_nz = 640
    ref = pm.solve(SMOOTH.replace(nz=fine_nz), "tvd-ssprk3-jax", cfl=0.2).phi[-1]
    grids = [20, 40, 80]
    errors = [np.abs(pm.solve(SMOOTH.replace(nz=nz), "tvd-ssprk3-jax", cfl=0.2).phi[-1]
                     - _coarsened(ref, fine_nz // nz)).mean() for nz in grids]
    observed = _orders(errors)
    print(f"van Albada: L1 errors {errors} at nz = {grids}, observed orders {observed}")
    assert np.all(observed > 1.6), observed
