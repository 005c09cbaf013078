"""The integrator contract: registry, declared options, the one loop's outputs, statistics,
per-run state, and clear errors for bad input (before any work)."""

from __future__ import annotations

import math
import threading
import time
import warnings

import numpy as np
import pytest

import polyseg_mol as pm
from polyseg_mol import integrators
from polyseg_mol.integrators import STAT_KEYS
from polyseg_mol.integrators._scipy import ScipyBDF
from polyseg_mol.model._model import model_and_initial_state

# Every method the package ships; dropping one from the registry fails here.
SHIPPED = {
    "tvd", "tvd-ssprk2", "tvd-ssprk3", "tvd-jax", "tvd-ssprk2-jax", "tvd-ssprk3-jax",
    "cvode", "cvode-sparse", "cvode-gmres", "ida",
    "diffrax-kvaerno5", "diffrax-kencarp4", "diffrax-tsit5",
    "scipy-bdf", "scipy-radau", "scipy-lsoda",
}
EXPLICIT = {"tvd", "tvd-ssprk2", "tvd-ssprk3", "tvd-jax", "tvd-ssprk2-jax", "tvd-ssprk3-jax"}
SMALL = dict(sizes=[0.5, 1.0], C=1.0, D=0.01, nz=10, t_end=0.5, outputs=[0.0, 0.25, 0.5])


def test_registry_is_exactly_the_shipped_methods():
    assert set(pm.METHODS) == SHIPPED
    for name, cls in pm.METHODS.items():
        assert cls.name == name and cls.description
        assert cls.adaptive == (name not in EXPLICIT)
        assert {"max_steps"} <= set(cls.defaults())
        assert ({"rtol", "atol"} <= set(cls.defaults())) == cls.adaptive


def test_registration_order_is_the_listing_order():
    """``polyseg methods`` and the docs list the methods in registration order."""
    assert list(pm.METHODS) == [
        "tvd", "tvd-ssprk2", "tvd-ssprk3", "tvd-jax", "tvd-ssprk2-jax", "tvd-ssprk3-jax",
        "cvode", "cvode-sparse", "cvode-gmres", "ida", "scipy-bdf", "scipy-radau", "scipy-lsoda",
        "diffrax-kvaerno5", "diffrax-kencarp4", "diffrax-tsit5"]


def test_registry_is_read_only():
    with pytest.raises(TypeError):
        pm.METHODS["mine"] = ScipyBDF
    with pytest.raises(TypeError):
        del pm.METHODS["tvd"]


def test_a_method_name_registers_once():
    with pytest.raises(ValueError, match="method 'scipy-bdf' is registered already by "
                                         "polyseg_mol.integrators._scipy.ScipyBDF"):
        type("Again", (ScipyBDF,), {"name": "scipy-bdf"})


@pytest.mark.parametrize(("method", "options", "pattern"), [
    ("ida", {"max_steps": "many"}, r"option 'max_steps' of method 'ida': must be an integer >= 1, got 'many'"),
    ("scipy-bdf", {"max_steps": -5}, r"option 'max_steps' of method 'scipy-bdf': must be an integer >= 1"),
    ("tvd", {"cfl": float("nan")}, r"option 'cfl' of method 'tvd': must be a number in \(0, 1\]"),
    ("tvd", {"max_steps": True}, r"option 'max_steps'"),
    ("cvode", {"lmm": "RK"}, r"option 'lmm' of method 'cvode': must be one of 'BDF', 'Adams'"),
    ("cvode-gmres", {"krylov_dim": 0}, r"option 'krylov_dim'"),
    ("cvode", {"krylov_dim": 5}, r"option 'krylov_dim' is not understood by method 'cvode'"),
    ("diffrax-tsit5", {"count_evals": 1}, r"option 'count_evals' of method 'diffrax-tsit5': must be True or False"),
    ("scipy-radau", {"rtol": 2.0}, r"option 'rtol' of method 'scipy-radau': must be a number in \[2.22e-13, 1\)"),
])
def test_bad_options_are_value_errors_before_any_work(method, options, pattern, monkeypatch):
    cls = pm.METHODS[method]
    monkeypatch.setattr(cls, "start", lambda *a, **k: pytest.fail("work started"))
    with pytest.raises(ValueError, match=pattern):
        pm.solve(pm.Scene(**SMALL), method, **options)


