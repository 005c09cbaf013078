"""The adaptive implicit integrators against the paper's explicit scheme.

Every stiff method registered in ``polyseg_mol.METHODS`` solves the paper's
Fig. 2 scene at ``rtol = 1e-8`` and must agree with ``tvd-ssprk3`` at
``cfl = 0.05`` (third order in time, a step ~0.005) to 1e-4 in ``phi``,
conserve the mass of every size and the partition of unity, and find the same
segregation time (paper section 4.3) on Fig. 2 and on the D = 0 bimixture of
Fig. 4(a).

Runs are memoised per session -- failures too, so a failing solver costs one
run however many tests read it.  Each run gets a step budget of
``STEP_BUDGET`` internal steps (about 2.5 times the most any registered
method needs on these scenes), so a solver that degrades into tiny steps
fails in seconds instead of running for minutes.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import polyseg_mol as pm
from polyseg_mol.integrators import STAT_KEYS
from polyseg_mol.model._diagnostics import steady_criterion

RTOL, ATOL = 1e-8, 1e-10
STEP_BUDGET = 5000  # cvode needs ~1300 steps on Fig. 2 and ~2000 to the steady state of Fig. 4(a)
REFERENCE = ("tvd-ssprk3", {"cfl": 0.05})
PHI_TOL = 1e-4  # |phi - phi_tvd| at t = 2, 5, 25
CONSERVATION_TOL = 1e-10
STEADY_TOL = 0.01  # the paper's threshold on int int |dphi/dt| dz ds
T_STEADY_STIFF = 1e-3  # relative agreement of segregation times across the stiff methods
T_STEADY_TVD = 1e-2  # ... and with the explicit reference

STIFF = ["cvode", "cvode-sparse", "cvode-gmres", "scipy-bdf", "scipy-radau", "scipy-lsoda", "ida",
         "diffrax-kvaerno5", "diffrax-kencarp4"]
# Radau's finite-difference Jacobians make its Fig. 2 run the costliest numpy one: with -m slow only;
# Radau is checked on fig4a by default.  The diffrax methods' Fig. 2 runs at rtol 1e-8 are checked by
# default in test_diffrax.py (agreement with the tvd-ssprk3 reference, conservation, statistics); here
# with -m slow, so that the default run does not compile them twice.
SLOW_ON_FIG2 = ("scipy-radau", "diffrax-kvaerno5", "diffrax-kencarp4")
FIG2_CASES = [pytest.param(m, marks=[pytest.mark.slow] if m in SLOW_ON_FIG2 else []) for m in STIFF]


def _preconditioner_error(model, gamma=0.3, seed=5, backend="jax"):
    """How far ``P^-1 r`` of cvode-gmres is from keeping what ``(I - gamma J)^-1 r`` keeps.

    The exact inverse is a dense solve with the coloured-AD Jacobian.  ``J``
    conserves the mass of every size (divergence form), so ``A^-1`` keeps the
    per-size sums of ``r``; with the consistent flux the per-cell ``w``-sums
    of ``A^-1 r`` are those of the diffusion of the sums alone, which ``P^-1``
    must reproduce.  Returns the two largest discrepancies relative to
    ``max |r|``.
    """
    from polyseg_mol.linalg._jacobian import ColouredJacobian
    from polyseg_mol.linalg._preconditioner import SeparablePreconditioner
    from polyseg_mol.model._mixture import initial_phi

    rng = np.random.default_rng(seed)
    pre = SeparablePreconditioner(model, backend)
    phi = initial_phi(pm.Scene.builtin("paper-fig2")) * (1 + 0.2 * rng.random((model.nz, model.ns)))
    y = (phi / (phi @ model.sizes.w)[:, None]).reshape(-1)
    pre.setup(y)
    a = np.eye(model.n_unknowns) - gamma * ColouredJacobian(model).csc(y).toarray()
    r = rng.standard_normal(model.n_unknowns)
    pre.factor(gamma)
    z = pre.solve(r.copy()).reshape(model.nz, model.ns)
    exact = np.linalg.solve(a, r).reshape(model.nz, model.ns)
    scale = np.max(np.abs(r))
    mass = np.max(np.abs(z.sum(axis=0) - exact.sum(axis=0))) / scale
    partition = np.max(np.abs(z @ model.sizes.w - exact @ model.sizes.w)) / scale
    return mass, partition


def _tolerances(method):
    return {"rtol": RTOL, "atol": ATOL, "max_steps": STEP_BUDGET}


@pytest.fixture(scope="session")
def outcome():
    """``outcome(kind, scene, method, **options)``: a memoised ``solve`` or ``segregation_time``.

    ``kind`` is ``"solve"`` (scene outputs), ``"steady"`` (scene outputs, stopped by the
    steady event) or ``"segregation_time"``.  Exceptions are memoised and re-raised.
    """
    cache: dict = {}

    def get(kind, scene, method, **options):
        key = (kind, scene, method, tuple(sorted(options.items())))
        if key not in cache:
            try:
                if kind == "solve":
                    value = pm.solve(scene, method, **options)
                elif kind == "steady":
                    value = pm.solve(scene, method, steady_tol=STEADY_TOL, **options)
                else:
                    value = pm.segregation_time(scene, STEADY_TOL, method=method, **options)
                cache[key] = (True, value)
            except Exception as exc:  # noqa: BLE001 -- memoised and re-raised below
                cache[key] = (False, exc)
        ok, value = cache[key]
        if not ok:
            raise value
        return value

    return get


@pytest.fixture(scope="session")
def scenes(fig2_scene, bi_scene):
    return {"paper-fig2": fig2_scene, "fig4a": bi_scene}


@pytest.fixture(scope="session")
def reference(outcome, fig2_scene):
    ref = outcome("solve", fig2_scene, REFERENCE[0], **REFERENCE[1])
    np.testing.assert_array_equal(ref.t, [0.0, 2.0, 5.0, 25.0])
    # the comparison is not vacuous: the mixture has segregated by t = 25
    assert np.max(np.abs(ref.phi[-1] - ref.phi[0])) > 0.5
    return ref


def _fig2(outcome, fig2_scene, method, **extra):
    return outcome("solve", fig2_scene, method, **_tolerances(method), **extra)


# -- Fig. 2 at rtol 1e-8 ---------------------------------------------------------------


@pytest.mark.parametrize("method", FIG2_CASES)
def test_fig2_agrees_with_tvd_reference(method, outcome, fig2_scene, reference):
    r = _fig2(outcome, fig2_scene, method)
    np.testing.assert_array_equal(r.t, reference.t)
    assert r.method == method and r.t_steady is None
    err = np.max(np.abs(r.phi - reference.phi), axis=(1, 2))
    print(f"{method}: max |phi - phi_tvd| at t = {r.t.tolist()}: {err.tolist()}")
    assert np.all(err <= PHI_TOL), f"{method} differs from tvd-ssprk3 by {err.max():.3g}"


def _assert_conserves(r):
    model = r.model
    mass = model.mass(r.phi)
    drift = float(np.max(np.abs(mass - mass[0])))
    partition = float(np.max(np.abs(model.partition(r.phi) - 1.0)))
    assert drift <= CONSERVATION_TOL, f"per-size mass drifts by {drift:.3g}"
    assert partition <= CONSERVATION_TOL, f"partition of unity off by {partition:.3g}"
    assert np.all(np.isfinite(r.phi))


@pytest.mark.parametrize("method", FIG2_CASES)
def test_fig2_conserves_mass_and_partition(method, outcome, fig2_scene):
    _assert_conserves(_fig2(outcome, fig2_scene, method))


@pytest.mark.parametrize("method", FIG2_CASES)
def test_stats_have_every_key(method, outcome, fig2_scene):
    result = _fig2(outcome, fig2_scene, method)
    stats = result.stats
    assert set(STAT_KEYS) <= set(stats), f"missing {sorted(set(STAT_KEYS) - set(stats))}"
    for key in STAT_KEYS:
        v = stats[key]
        assert v is None or (isinstance(v, (int, float)) and not isinstance(v, bool)
                             and (v >= 0 or key == "min_phi")), (key, v)
    assert stats["min_phi"] <= float(result.phi.min())  # every output is among the states it has seen
    assert isinstance(stats["steps"], int) and 0 < stats["steps"] <= STEP_BUDGET
    assert stats["wall_time"] > 0


def test_cvode_adams(outcome, fig2_scene, reference):
    """``lmm="Adams"`` reaches the same solution, by a different step sequence than BDF."""
    adams = _fig2(outcome, fig2_scene, "cvode", lmm="Adams")
    bdf = _fig2(outcome, fig2_scene, "cvode")
    assert np.max(np.abs(adams.phi - reference.phi)) <= PHI_TOL
    _assert_conserves(adams)
    assert adams.stats["steps"] != bdf.stats["steps"]  # the option reached CVODE


def test_cvode_sparse_uses_the_coloured_jacobian(outcome, fig2_scene):
    r = _fig2(outcome, fig2_scene, "cvode-sparse")
    n = r.model.n_unknowns
    jac, rhs = r.stats["jac_evals"], r.stats["rhs_evals"]
    assert jac > 0
    # N-column difference quotients would cost N RHS evaluations per Jacobian
    assert rhs < n * jac, f"rhs_evals {rhs} >= N * jac_evals = {n * jac}"


def test_cvode_band_counts_its_difference_quotient_jacobians(outcome, fig2_scene):
    """SUNDIALS' band DQ Jacobian costs ``lband + uband + 1`` RHS calls, all counted."""
    from polyseg_mol.linalg._jacobian import half_bandwidth

    r = _fig2(outcome, fig2_scene, "cvode")
    jac, rhs = r.stats["jac_evals"], r.stats["rhs_evals"]
    assert jac > 0
    assert rhs >= r.stats["steps"] + jac * (2 * half_bandwidth(r.model) + 1)


