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


def hand_flux(u, C, sa=0.5, sb=1.0):
    """Eq. 3.2's flux of the fines under uniform shear, written out here apart from the package."""
    return C * (sa - sb) * u * (1 - u) / (sb + (sa - sb) * u)


class WithoutC(exact._riemann.RiemannSolution):
    """The exact solution with C dropped from its flux, speeds and fan (C read as 1): what the tests at
    C != 1 must catch."""

    C = property(lambda self: 1.0, lambda self, value: None)


def fan_edges_at(C):
    """Fines below coarse at C: the fan's edges are the hand flux's slopes at 0 and 1."""
    R = exact.riemann(two_states(0.0, 1.0, C=C))
    h = 1e-6
    slopes = [(hand_flux(u + h, C) - hand_flux(u - h, C)) / (2 * h) for u in (0.0, 1.0)]
    assert R.waves == pytest.approx(slopes, rel=1e-6)


def fan_runs_converge_at(C, nz=(100, 200)):
    """tvd-ssprk3 runs converge at first order to the fan's exact cell averages (pure states at the
    walls: no wave starts there)."""
    t = 0.4 / C  # the waves travel C-independent distances; the fastest reaches z = 0.9
    l1 = []
    for n in nz:
        scene = two_states(0.0, 1.0, nz=n, C=C, t_end=t, outputs=[0.0, t])
        l1.append(exact.error(exact.riemann(scene), pm.solve(scene, "tvd-ssprk3"), times=[t]).l1)
    assert l1[-1] < 0.005 and 1.7 < l1[0] / l1[1] < 2.3, l1  # measured 0.0042 and 0.0021


def shock_speed_at(C):
    """A mixture of 0.8 fines below 0.3: a shock at the hand flux's Rankine-Hugoniot speed."""
    (speed,) = exact.riemann(two_states(0.8, 0.3, C=C)).waves
    assert speed == pytest.approx((hand_flux(0.8, C) - hand_flux(0.3, C)) / (0.8 - 0.3), rel=1e-12)


def shock_run_agrees_at(C, nz=200):
    """The shock of 0.8 below 0.3 in a tvd-ssprk3 run and in the exact solution.  The walls start waves
    at once (their states are not pure), so the two are compared through the fines' volume in a window
    the walls' waves have not reached at t = 0.5 / C (the bottom one moves up at 2 C / 3, the top one
    down at 0.41 C): the solver is conservative, so that volume places the shock to round-off however
    the scheme smears it."""
    t = 0.5 / C
    scene = two_states(0.8, 0.3, nz=nz, C=C, t_end=t, outputs=[0.0, t])
    run = pm.solve(scene, "tvd-ssprk3").phi[-1][:, 0]
    window = slice(int(0.375 * nz), int(0.75 * nz))
    volume = run[window].sum() / nz
    assert exact.riemann(scene).cell_averages(nz, t)[window, 0].sum() / nz == pytest.approx(volume, abs=1e-9)
    # the shock moved by speed t (C-independent), which the window's volume shows: 0.8 below, 0.3 above
    moved = (volume + 0.8 * 0.375 - 0.3 * 0.75) / (0.8 - 0.3) - 0.5
    assert moved == pytest.approx(t * (hand_flux(0.8, C) - hand_flux(0.3, C)) / (0.8 - 0.3), abs=1e-9)


CHECKS_AT_C = [fan_edges_at, fan_runs_converge_at, shock_speed_at, shock_run_agrees_at]


@pytest.mark.parametrize("C", [0.3, 2.5])
def test_riemann_at_other_C_against_the_hand_flux_and_runs(C):
    for check in CHECKS_AT_C:
        check(C)


@pytest.mark.parametrize("check", CHECKS_AT_C)
def test_each_check_at_other_C_catches_C_dropped_from_the_exact_solution(check, monkeypatch):
    monkeypatch.setattr(exact._riemann, "RiemannSolution", WithoutC)
    for C in (0.3, 2.5):
        with pytest.raises((AssertionError, ValueError)):  # ValueError: a run's time past its validity
            check(C)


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


@pytest.mark.parametrize("C", [1.0, 2.5])
def test_walls_start_shocks_from_pure_layers_when_their_states_are_mixed(C):
    """No grains cross the walls, so a mixed lower state grows a layer of pure fines on the base and a mixed
    upper state one of pure coarse grains under the surface, each behind a shock at the hand flux's
    Rankine-Hugoniot speed; the solution holds until the first two waves meet."""
    lower, upper = 0.8, 0.3
    R = exact.riemann(two_states(lower, upper, C=C))
    base, surface = -hand_flux(lower, C) / (1 - lower), hand_flux(upper, C) / upper
    assert R.wall_waves == pytest.approx((base, surface), rel=1e-12)
    assert base == pytest.approx(2 * C / 3) and surface == pytest.approx(-7 * C / 17)
    (shock,) = R.waves
    assert R.valid_until == pytest.approx(min(0.5 / (base - shock), 0.5 / (shock - surface)), rel=1e-12)
    t = 0.9 * R.valid_until
    z = np.array([0.99 * base * t, 1.01 * base * t, 0.5 + shock * t - 0.01, 0.5 + shock * t + 0.01,
                  0.99 * (1 + surface * t), 1.01 * (1 + surface * t)])
    np.testing.assert_array_equal(R.phi(z, t)[:, 0], [1.0, lower, lower, upper, upper, 0.0])
    averages = R.cell_averages(1000, t)[:, 0]
    assert averages.mean() == pytest.approx((lower + upper) / 2, abs=1e-14)  # no fines cross a wall
    # piecewise constant: the averages are the point values but in the three cells that hold a shock
    assert np.count_nonzero(np.abs(averages - R.phi((np.arange(1000) + 0.5) / 1000, t)[:, 0]) > 1e-12) <= 3
    # one mixed state alone: the walls' layers meet each other first
    uniform = exact.riemann(two_states(0.6, 0.6, C=C))
    assert uniform.valid_until == pytest.approx(1 / (-hand_flux(0.6, C) / 0.4 - hand_flux(0.6, C) / 0.6))


def test_runs_of_mixed_states_converge_to_the_exact_solution_with_its_wall_layers():
    """0.8 fines below 0.3 (C = 1, t = 0.4): the run's bottom cell is pure fines, as in the exact solution,
    and the L1 error falls at first order in dz (three shocks; the exact solution without the walls' layers
    left it at 0.206 on every grid)."""
    t, l1 = 0.4, {}
    for nz in (50, 100, 200, 400):
        scene = two_states(0.8, 0.3, nz=nz, t_end=t, outputs=[0.0, t])
        run = pm.solve(scene, "tvd")
        R = exact.riemann(scene)
        for cell, pure in ((0, 1.0), (-1, 0.0)):
            assert R.cell_averages(nz, t)[cell, 0] == pytest.approx(pure, abs=1e-14)
            assert run.phi[-1][cell, 0] == pytest.approx(pure, abs=1e-4)
        l1[nz] = exact.error(R, run, times=[t]).l1
    assert all(0.1 < nz * e < 0.4 for nz, e in l1.items()), l1  # measured 0.19 to 0.33
    assert l1[50] / l1[400] > 4, l1  # measured 5.0: order 0.77 over the three halvings, shocks' phase noise
