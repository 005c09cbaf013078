"""The diffrax adapter: accuracy against a tight TVD reference, conservation,
steady-state event, loud failure, structured linear solvers, compile caching.

Compilations dominate the run time (5-25 s each on a CPU), so every solve
that a test needs is made once in a module-scoped fixture and shared.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import polyseg_mol as pm
from polyseg_mol import integrators as _integrators
from polyseg_mol.integrators.diffrax._integrator import DENSE_MAX
from polyseg_mol.model._model import model_and_initial_state

METHODS = ("diffrax-kvaerno5", "diffrax-kencarp4", "diffrax-tsit5")
RTOL = 1e-8
STEP_BUDGET = 5000  # as in test_stiff_integrators: the runs share its compiled programs


@pytest.fixture(scope="module")
def fig2():
    return pm.Scene.builtin("paper-fig2")


@pytest.fixture(scope="module")
def reference(fig2):
    return pm.solve(fig2, "tvd-ssprk3", cfl=0.05)


@pytest.fixture(scope="module")
def solutions(fig2):
    return {m: pm.solve(fig2, m, rtol=RTOL, max_steps=STEP_BUDGET) for m in METHODS}


@pytest.fixture(scope="module")
def bidisperse():
    """D = 0 bimixture of the paper's Fig. 4(a), nz = 20."""
    return pm.Scene.builtin("fig4a")


@pytest.mark.parametrize("method", METHODS)
def test_agrees_with_tight_tvd_reference(method, solutions, reference):
    r = solutions[method]
    np.testing.assert_array_equal(r.t, [0.0, 2.0, 5.0, 25.0])
    err = np.abs(r.phi - reference.phi).max(axis=(1, 2))
    assert err.max() < 1e-4, err


@pytest.mark.parametrize("method", METHODS)
def test_conserves_mass_and_partition(method, solutions):
    r = solutions[method]
    mass = r.model.mass(r.phi)
    assert np.abs(mass - mass[0]).max() < 1e-10
    assert np.abs(r.model.partition(r.phi) - 1.0).max() < 1e-10


@pytest.mark.parametrize("method", METHODS)
def test_stats_are_unified(method, solutions):
    s = solutions[method].stats
    assert set(s) >= set(_integrators.STAT_KEYS)
    assert s["steps"] > 0 and isinstance(s["rejected_steps"], int)
    assert s["wall_time"] > 0
    if method == "diffrax-tsit5":
        assert s["jac_evals"] == 0
        assert s["rhs_evals"] == 6 * (s["steps"] + s["rejected_steps"]) + 2
    else:
        assert s["jac_evals"] == s["steps"] + s["rejected_steps"]
        assert s["rhs_evals"] is None and s["linear_solves"] is None  # not exposed by diffrax


def test_rhs_formula_matches_exact_count(solutions, fig2):
    """Tsit5's formula against host-callback counting of every evaluation."""
    counted = pm.solve(fig2, "diffrax-tsit5", rtol=RTOL, count_evals=True)
    assert counted.stats["steps"] == solutions["diffrax-tsit5"].stats["steps"]
    assert counted.stats["rhs_evals"] == solutions["diffrax-tsit5"].stats["rhs_evals"]


def test_rerun_and_new_tolerances_do_not_recompile(solutions, fig2):
    assert solutions["diffrax-tsit5"].stats["compile_time"] > 0
    again = pm.solve(fig2, "diffrax-tsit5", rtol=RTOL, max_steps=STEP_BUDGET)
    assert again.stats["compile_time"] == 0.0
    np.testing.assert_array_equal(again.phi, solutions["diffrax-tsit5"].phi)
    looser = pm.solve(fig2, "diffrax-tsit5", rtol=1e-5, atol=1e-7, max_steps=STEP_BUDGET)
    assert looser.stats["compile_time"] == 0.0
    assert looser.stats["steps"] < again.stats["steps"]


@pytest.fixture(scope="module")
def steady(bidisperse):
    """The TVD segregation time and each method's run stopped by the event, solved when first asked."""
    ts = pm.segregation_time(bidisperse)  # the paper's TVD scheme
    runs: dict = {}

    def run(method):
        if method not in runs:
            runs[method] = pm.solve(bidisperse, method, rtol=RTOL, steady_tol=0.01, max_steps=STEP_BUDGET)
        return runs[method]

    return ts, run