def _gmres_short_run(outcome, fig2_scene):
    short = fig2_scene.replace(t_end=2.0, outputs=[0.0, 1.0, 2.0])
    return outcome("solve", short, "cvode-gmres", **_tolerances("cvode-gmres"))


def test_cvode_gmres_uses_krylov_solves(outcome, fig2_scene):
    """On a short run GMRES does the linear algebra (JAX JVPs), preconditioned."""
    r = _gmres_short_run(outcome, fig2_scene)
    assert r.stats["linear_solves"] > 0
    assert r.stats["jac_evals"] > 0  # preconditioner set-ups
    assert r.stats["steps"] > 0


def test_cvode_gmres_conserves_on_a_short_run(outcome, fig2_scene):
    _assert_conserves(_gmres_short_run(outcome, fig2_scene))


def test_cvode_gmres_steps_like_the_direct_solver(outcome, fig2_scene):
    """An effective preconditioner: GMRES's inexact Newton costs no extra steps on Fig. 2.

    cvode-gmres takes about the steps of cvode-sparse (exact Jacobian, direct solves) and
    a few Krylov iterations per step.  Counts, not times.
    """
    gmres = _fig2(outcome, fig2_scene, "cvode-gmres").stats
    direct = _fig2(outcome, fig2_scene, "cvode-sparse").stats
    assert gmres["steps"] <= 1.2 * direct["steps"], (gmres["steps"], direct["steps"])
    assert gmres["linear_solves"] <= 3 * gmres["steps"], gmres