@pytest.mark.parametrize("method", [name for name, cls in pm.METHODS.items() if cls.adaptive])
def test_every_adaptive_method_refuses_an_rtol_float64_cannot_resolve(method, monkeypatch):
    """cvode took 603 steps at rtol 1e-20 without a word while scipy-bdf warned and clamped: every
    adaptive method now refuses it before any work, naming rtol, the value and the smallest one allowed."""
    from polyseg_mol.integrators._options import FLOAT64_RTOL

    assert FLOAT64_RTOL == pytest.approx(1e3 * np.finfo(float).eps, rel=1e-3)
    monkeypatch.setattr(pm.METHODS[method], "start", lambda *a, **k: pytest.fail("work started"))
    with pytest.raises(ValueError, match=rf"^option 'rtol' of method '{method}': rtol = 1e-20 is below what float64 "
                                         r"can resolve; the smallest meaningful rtol is 2\.22e-13 "):
        pm.solve(pm.Scene(**SMALL), method, rtol=1e-20)
    with pytest.raises(ValueError, match=r"rtol = 2\.2e-13 is below"):  # just under the floor the message names
        pm.solve(pm.Scene(**SMALL), method, rtol=2.2e-13)
    assert pm.METHODS[method](model_and_initial_state(pm.Scene(**SMALL))[0], rtol=2.22e-13).settings["rtol"] == 2.22e-13


@pytest.mark.parametrize("scene", [dict(sizes=[0.7]), dict(sizes=[0.5, 1.0], C=0.0)], ids=["one-class", "C0"])
def test_ida_says_up_front_that_it_needs_a_segregation_term(scene, monkeypatch):
    monkeypatch.setattr(pm.METHODS["ida"], "start", lambda *a, **k: pytest.fail("work started"))
    with pytest.raises(ValueError, match="method 'ida' cannot solve this model: .*segregation"):
        pm.solve(pm.Scene(nz=8, D=0.01, t_end=0.1, **scene), "ida")


def test_the_run_ends_at_the_last_requested_output(solved):
    scene = pm.Scene.builtin("paper-fig2")
    short = pm.solve(scene, "tvd", t_eval=[0.0, 2.0])
    until_two = solved(scene.replace(t_end=2.0, outputs=[0.0, 2.0]), "tvd")
    assert short.stats["steps"] == until_two.stats["steps"] < 100
    np.testing.assert_array_equal(short.phi, until_two.phi)
    adaptive = pm.solve(scene, "scipy-bdf", t_eval=[0.0, 2.0])
    assert adaptive.t[-1] == 2.0 and adaptive.stats["steps"] < 100


@pytest.mark.parametrize("scene", [None, {"nz": 10}, "paper-fig2"], ids=["None", "dict", "str"])
def test_solve_needs_a_scene(scene):
    with pytest.raises(pm.SceneError, match=r"^scene: expected a polyseg_mol.Scene"):
        pm.solve(scene)
    with pytest.raises(pm.SceneError, match=r"^scene: expected a polyseg_mol.Scene"):
        pm.segregation_time(scene)


@pytest.mark.parametrize("tol", [-1.0, 0.0, math.nan, math.inf, "0.01", True])
def test_segregation_time_rejects_bad_tolerances(tol, solved):
    result = solved(pm.Scene(**SMALL))
    with pytest.raises(ValueError, match=r"^tol: must be a positive finite number"):
        pm.segregation_time(result, tol=tol)
    with pytest.raises(ValueError, match=r"^tol: must be a positive finite number"):
        pm.segregation_time(pm.Scene(**SMALL), tol=tol)


@pytest.mark.parametrize("t_eval", [[[0.0, 0.25]], np.zeros((2, 2)), "soon", [0.0, math.nan]])
def test_bad_t_eval_is_rejected_not_flattened(t_eval):
    with pytest.raises(pm.SceneError, match=r"^t_eval: "):
        pm.solve(pm.Scene(**SMALL), t_eval=t_eval)


def test_progress_must_be_callable():
    with pytest.raises(ValueError, match="progress"):
        pm.solve(pm.Scene(**SMALL), progress="yes")


def test_progress_reports_carry_the_step_size():
    scene = pm.Scene(**SMALL)
    calls = []
    pm.solve(scene, "tvd", progress=lambda p: calls.append((p.t, p.dt)))
    t, dt = np.array(calls).T
    assert np.all(dt > 0) and np.allclose(np.diff(t), dt[1:])  # each call's dt is the step just taken
    one = []
    pm.solve(scene, "tvd", progress=lambda t: one.append(t))
    assert one == list(t)


