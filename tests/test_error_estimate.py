"""Error estimates of a run (``estimate_error``) against true errors, their failure paths and their records."""

import functools
import math
import pickle

import numpy as np
import pytest

import polyseg_mol as pm
from polyseg_mol import exact
from polyseg_mol.accuracy._space import restrict
from polyseg_mol.model._norms import largest_norm


def drift(nz=32, **changes):
    fields = dict(s_min=0.5, s_max=1.0, ns=3, C=0.5, D=0.02, manufactured="drift", t_end=0.3,
                  outputs=[0.0, 0.15, 0.3], nz=nz, limiter="vanalbada")
    return pm.Scene(**{**fields, **changes})


def two_states(lower, upper, nz=32, t_end=0.1):
    layers = [{"top": 0.5, "fractions": [lower, 1 - lower]}, {"top": 1.0, "fractions": [upper, 1 - upper]}]
    return pm.Scene(sizes=(0.5, 1.0), mixture="layered", layers=layers, C=1.0, D=0.0, shear="uniform", nz=nz,
                    t_end=t_end, outputs=[0.0, t_end / 2, t_end])


@functools.cache
def estimated(method, **options):
    return pm.solve(drift(), method, estimate_error=True, **options)


@functools.cache
def same_grid_reference():
    """The drift scene's semi-discrete solution, converged in time (cvode far below the runs' tolerances)."""
    return pm.solve(drift(), "cvode", rtol=1e-11, atol=1e-13)


def within_3x(estimate, true):
    return estimate is not None and true / 3 <= estimate <= 3 * true


@pytest.mark.parametrize("method, options", [("cvode", {"rtol": 1e-5, "atol": 1e-9}), ("tvd", {"cfl": 0.4})])
def test_time_and_total_estimates_against_true_errors(method, options):
    r = estimated(method, **options)
    reference = same_grid_reference()
    true_time = largest_norm(r.phi - reference.phi, r.weights, r.model.grid.dz, "max")
    estimate = r.error_estimate
    assert within_3x(estimate.time.value, true_time), (estimate.time.value, true_time)
    solution = exact.manufactured(r.scene)
    true_space = exact.error(solution, reference).max
    assert within_3x(estimate.space.value, true_space), (estimate.space.value, true_space)
    # the parts' sum bounds the total error (errors of opposite signs may cancel in the run)
    true_total = exact.error(solution, r).max
    assert true_total / 3 <= estimate.total <= 3 * (true_time + true_space), (estimate.total, true_total)
    assert estimate.norm == "max" and estimate.quantity == "phi"
    for part in (estimate.time, estimate.space):
        assert part.how and part.runs and part.wall_time == pytest.approx(sum(x["wall_time"] for x in part.runs))
        assert part.cost == pytest.approx(part.wall_time / r.stats["wall_time"])
    assert [x["nz"] for x in estimate.space.runs] == [16, 8]
    assert estimate.time.runs[0]["nz"] == 32 and estimate.time.runs[0]["method"] == method


def test_tighter_and_looser_runs_are_the_ones_described():
    adaptive = estimated("cvode", rtol=1e-5, atol=1e-9).error_estimate.time
    assert adaptive.runs[0]["rtol"] == pytest.approx(1e-5 / 3) and adaptive.runs[0]["atol"] == pytest.approx(1e-9 / 3)
    explicit = estimated("tvd", cfl=0.4).error_estimate.time
    assert [x["cfl"] for x in explicit.runs] == [pytest.approx(0.8)]  # 1.6 is not allowed: no third run
    assert explicit.order == 1 and explicit.observed_order is None


def test_stats_keys_and_records_survive_save_load_and_pickle(tmp_path):
    r = estimated("tvd", cfl=0.4)
    assert r.stats["estimate_wall_time"] == pytest.approx(r.error_estimate.time.wall_time
                                                           + r.error_estimate.space.wall_time)
    assert r.stats["estimate_time_cost"] == r.error_estimate.time.cost
    assert r.stats["estimate_space_cost"] == r.error_estimate.space.cost
    assert pm.load(r.save(tmp_path / "r.nc")) == r
    assert pickle.loads(pickle.dumps(r)) == r
    time_only = pm.estimate_error(r, parts=("time",), norm="l1")
    assert time_only.error_estimate.space is None and "estimate_space_cost" not in time_only.stats
    assert time_only.error_estimate.norm == "l1"
    assert "time:" in str(time_only.error_estimate) and "space:" not in str(time_only.error_estimate)


