"""Riemann solutions against an independent Osher minimisation and Gray & Thornton's (2005) closed forms;
the error norms of runs against exact references."""

import math

import numpy as np
import pytest

import polyseg_mol as pm
from polyseg_mol import exact


def two_states(lower, upper, sizes=(0.5, 1.0), nz=40, **changes):
    layers = [{"top": 0.5, "fractions": [lower, 1 - lower]}, {"top": 1.0, "fractions": [upper, 1 - upper]}]
    fields = dict(sizes=sizes, mixture="layered", layers=layers, C=1.0, D=0.0, shear="uniform", nz=nz,
                  t_end=0.2, outputs=[0.0, 0.1, 0.2])
    return pm.Scene(**{**fields, **changes})


@pytest.mark.parametrize("lower, upper", [(0.0, 1.0), (0.2, 0.9), (1.0, 0.0), (0.8, 0.3), (0.4, 0.4)])
def test_osher_formula_by_brute_force(lower, upper):
    """Osher's argmin/argmax of f(u) - xi u over a fine grid of states, without using convexity."""
    R = exact.riemann(two_states(lower, upper))
    u = np.linspace(min(lower, upper), max(lower, upper), 200_001)
    f = R.flux(u)
    for xi in np.linspace(-0.8, 1.2, 41):
        g = f - xi * u
        brute = u[np.argmin(g)] if lower <= upper else u[np.argmax(g)]
        assert abs(R.similarity(xi) - brute) < 2e-5, xi


def test_fines_over_coarse_is_gray_thornton_fan_in_the_logistic_limit():
    """GT (2005): Phi = 1/2 + xi / (2 q) in the fan |xi| < q, with q = C (s_b - s_a) / s_b."""
    eps = 1e-5
    R = exact.riemann(two_states(0.0, 1.0, sizes=(1 - eps, 1.0)))
    q = eps
    assert R.waves[0] == pytest.approx(-q, rel=3 * eps) and R.waves[1] == pytest.approx(q, rel=3 * eps)
    xi = np.linspace(-0.9 * q, 0.9 * q, 19)
    np.testing.assert_allclose(R.similarity(xi), 0.5 + xi / (2 * q), atol=3 * eps)
    assert R.valid_until == pytest.approx(0.5 / q, rel=3 * eps)


@pytest.mark.parametrize("lower, upper", [(0.8, 0.3), (1.0, 0.0), (0.6, 0.1)])
def test_shock_speed_is_gray_thornton_in_the_logistic_limit(lower, upper):
    """GT (2005): the shock between Phi- below and Phi+ above moves at -q (1 - Phi- - Phi+)."""
    eps = 1e-5
    R = exact.riemann(two_states(lower, upper, sizes=(1 - eps, 1.0)))
    (speed,) = R.waves
    assert speed == pytest.approx(-eps * (1 - lower - upper), rel=3 * eps, abs=1e-15)


def test_exact_cell_averages_conserve_and_match_point_values():
    R = exact.riemann(two_states(0.0, 1.0))
    t = 0.3
    averages = R.cell_averages(1000, t)
    # the volume of fines is conserved while no wave has reached a wall
    assert averages[:, 0].mean() == pytest.approx(0.5, abs=1e-14)
    mid = (np.arange(1000) + 0.5) / 1000
    assert np.max(np.abs(averages[:, 0] - R.phi(mid, t)[:, 0])) < 2e-3  # a cell of the fan's curvature


def test_validity_ends_when_a_wave_reaches_a_wall():
    R = exact.riemann(two_states(0.0, 1.0))
    # speeds f'(0) = C (s_a / s_b - 1) = -0.5, f'(1) = C (s_b / s_a - 1) = 1 from z0 = 0.5
    assert R.waves == pytest.approx((-0.5, 1.0))
    assert R.valid_until == pytest.approx(0.5)
    with pytest.raises(ValueError, match="holds for 0 <= t <= 0.5"):
        R.cell_averages(10, 0.6)
    assert exact.riemann(two_states(1.0, 0.0)).valid_until == math.inf  # segregated: a standing shock


@pytest.mark.parametrize("change, message", [({"shear": "bagnold"}, "shear"), ({"D": 0.01}, "physics.D"),
                                             ({"density": (1.0, 2.0)}, "density")])
def test_riemann_refuses_other_problems(change, message):
    with pytest.raises(pm.SceneError, match=message):
        exact.riemann(two_states(0.0, 1.0, **change))


def test_error_norms_of_a_run_fall_at_first_order():
    R = exact.riemann(two_states(0.0, 1.0, nz=50))
    l1 = [exact.error(R, pm.solve(two_states(0.0, 1.0, nz=nz), "tvd-ssprk3")).l1 for nz in (50, 100, 200)]
    orders = np.log2(np.array(l1[:-1]) / l1[1:])
    assert np.all((orders > 0.85) & (orders < 1.3)), orders


def test_error_norms_by_hand():
    R = exact.riemann(two_states(0.2, 0.9, nz=20))
    result = pm.solve(two_states(0.2, 0.9, nz=20), "tvd")
    norms = exact.error(R, result)
    np.testing.assert_array_equal(norms.t, result.t)
    e = result.phi[-1] - R.cell_averages(20, 0.2)
    assert norms.l1_t[-1] == pytest.approx(np.abs(e).sum() / 20, rel=1e-14)
    assert norms.l2_t[-1] == pytest.approx(np.sqrt((e**2).sum() / 20), rel=1e-14)
    assert norms.max_t[-1] == pytest.approx(np.abs(e).max(), rel=1e-14)
    assert norms.l1 == norms.l1_t.max() and norms.max_t[0] < 1e-14
    sbar = exact.error(R, result, quantity="sbar", times=[0.2])
    assert sbar.max == pytest.approx(np.abs(e @ result.s).max(), rel=1e-14)


def test_error_refuses_mismatches():
    R = exact.riemann(two_states(0.0, 1.0))
    other = pm.solve(two_states(0.0, 1.0, C=2.0), "tvd")
    with pytest.raises(ValueError, match="different problem"):
        exact.error(R, other)
    with pytest.raises(ValueError, match="initial state differs"):
        exact.error(R, pm.solve(two_states(0.2, 1.0), "tvd"))
    result = pm.solve(two_states(0.0, 1.0), "tvd")
    with pytest.raises(ValueError, match="not an output time"):
        exact.error(R, result, times=[0.15])
    with pytest.raises(ValueError, match="quantity"):
        exact.error(R, result, quantity="mass")