class _CountingBDF(ScipyBDF):
    """scipy-bdf with every RHS call counted independently of the loop (not registered: no name)."""

    calls = 0

    def rhs(self, y, t=None):
        type(self).calls += 1
        return super().rhs(y, t)


@pytest.mark.parametrize("steady_tol", [None, 0.05])
def test_scipy_counts_every_rhs_evaluation_exactly(steady_tol):
    scene = pm.Scene(**{**SMALL, "D": 0.0, "t_end": 5.0, "outputs": [0.0, 5.0]})
    model, phi0 = model_and_initial_state(scene)
    _CountingBDF.calls = 0
    raw = _CountingBDF(model).integrate(phi0, scene.output_times, scene.t_end, steady_tol=steady_tol)
    assert (raw.t_steady is not None) == (steady_tol is not None)
    assert raw.stats["rhs_evals"] == _CountingBDF.calls > raw.stats["steps"]
    assert "rhs_evals" not in pm.METHODS  # the subclass did not register
    assert set(raw.stats) == set(STAT_KEYS)


def test_wall_time_excludes_compilation():
    """A fresh model's first cvode run on JAX compiles its RHS; that time is reported apart from
    wall_time, by program, and the numpy RHS compiles nothing."""
    scene = pm.Scene(**{**SMALL, "nz": 13})  # a model no other test builds
    start = time.perf_counter()
    first = pm.solve(scene, "cvode", backend="jax")
    elapsed = time.perf_counter() - start
    second = pm.solve(scene, "cvode", backend="jax")
    plain = pm.solve(scene, "cvode", backend="numpy")
    assert first.stats["compile_time"] > 0.0 and second.stats["compile_time"] == 0.0
    assert "rhs" in first.compile_times and sum(first.compile_times.values()) == pytest.approx(
        first.stats["compile_time"])
    assert first.stats["cache_misses"] >= 1 and second.stats["cache_misses"] == 0  # the session's cache is on
    assert (first.backend, plain.backend) == ("jax", "numpy")
    assert plain.stats["compile_time"] == 0.0 and plain.compile_times == {}
    assert first.stats["steps"] == second.stats["steps"]
    # disjoint: had wall_time included the compilation, the two would add up to more than elapsed
    assert first.stats["wall_time"] + first.stats["compile_time"] <= elapsed


@pytest.mark.parametrize("method", ["cvode-sparse", "ida"])
def test_no_misleading_sparse_jacobian_warning(method):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        # the paper scene: its compiled Jacobians are shared with test_stiff_integrators
        r = pm.solve(pm.Scene.builtin("paper-fig2"), method, t_eval=[0.0, 0.5])
    assert r.stats["jac_evals"] > 0  # the exact Jacobian was used
    assert not [w for w in caught if "Jacobian" in str(w.message)], [str(w.message) for w in caught]