def test_failed_tighter_run_falls_back_to_a_same_grid_reference():
    scene = drift(nz=8)
    r = pm.solve(scene, "cvode", rtol=1e-5, atol=1e-9)
    # the tighter run needs more steps than the run took: its step limit makes it fail
    capped = pm.solve(scene, "cvode", rtol=1e-5, atol=1e-9, max_steps=r.stats["steps"])
    estimate = pm.estimate_error(capped).error_estimate
    assert "could not be made" in estimate.time.note and estimate.time.order is None
    assert [(x["method"], x["rtol"]) for x in estimate.time.runs] == [("cvode", 1e-10)]
    converged = pm.solve(scene, "cvode", rtol=1e-11, atol=1e-13)
    true_time = largest_norm(capped.phi - converged.phi, capped.weights, capped.model.grid.dz, "max")
    assert within_3x(estimate.time.value, true_time), (estimate.time.value, true_time)
    # nz = 8: the coarsest grid would have 2 cells
    assert estimate.space.value is None and "too small" in estimate.space.note
    assert estimate.total is None and "no estimate" in str(estimate)


def test_steps_set_by_the_outputs_fall_back_to_a_same_grid_reference():
    """On 4 cells the stable step is longer than the outputs' spacing: a looser cfl changes nothing."""
    scene = drift(nz=4)
    r = pm.solve(scene, "tvd", t_eval=np.linspace(0.0, 0.3, 31))
    time_part = pm.estimate_error(r, parts="time").error_estimate.time
    assert "output times" in time_part.note and time_part.runs[0]["steps"] == r.stats["steps"]
    converged = pm.solve(scene, "cvode", t_eval=r.t, rtol=1e-11, atol=1e-13)
    true_time = largest_norm(r.phi - converged.phi, r.weights, r.model.grid.dz, "max")
    assert true_time > 0 and within_3x(time_part.value, true_time), (time_part.value, true_time)


def test_not_in_the_asymptotic_range_gives_no_number():
    """A shock's max-norm error does not fall with the grid (a cell straddles it): no order, no number."""
    r = pm.solve(two_states(0.8, 0.3), "cvode", rtol=1e-6)
    space = pm.estimate_error(r, parts="space").error_estimate.space
    assert space.value is None and "asymptotic" in space.note


def test_a_state_every_grid_represents_exactly_has_no_space_error():
    """Fines below coarse grains at D = 0 with the interface on a cell face: steady on every grid."""
    r = pm.solve(two_states(1.0, 0.0, nz=16), "tvd")
    space = pm.estimate_error(r, parts=("space",)).error_estimate.space
    assert space.value is not None and space.value < 1e-6 and "exactly" in space.note


def test_restriction_is_conservative_averaging_by_overlap():
    rng = np.random.default_rng(3)
    phi = rng.random((2, 12, 3))
    np.testing.assert_allclose(restrict(phi, 4), phi.reshape(2, 4, 3, 3).mean(axis=2), rtol=1e-13)
    # 12 cells onto 5: cell averages of the piecewise-constant state, integrals kept
    five = restrict(phi, 5)
    np.testing.assert_allclose(five.mean(axis=1), phi.mean(axis=1), rtol=1e-13)
    # the first coarse cell [0, 0.2] covers fine cells 0, 1 and 0.4 of cell 2 (width 1/12)
    np.testing.assert_allclose(five[:, 0], (phi[:, 0] + phi[:, 1] + 0.4 * phi[:, 2]) / 2.4, rtol=1e-13)


@pytest.mark.parametrize("kwargs, match", [
    ({"result": "run"}, "result: expected a polyseg_mol.Result"),
    ({"parts": ()}, "parts: a non-empty"),
    ({"parts": ("time", "grid")}, "parts: a non-empty"),
    ({"parts": 3}, "parts: a sequence"),
    ({"norm": "linf"}, "norm: one of"),
])
def test_bad_input(kwargs, match):
    result = kwargs.pop("result", None) or estimated("tvd", cfl=0.4)
    with pytest.raises(ValueError, match=match):
        pm.estimate_error(result, **kwargs)


def test_steady_stop_compares_the_outputs_up_to_the_steady_time():
    scene = two_states(1.0, 0.0, nz=16, t_end=1.0)
    r = pm.solve(scene, "cvode", rtol=1e-6, steady_tol=1e-3)
    assert r.t_steady is not None and r.t[-1] <= 1.0
    estimate = pm.estimate_error(r, parts="time").error_estimate.time
    assert estimate.value is not None and math.isfinite(estimate.value)