@pytest.mark.parametrize("backend", ["jax", "numpy"])
def test_gmres_preconditioner_keeps_what_the_exact_inverse_keeps(backend, fig2_scene):
    mass, partition = _preconditioner_error(pm.Model.from_scene(fig2_scene), backend=backend)
    assert mass <= 1e-12, f"P^-1 changes the per-size mass by {mass:.3g} (relative)"
    assert partition <= 1e-12, f"P^-1 gets the per-cell w-sums wrong by {partition:.3g} (relative)"


# -- steady state ------------------------------------------------------------------


# Every method's steady stop is checked on both scenes; the costliest cases run with -m slow
# only: on paper-fig2 a compilation each for the diffrax schemes and finite-difference
# Jacobians for Radau (about 30 s together; their stop paths are checked on fig4a and in
# test_diffrax.py by default), and on fig4a ida (7 s; its stop is checked on paper-fig2) and the
# diffrax schemes (a compilation of each event program, 15-25 s; the steady stop of kencarp4 and
# tsit5 is checked against segregation_time by test_diffrax.py's steady-event tests).
SLOW_CASES = {("paper-fig2", m) for m in ("diffrax-kvaerno5", "diffrax-kencarp4", "scipy-radau")} | {
    ("fig4a", "ida"), ("fig4a", "diffrax-kvaerno5"), ("fig4a", "diffrax-kencarp4")}
SEGREGATION_CASES = [pytest.param(scene, method, marks=[pytest.mark.slow] if (scene, method) in SLOW_CASES else [])
                     for scene in ("paper-fig2", "fig4a") for method in STIFF]


@pytest.mark.parametrize(("scene_name", "method"), SEGREGATION_CASES)
def test_segregation_time_agrees(scene_name, method, outcome, scenes):
    scene = scenes[scene_name]
    t_ref = outcome("segregation_time", scene, REFERENCE[0], **REFERENCE[1])
    t_cvode = outcome("segregation_time", scene, "cvode", **_tolerances("cvode"))
    t = outcome("segregation_time", scene, method, **_tolerances(method))
    print(f"{scene_name}: segregation time {method} {t!r}, cvode {t_cvode!r}, tvd-ssprk3 {t_ref!r}")
    assert math.isfinite(t_ref) and 0 < t_ref < scene.t_end
    assert math.isfinite(t) and 0 < t < scene.t_end
    assert abs(t - t_cvode) <= T_STEADY_STIFF * t_cvode
    assert abs(t - t_ref) <= T_STEADY_TVD * t_ref


