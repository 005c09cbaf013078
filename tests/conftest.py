"""Shared scenes, cached runs and random states for the test suite.

Runs are memoised for the whole session (``solved``), so the conservation,
operator and I/O tests reuse the same integrations instead of repeating them.
"""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile

import numpy as np
import pytest
from hypothesis import settings

import polyseg_mol as pm

# Property-based tests (test_properties.py) draw the same examples on every run, CI included:
# derandomised, no example database, no per-example deadline (the first solve of a method loads it).
settings.register_profile("polyseg", derandomize=True, database=None, deadline=None, print_blob=True)
settings.load_profile("polyseg")

# Compiled programs go to a cache of this session's own, never the user's (tests that count
# cache hits use directories of their own).
os.environ["POLYSEG_CACHE_DIR"] = tempfile.mkdtemp(prefix="polyseg-test-cache-")
atexit.register(shutil.rmtree, os.environ["POLYSEG_CACHE_DIR"], ignore_errors=True)

# Inverse grading for sizes [0.5, 1]: large grains in the bottom half, fines on top.
INVERSE_LAYERS = ({"top": 0.5, "fractions": [0.0, 1.0]}, {"top": 1.0, "fractions": [1.0, 0.0]})
# The same for 10 bins on [0.5, 1]: coarse half of the bins below, fine half above.
INVERSE_BIN_LAYERS = ({"top": 0.5, "s_range": [0.75, 1.0]}, {"top": 1.0, "s_range": [0.5, 0.75]})


@pytest.fixture(scope="session")
def fig2_scene():
    """Paper Fig. 2: 10 bins on [0.5, 1], C = 0.2, D = 0.007, t_end = 25."""
    return pm.Scene.builtin("paper-fig2")


@pytest.fixture(scope="session")
def bi_scene():
    """Paper Fig. 4(a) bimixture: sizes [0.5, 1], Phi_a = 0.5, C = 1, D = 0, t_end = 30."""
    scene = pm.Scene.builtin("fig4a")
    assert scene.D == 0.0 and scene.sizes == (0.5, 1.0)
    return scene


@pytest.fixture(scope="session")
def inverse_bi_scene():
    """Layered bimixture with fines on top (unstable), D = 0, C = 1."""
    return pm.Scene(name="inverse-bi", sizes=[0.5, 1.0], mixture="layered", layers=INVERSE_LAYERS,
                    C=1.0, D=0.0, t_end=5.0)


@pytest.fixture(scope="session")
def inverse_bin_scene():
    """Layered 10-bin mixture built from s_range layers, fines on top, D = 0, C = 1."""
    return pm.Scene(name="inverse-bins", s_min=0.5, s_max=1.0, ns=10, mixture="layered",
                    layers=INVERSE_BIN_LAYERS, C=1.0, D=0.0, t_end=5.0)


@pytest.fixture(scope="session")
def solved():
    """``solved(scene, method="tvd", t_eval=None, **options)``, memoised per session."""
    cache: dict = {}

    def run(scene, method="tvd", t_eval=None, **options):
        key_t = None if t_eval is None else tuple(float(t) for t in np.asarray(t_eval).ravel())
        key = (scene, method, key_t, tuple(sorted(options.items())))
        if key not in cache:
            cache[key] = pm.solve(scene, method=method, t_eval=t_eval, **options)
        return cache[key]

    return run


@pytest.fixture(scope="session")
def random_state():
    """``random_state(model, rng, sparse=0.0)``: random valid phi, normalised per cell.

    ``sparse`` is the probability that an entry is exactly zero (sharp
    fronts and empty classes); every cell keeps some material.
    """

    def make(model, rng, sparse=0.0):
        phi = rng.random((model.nz, model.ns)) ** 2
        if sparse:
            phi = np.where(rng.random(phi.shape) < sparse, 0.0, phi)
            empty = phi.sum(axis=1) == 0
            phi[empty, rng.integers(model.ns, size=int(empty.sum()))] = 1.0
        return phi / (phi @ model.sizes.w)[:, None]

    return make
