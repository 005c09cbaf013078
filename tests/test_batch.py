"""``pm.solve_batch``: the points of one skeleton in one vmapped program give ``pm.sweep``'s Dataset.

The sweep here runs ``tvd``, the numpy scheme whose numbers ``tvd-jax`` reproduces step for step
(tests/test_tvd_jax.py), so that the test compiles one program, the batch's;
comparisons/bench_batch.py compares a batch with a sweep of the same compiled method on 256 points.
"""

import math

import numpy as np
import pytest

import polyseg_mol as pm

BI = pm.Scene.builtin("fig4b").replace(nz=10)
FRACTIONS = [[0.2, 0.8], [0.6, 0.4]]
CS = [0.8, 1.0, 1.3]
VARY = {"mixture.fractions": FRACTIONS, "physics.C": CS}
OUTPUTS = ["segregation_time", "phi", "sbar", "mass_error", "partition_error", "min_phi", "t_final"]
METHOD = "tvd-jax"  # one stage: the shortest compilation (the stages' code is the one whole-run function's)
#: the statistics a numpy run counts otherwise: its min_phi is over every step, a compiled run's over its calls
NOT_COMPARED = ("wall_time", "compile_time", "peak_rss_mb", "min_phi", "method")


@pytest.fixture(scope="module")
def both():
    """The batch and the sweep (one point after another in this process) of the same six points."""
    batch = pm.solve_batch(BI, VARY, method=METHOD, outputs=OUTPUTS)
    sweep = pm.sweep(BI, VARY, method="tvd", cfl=0.4, outputs=OUTPUTS, workers=0)  # tvd-jax's default cfl
    return batch, sweep


def test_batch_is_the_sweeps_dataset(both):
    batch, sweep = both
    assert set(batch.data_vars) == set(sweep.data_vars)
    assert set(batch.coords) == set(sweep.coords)
    assert set(batch.attrs) == set(sweep.attrs)
    assert batch.attrs["source"] == "polyseg_mol.solve_batch" and batch.attrs["methods"] == METHOD
    assert (batch.method.values == METHOD).all()
    for name in batch.coords:
        np.testing.assert_array_equal(batch[name].values, sweep[name].values)
    for name in sweep.data_vars:
        assert batch[name].dims == sweep[name].dims, name
        if name in NOT_COMPARED:
            assert name == "method" or np.all(np.isfinite(batch[name].values)), name
        elif sweep[name].dtype == object:
            np.testing.assert_array_equal(batch[name].values, sweep[name].values)
        else:
            np.testing.assert_allclose(batch[name].values, sweep[name].values, rtol=0, atol=1e-12, err_msg=name)
    # the smallest phi at the calls' ends and outputs: between the smallest at every step's end and at the outputs
    assert np.all(batch.min_phi.values >= sweep.min_phi.values - 1e-12)
    assert np.all(batch.min_phi.values <= np.nanmin(batch.phi.values, axis=(-3, -2, -1)) + 1e-12)
    assert (batch.status.values == "ok").all()
    assert np.all(batch.segregation_time.values > 0)  # every point reached the steady criterion


def test_a_failing_point_is_a_solver_error_and_the_others_are_unchanged(both):
    """A point whose step budget is too small fails alone: the batch (the same shapes, so the same
    compiled program) gives it status solver_error and NaN quantities, as the sweep does."""
    _, sweep = both
    pairs = [(f, c) for f in FRACTIONS for c in CS]
    vary = {"mixture.fractions": [f for f, _ in pairs], "physics.C": [c for _, c in pairs],
            "max_steps": [10, *[1_000_000] * (len(pairs) - 1)]}
    batch = pm.solve_batch(BI, vary, method=METHOD, zip=True, outputs=OUTPUTS)
    assert list(batch.status.values) == ["solver_error"] + ["ok"] * (len(pairs) - 1)
    assert "max_steps" in batch.message.values[0] and METHOD in batch.message.values[0]
    assert math.isnan(batch.segregation_time.values[0]) and np.isnan(batch.phi.values[0]).all()
    flat = sweep.stack(point_=("mixture__fractions", "physics__C"))  # C order, as the pairs
    for name in ("segregation_time", "sbar", "steps"):
        np.testing.assert_allclose(batch[name].values[1:], flat[name].transpose("point_", ...).values[1:],
                                   rtol=0, atol=1e-12)


def test_a_field_that_changes_the_skeleton_is_refused_by_name():
    with pytest.raises(ValueError, match=r"'grid.nz' changes the compiled program's skeleton \(nz 8 -> 10\)"):
        pm.solve_batch(BI, {"physics.C": [1.0], "grid.nz": [8, 10]})
    with pytest.raises(ValueError, match="'physics.D' changes"):  # a diffusion term where D > 0
        pm.solve_batch(BI, {"physics.D": [0.0, 0.01]})


def test_other_methods_and_settings_are_refused():
    with pytest.raises(ValueError, match="tvd-jax, tvd-ssprk2-jax, tvd-ssprk3-jax; got 'cvode'"):
        pm.solve_batch(BI, VARY, method="cvode")
    with pytest.raises(ValueError, match="a point has 'tvd'"):
        pm.solve_batch(BI, {"method": ["tvd-jax", "tvd"]})
    with pytest.raises(ValueError, match="rtol/atol"):
        pm.solve_batch(BI, {"rtol": [1e-6]})
    with pytest.raises(ValueError, match="option 'backend' is not understood"):
        pm.solve_batch(BI, {"backend": ["numba"]})
    with pytest.raises(ValueError, match="cfl: both swept and given"):
        pm.solve_batch(BI, {"cfl": [0.2]}, cfl=0.3)
    with pytest.raises(ValueError, match="one compiled program runs one scheme"):
        pm.solve_batch(BI, {"method": ["tvd-jax", "tvd-ssprk3-jax"]})
    with pytest.raises(ValueError, match="workers: solve_batch takes the settings"):
        pm.solve_batch(BI, VARY, workers=2)