# One method per steady-stop code path: the loop's crossing located on a SUNDIALS dense output
# (cvode; ida shares it) and on scipy's (scipy-bdf), diffrax's Event (with -m slow here;
# test_diffrax.py checks it with kencarp4 and tsit5 by default), and the TVD linear crossing.
# The methods' default tolerances (and cfl) suffice here -- the timing itself is checked
# above -- which keeps these runs cheap.
EVENT_METHODS = ["cvode", "scipy-bdf", pytest.param("diffrax-kvaerno5", marks=pytest.mark.slow), "tvd-ssprk3"]


@pytest.mark.parametrize("method", EVENT_METHODS)
def test_steady_event_ends_the_run(method, outcome, bi_scene):
    """Stopped by the event: outputs up to t_steady, then the state at t_steady itself."""
    explicit = method == REFERENCE[0]
    budget = {} if explicit else {"max_steps": STEP_BUDGET}
    r = outcome("steady", bi_scene, method, **budget)
    t_seg = outcome("segregation_time", bi_scene, "cvode", **_tolerances("cvode"))
    outputs = bi_scene.output_times
    assert r.t_steady is not None and 0 < r.t_steady < bi_scene.t_end
    assert np.all(r.t <= r.t_steady)
    assert r.t[-1] == r.t_steady
    np.testing.assert_array_equal(r.t[:-1], outputs[outputs < r.t_steady])
    assert r.phi.shape == (r.t.size, r.model.nz, r.model.ns)
    # the last state is the one at the crossing: the criterion there is the threshold
    crit = steady_criterion(r.model, r.model.tendency(r.phi[-1], np))
    assert crit == pytest.approx(STEADY_TOL, rel=1e-3)
    assert steady_criterion(r.model, r.model.tendency(r.phi[-2], np)) > STEADY_TOL
    assert r.t_steady == pytest.approx(t_seg, rel=T_STEADY_TVD if explicit else T_STEADY_STIFF)
    mass = r.model.mass(r.phi)
    assert np.max(np.abs(mass - mass[0])) <= CONSERVATION_TOL


JAX_METHODS = ["cvode", "cvode-sparse", "cvode-gmres", "ida"]


@pytest.mark.parametrize("method", JAX_METHODS)
def test_second_run_of_a_model_compiles_nothing(method, outcome, fig2_scene):
    """Compiled functions belong to the model, which equal scenes share: a later run builds nothing."""
    first = _gmres_short_run(outcome, fig2_scene) if method == "cvode-gmres" else _fig2(outcome, fig2_scene, method)
    builds = first.model.programs.builds
    tiny = fig2_scene.replace(t_end=0.05, outputs=[0.0, 0.05])
    again = pm.solve(tiny, method, rtol=RTOL, atol=ATOL)
    assert again.model is first.model
    assert again.stats["compile_time"] == 0.0
    assert first.model.programs.builds == builds


# -- failures and options ------------------------------------------------------------------


@pytest.mark.parametrize("method", ["cvode", "scipy-bdf"])
def test_too_few_steps_fails_loudly(method, fig2_scene):
    with pytest.raises(pm.SolverError) as info:
        pm.solve(fig2_scene, method, rtol=RTOL, atol=ATOL, max_steps=3)
    err = info.value
    msg = str(err)
    assert f"'{method}'" in msg and err.method == method
    assert "t = " in msg
    assert 0 < err.t_reached < fig2_scene.t_end
    assert err.suggestion and f"Suggestion: {err.suggestion}" in msg
    assert err.stats["steps"] == 3


@pytest.mark.parametrize("method", STIFF)
def test_unknown_option_is_rejected(method, fig2_scene):
    with pytest.raises(ValueError, match="no_such_option"):
        pm.solve(fig2_scene, method, rtol=RTOL, no_such_option=1)


@pytest.mark.parametrize("method", ["tvd", "tvd-ssprk3"])
@pytest.mark.parametrize("tol", ["rtol", "atol"])
def test_explicit_methods_reject_tolerances(method, tol, fig2_scene):
    with pytest.raises(ValueError, match="rtol"):
        pm.solve(fig2_scene, method, **{tol: 1e-6})
