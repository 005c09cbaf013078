"""The compiled TVD loop (``tvd-jax`` and relatives) against the numpy TVD adapter.

Same schemes, same step rule, same outputs: the two must take the same
steps and agree to round-off on the paper's Fig. 2 scene (nz = 20, ns = 10).
"""

from __future__ import annotations

import numpy as np
import pytest

import polyseg_mol as pm
from polyseg_mol.integrators._tvd_jax import PROGRESS_EVERY


@pytest.mark.parametrize("method", ["tvd", "tvd-ssprk2", "tvd-ssprk3"])
def test_agrees_with_numpy_tvd(fig2_scene, solved, method):
    ref = solved(fig2_scene, method)
    res = pm.solve(fig2_scene, method=f"{method}-jax")
    np.testing.assert_array_equal(res.t, ref.t)
    assert res.stats["steps"] == ref.stats["steps"]
    assert res.stats["rhs_evals"] == ref.stats["rhs_evals"]
    assert np.max(np.abs(res.phi - ref.phi)) <= 1e-12
    assert res.stats["jac_evals"] == 0


def test_conserves_mass_and_partition(fig2_scene):
    res = pm.solve(fig2_scene, method="tvd-jax")
    model = res.model
    mass = model.mass(res.phi)
    assert np.max(np.abs(mass - mass[0])) <= 1e-12
    assert np.max(np.abs(model.partition(res.phi) - 1.0)) <= 1e-12


def test_steady_time_matches_numpy(fig2_scene, solved):
    ref = solved(fig2_scene, "tvd", steady_tol=0.01)
    res = pm.solve(fig2_scene, method="tvd-jax", steady_tol=0.01)
    assert ref.t_steady is not None and res.t_steady is not None
    assert res.t_steady == pytest.approx(ref.t_steady, rel=1e-12, abs=0)
    assert res.stats["steps"] == ref.stats["steps"]
    np.testing.assert_allclose(res.t, ref.t, rtol=1e-12, atol=0)
    assert res.t[-1] == res.t_steady
    assert np.max(np.abs(res.phi - ref.phi)) <= 1e-12


def test_max_steps_raises(fig2_scene):
    """A run its stable step predicts beyond max_steps fails before the first step, as with numpy."""
    for method in ("tvd-jax", "tvd"):
        with pytest.raises(pm.SolverError, match="steps to reach t_end = 25, more than max_steps = 3") as info:
            pm.solve(fig2_scene, method=method, max_steps=3)
        assert info.value.stats["steps"] == 0 and info.value.t_reached == 0.0


def test_reports_progress(fig2_scene, solved):
    """Progress at least every PROGRESS_EVERY steps, and the same steps as without it."""
    seen = []
    res = pm.solve(fig2_scene, method="tvd-jax", progress=seen.append)
    assert res.stats["steps"] == solved(fig2_scene, "tvd").stats["steps"]
    assert len(seen) >= -(-res.stats["steps"] // PROGRESS_EVERY)
    assert all(0 < t <= fig2_scene.t_end for t in seen) and seen[-1] == fig2_scene.t_end
    assert seen == sorted(seen)


def test_rejects_bad_options(fig2_scene):
    with pytest.raises(ValueError, match="cfl"):
        pm.solve(fig2_scene, method="tvd-jax", cfl=1.5)
    with pytest.raises(ValueError, match="rtol"):
        pm.solve(fig2_scene, method="tvd-jax", rtol=1e-6)