@pytest.mark.parametrize("methods", [("tvd", "scipy-bdf"), ("tvd-jax", "diffrax-tsit5")], ids=["numpy", "compiled"])
def test_concurrent_runs_keep_their_own_progress(methods, solved):
    """Two different solves in two threads: each result and each progress callback is its own."""
    scenes = (pm.Scene.builtin("paper-fig2").replace(t_end=3.0, outputs=[0.0, 1.0, 3.0]),
              pm.Scene.builtin("fig4a").replace(t_end=2.0, outputs=[0.0, 2.0]))
    expected = [solved(s, m) for s, m in zip(scenes, methods, strict=True)]
    seen = ([], [])
    results = [None, None]
    barrier = threading.Barrier(2)

    def work(k):
        barrier.wait()
        results[k] = pm.solve(scenes[k], methods[k], progress=seen[k].append)

    threads = [threading.Thread(target=work, args=(k,)) for k in range(2)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    for k in range(2):
        np.testing.assert_allclose(results[k].phi, expected[k].phi, rtol=0, atol=1e-13)
        assert results[k].stats["steps"] == expected[k].stats["steps"]
        assert seen[k] and seen[k][-1] == scenes[k].t_end
        assert max(seen[k]) <= scenes[k].t_end  # no time of the other run (t_end 3 vs 2)
    assert any(t > scenes[1].t_end for t in seen[0])


def _forward_euler_class():
    """A third-party integrator, written against the public contract only: forward Euler at a
    fixed step, landing on the outputs, with the state between steps interpolated linearly."""

    class ForwardEuler(integrators.Integrator):
        name = "test-forward-euler"
        description = "forward Euler at a fixed step (defined in a test)"
        options = (integrators.Real("dt", 0.01, "step size", low=0.0), integrators.max_steps(10_000))

        def start(self, phi0, t_eval, t_end, steady_tol, run):
            self.y = self.y_old = phi0

        def advance(self, t_next, budget):
            t_new = min(self.t + self.settings["dt"], t_next)
            if t_next - t_new < 1e-12 * t_next:  # land on the output instead of a sliver short of it
                t_new = t_next
            self.y_old, self.y = self.y, self.y + (t_new - self.t) * self.run.rhs(self.y, self.t)
            self.t_old, self.t = self.t, t_new
            return 1

        def state_at(self, t):
            if t == self.t:
                return self.y
            theta = (t - self.t_old) / (self.t - self.t_old)
            return self.y_old + theta * (self.y - self.y_old)

    return ForwardEuler


def test_an_integrator_defined_outside_the_package_solves_through_solve(solved):
    cls = _forward_euler_class()
    try:
        assert pm.METHODS["test-forward-euler"] is cls
        assert not (cls.adaptive or cls.newton or cls.compiled or cls.takes_forcing)  # the plain defaults
        scene = pm.Scene(**SMALL)
        result = pm.solve(scene, method="test-forward-euler", dt=0.005)
        with pytest.raises(ValueError, match="option 'dt' of method 'test-forward-euler'"):
            pm.solve(scene, method="test-forward-euler", dt=-1.0)
    finally:
        assert integrators.unregister("test-forward-euler") is cls
    assert "test-forward-euler" not in pm.METHODS and list(pm.METHODS)[-1] == "diffrax-tsit5"
    with pytest.raises(ValueError, match="unknown method 'test-forward-euler'"):
        pm.solve(scene, method="test-forward-euler")
    assert result.method == "test-forward-euler" and result.backend == "numpy"
    np.testing.assert_array_equal(result.t, scene.output_times)
    assert result.stats["steps"] == 100 and result.stats["rhs_evals"] == 100
    assert result.invariants["mass_error"] < 1e-13 and result.invariants["partition_error"] < 1e-13  # any steps
    reference = solved(scene)  # tvd: forward Euler too, at its own stable step
    assert 0 < np.max(np.abs(result.phi - reference.phi)) < 0.02


def test_a_method_class_must_declare_what_the_loop_reads():
    body = {"name": "test-incomplete", "description": "no options", "start": None, "advance": None,
            "state_at": None}
    with pytest.raises(ValueError, match="method 'test-incomplete' must declare the option max_steps"):
        type("Incomplete", (integrators.Integrator,), body)
    with pytest.raises(ValueError, match="must declare the options rtol, atol"):
        type("Incomplete", (integrators.Integrator,),
             {**body, "adaptive": True, "options": (integrators.max_steps(10),)})
    with pytest.raises(ValueError, match="must declare a description"):
        type("Incomplete", (integrators.Integrator,), {"name": "test-incomplete"})
    assert "test-incomplete" not in pm.METHODS


def test_the_package_methods_cannot_be_unregistered():
    with pytest.raises(ValueError, match="'tvd' is one of polyseg_mol's own methods"):
        integrators.unregister("tvd")
    with pytest.raises(ValueError, match="unknown method 'nope'"):
        integrators.unregister("nope")
    assert "tvd" in pm.METHODS


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_the_loop_stops_at_the_first_step_whose_state_is_not_finite(bad):
    """The loop's finiteness check (one min and one max per step) catches NaN and either infinity."""
    base = _forward_euler_class()

    class Poisoned(base):
        name = "test-poisoned"
        description = "forward Euler whose third step puts one bad value in the state (defined in a test)"

        def advance(self, t_next, budget):
            steps = super().advance(t_next, budget)
            if self.t >= 3 * self.settings["dt"] - 1e-12:
                self.y = self.y.copy()
                self.y[7] = bad
            return steps

    try:
        with pytest.raises(pm.SolverError, match="the state became NaN or infinite") as failed:
            pm.solve(pm.Scene(**SMALL), method="test-poisoned", dt=0.01)
    finally:
        integrators.unregister("test-poisoned")
        integrators.unregister("test-forward-euler")
    assert failed.value.stats["steps"] == 3 and failed.value.t_reached == pytest.approx(0.03)
    assert 0 < failed.value.stats["min_phi"] < 1  # the bad value never entered the statistics