# Kvaerno5's event program is a second 25 s compilation (its Fig. 2 program is shared with
# test_stiff_integrators): with -m slow only; the event path is checked with the other two.
STEADY_CASES = [pytest.param(m, marks=[pytest.mark.slow] if m == "diffrax-kvaerno5" else []) for m in METHODS]


@pytest.mark.parametrize("method", STEADY_CASES)
def test_steady_event_matches_segregation_time(method, steady):
    ts_tvd, run = steady
    r = run(method)
    assert math.isfinite(ts_tvd) and r.t_steady is not None
    assert abs(r.t_steady - ts_tvd) < 0.03 * ts_tvd
    # outputs after the event are dropped; the state at t_steady is appended
    assert r.t[-1] == r.t_steady and np.all(np.diff(r.t) > 0)
    assert np.all(r.t[:-1] < r.t_steady)
    assert r.steady_criterion[-1] == pytest.approx(0.01, rel=1e-6)


def test_steady_times_agree_between_methods(steady):
    _, run = steady
    times = [run(m).t_steady for m in ("diffrax-kencarp4", "diffrax-tsit5")]
    assert max(times) - min(times) < 1e-4 * min(times)


def test_the_steady_events_bisection_ends_where_the_criterion_is_round_off():
    """The event's root search asked for |criterion - steady_tol| < 1e-10 steady_tol; a criterion that
    sums differences of O(1) fluxes cannot be computed to that at steady_tol = 1e-8, and optimistix's
    bisection ran out of steps (diffrax-kvaerno5 failed on paper-fig2 at steady_tol 1e-8).  Here the
    same search on a criterion computed with the round-off of O(1) terms: it must end, at the crossing."""
    import jax.numpy as jnp
    import optimistix as optx

    from polyseg_mol.integrators.diffrax._program import EVENT_RTOL, event_root_finder

    tol = 1e-8

    def distance(t, big):  # falls through steady_tol at t = 1, with the round-off of terms of size big
        return (big + tol * (2.0 - t)) - big - tol

    def search(finder, big):
        return optx.root_find(distance, finder, jnp.float64(1.5), args=jnp.float64(big),
                              options={"lower": 0.5, "upper": 1.5}, throw=False)

    plain = optx.Bisection(rtol=EVENT_RTOL, atol=EVENT_RTOL * tol, flip=True)  # the search the event made
    assert search(plain, 1.0).result != optx.RESULTS.successful  # out of steps
    found = search(event_root_finder(jnp.float64(tol)), 1.0)
    assert found.result == optx.RESULTS.successful and int(found.stats["num_steps"]) < 100
    assert abs(float(found.value) - 1.0) < 1e-7  # the round-off of distance (2e-16 / 1e-8) bounds the error
    # without the round-off (big = 0) |f| is resolved: the search ends where optimistix's does
    before, after = search(plain, 0.0), search(event_root_finder(jnp.float64(tol)), 0.0)
    assert before.result == after.result == optx.RESULTS.successful
    assert float(after.value) == float(before.value) and int(after.stats["num_steps"]) == int(
        before.stats["num_steps"])


@pytest.mark.slow
@pytest.mark.parametrize("method", METHODS)
def test_a_small_steady_tol_on_a_diffusive_scene_is_found_and_agrees_with_cvode(method):
    """The end-to-end reproducer of the search above (each diffrax method failed at the event with
    "the maximum number of steps was reached in the nonlinear solver"): a diffusive bimixture on ten
    cells at steady_tol 1e-8.  The steady time agrees with cvode's and the criterion there is 1e-8."""
    scene = pm.Scene.builtin("fig4a").replace(name="fig4a-diffusive", D=0.01, nz=10, t_end=40.0,
                                               outputs=[0.0, 10.0, 40.0])
    tols = {"rtol": 1e-8, "atol": 1e-12, "steady_tol": 1e-8}
    cvode = pm.solve(scene, "cvode", **tols)
    r = pm.solve(scene, method, **tols, max_steps=STEP_BUDGET)
    assert cvode.t_steady is not None and r.t_steady is not None
    assert abs(r.t_steady - cvode.t_steady) < 2e-3 * cvode.t_steady
    assert r.steady_criterion[-1] == pytest.approx(1e-8, rel=1e-4)


def test_failure_is_loud(fig2):
    with pytest.raises(pm.SolverError) as info:
        pm.solve(fig2, "diffrax-tsit5", max_steps=5)
    err = info.value
    assert err.method == "diffrax-tsit5"
    assert 0.0 < err.t_reached < fig2.t_end
    assert err.stats["steps"] == 5
    assert "max_steps" in err.suggestion


def test_nonfinite_initial_state_fails_loudly(fig2):
    model, phi0 = model_and_initial_state(fig2)
    phi0 = phi0.copy()
    phi0[3, 4] = np.nan
    with pytest.raises(pm.SolverError, match="not finite") as info:
        pm.METHODS["diffrax-tsit5"](model).integrate(phi0, fig2.output_times, fig2.t_end)
    assert info.value.t_reached == 0.0


def test_progress_is_reported(fig2):
    seen = []
    pm.solve(fig2, "diffrax-tsit5", progress=seen.append)
    assert len(seen) > 5
    assert all(0.0 <= t <= fig2.t_end for t in seen) and seen[-1] == fig2.t_end
    assert np.all(np.diff(seen) >= 0)


def test_program_without_progress_has_no_host_callback():
    """JAX writes no program with host callbacks to the persistent cache: diffrax's own input
    checks must not add one; the progress meter does (so the check can fail)."""
    from polyseg_mol.integrators.diffrax._program import lowered

    model = pm.Model.from_scene(pm.Scene(name="tiny", nz=4, ns=2, s_min=0.5, s_max=1.0, t_end=0.1))
    quiet, metered = (lowered(model, "explicit", 64, False, progress, 100, "auto", False).as_text()
                      for progress in (False, True))
    assert "callback" not in quiet and "callback" in metered


def test_options_are_checked(fig2):
    model, _ = model_and_initial_state(fig2)
    kvaerno5 = pm.METHODS["diffrax-kvaerno5"]
    with pytest.raises(ValueError, match="cfl"):
        kvaerno5(model, cfl=0.5)
    with pytest.raises(ValueError, match="linear_solver"):
        kvaerno5(model, linear_solver="lu")
    with pytest.raises(ValueError, match="max_steps"):
        kvaerno5(model, max_steps=0)
    big, _ = model_and_initial_state(fig2.replace(nz=DENSE_MAX // fig2.n_sizes + 10))
    with pytest.raises(ValueError, match="dense"):
        kvaerno5(big, linear_solver="dense")
    kvaerno5(big)  # the structured default is fine


@pytest.mark.parametrize("nz", [20, 21])
def test_structured_linear_solvers_are_exact(fig2, nz):
    """Block-tridiagonal (sizes coupled) and per-size tridiagonal (diffusion) solves
    of ``(I - g J) x = b`` against a dense solve, for even and odd ``nz``."""
    import jax
    import jax.numpy as jnp
    import lineax as lx

    from polyseg_mol.integrators.diffrax._linear import BlockTridiagonal, SizeTridiagonal
    from polyseg_mol.model._terms import Diffusion
    model, phi0 = model_and_initial_state(fig2.replace(nz=nz, limiter="vanalbada"))
    shape = (model.nz, model.ns)
    y = jnp.asarray(phi0.reshape(-1)) + 0.01 * jnp.sin(jnp.arange(phi0.size))
    cases = [
        (lambda v: model.tendency(v.reshape(shape), jnp).reshape(-1),
         BlockTridiagonal(nz=model.nz, ns=model.ns, r=2)),
        (lambda v: model.tendency(v.reshape(shape), jnp, terms=(model.term(Diffusion),)).reshape(-1),
         SizeTridiagonal(nz=model.nz, ns=model.ns)),
    ]
    b = jnp.cos(jnp.arange(y.size) * 1.0)
    k0 = jnp.full_like(y, 0.1)
    for f, solver in cases:
        def residual(k, args, f=f):
            return k - f(y + 0.4 * k)

        @jax.jit
        def structured(b, residual=residual, solver=solver):
            op = lx.linearise(lx.JacobianLinearOperator(residual, k0, None))
            x, result, _ = solver.compute(solver.init(op, {}), b, {})
            return x, result == lx.RESULTS.successful

        x, ok = structured(b)
        dense = np.asarray(jax.jit(jax.jacfwd(lambda k, residual=residual: residual(k, None)))(k0))
        assert bool(ok)
        np.testing.assert_allclose(np.asarray(x), np.linalg.solve(dense, np.asarray(b)), atol=1e-12)
