"""Forward sensitivities on CVODE (method ``cvode`` of ``pm.sensitivity``) and the segregation time's
derivative, against finite differences of converged ``pm.solve`` / ``pm.segregation_time`` runs of
method ``cvode`` at tight tolerances: the references are computed here, independently of the engine."""

import numpy as np
import pytest

import polyseg_mol as pm
from polyseg_mol.calibration import _forward
from polyseg_mol.calibration._parameters import parse, problem_of, with_values

# small grids: the compilation of the augmented right-hand side grows with the classes
FIG2 = pm.Scene.builtin("paper-fig2").replace(nz=10, ns=3, t_end=0.5, outputs=(0.0, 0.25, 0.5))
FIG4B = pm.Scene.builtin("fig4b").replace(nz=10, t_end=1.0, outputs=(0.0, 0.5, 1.0))
FIG2_PARAMS = ("C", "D", "s_min")
FIG4B_PARAMS = ("sizes[0]", "fractions[0]", "D")  # D = 0 in fig4b: the derivative at the bound
TOL = dict(method="cvode", rtol=1e-8, atol=1e-10)  # of the sensitivities
SETTINGS = dict(rtol=1e-8, atol=1e-10)  # the same, as the engine takes them
REFERENCE = dict(rtol=1e-11, atol=1e-13)  # of the runs differenced
REL = 1e-5


def quantity_of(scene, quantity, t_eval=None):
    result = pm.solve(scene, method="cvode", t_eval=t_eval, **REFERENCE)
    return getattr(result, quantity)


def finite_difference(scene, name, quantity="phi", rel_step=1e-3, t_eval=None):
    """Central differences, or one-sided of second order where the value is 0 (a parameter's bound)."""
    (param,) = parse(scene, [name])
    value = param.value(scene)
    h = rel_step * max(abs(value), 1e-2)
    at = [quantity_of(with_values(scene, [param], [value + d]), quantity, t_eval) for d in
          ((-h, h) if value - h >= 0 else (0.0, h, 2 * h))]
    if len(at) == 2:
        return (at[1] - at[0]) / (2 * h)
    return (-3 * at[0] + 4 * at[1] - at[2]) / (2 * h)


def relative_error(derivative, reference):
    return float(np.max(np.abs(derivative - reference)) / np.max(np.abs(reference)))


@pytest.fixture(scope="module")
def fig2():
    return pm.sensitivity(FIG2, FIG2_PARAMS, quantity="phi", **TOL)


@pytest.fixture(scope="module")
def fig4b():
    return pm.sensitivity(FIG4B, FIG4B_PARAMS, quantity="phi", **TOL)


def limit(name):
    """The agreement asked of ``name``: D at its bound 0 is differenced one-sidedly, and the runs'
    dependence on D is not smooth there (the limiter's branches change where diffusion starts), so
    the difference converges more slowly than at second order; 1e-4 holds at the step used."""
    return 1e-4 if name == "D" else REL


@pytest.mark.parametrize("name", FIG2_PARAMS)
def test_fig2_phi_derivatives_match_differences(fig2, name):
    assert relative_error(fig2[name], finite_difference(FIG2, name)) < REL


def test_value_is_the_run_and_stats_are_counted(fig2):
    np.testing.assert_allclose(fig2.value, quantity_of(FIG2, "phi"), rtol=0, atol=1e-7)
    dy0 = problem_of(FIG2, FIG2_PARAMS).dy0.reshape(3, 10, 3)
    np.testing.assert_array_equal(fig2.derivatives[:, 0], dy0)  # the tangents of the initial state
    stats = fig2.stats
    assert stats["steps"] > 1 and stats["rhs_evals"] > stats["steps"] and stats["jac_evals"] >= 1
    assert stats["wall_time"] > 0 and stats["compile_time"] >= 0


@pytest.mark.slow
@pytest.mark.parametrize("name", FIG4B_PARAMS)
def test_fig4b_phi_derivatives_match_differences(fig4b, name):
    step = 1e-4 if name == "D" else 1e-3
    assert relative_error(fig4b[name], finite_difference(FIG4B, name, rel_step=step)) < limit(name)


def test_sbar_derivative_follows_the_sizes_tangent():
    t_eval = (0.0, 0.1)
    sbar = pm.sensitivity(FIG2, FIG2_PARAMS, quantity="sbar", t_eval=t_eval, **TOL)
    assert sbar.value.shape == (2, 10) and sbar.derivatives.shape == (3, 2, 10)
    assert sbar.stats["compile_time"] == 0  # the phi fixture's program: one skeleton and P
    assert relative_error(sbar["s_min"], finite_difference(FIG2, "s_min", "sbar", t_eval=t_eval)) < REL


def test_outputs_sample_one_trajectory_and_the_band_solver_agrees():
    problem = problem_of(FIG2, FIG2_PARAMS)
    settings = dict(SETTINGS)
    one = _forward.integrate(problem, "cvode", [0.1], settings)
    three = _forward.integrate(problem, "cvode", [0.02, 0.05, 0.1], settings)
    np.testing.assert_array_equal(one.s[:, -1], three.s[:, -1])  # the steps do not depend on the outputs
    assert one.stats["steps"] == three.stats["steps"]
    band = _forward.integrate(problem, "cvode", [0.1], settings | {"linear_solver": "band-dq"})
    assert relative_error(band.s, one.s) < REL


@pytest.mark.slow
def test_segregation_time_derivatives_match_differences():
    scene = pm.Scene.builtin("fig4b").replace(nz=10, D=1e-3, t_end=8.0, outputs=(0.0, 8.0))
    params = ("C", "sizes[0]", "fractions[0]")
    tol = 0.05  # an earlier crossing than the paper's 0.01: a shorter run
    sens = pm.sensitivity(scene, params, quantity="segregation_time", tol=tol, **TOL)
    reference = dict(method="cvode", rtol=1e-12, atol=1e-14)
    t_star = pm.segregation_time(scene, tol, **reference)
    assert sens.value.shape == () and sens.derivatives.shape == (3,)
    assert abs(float(sens.value) - t_star) < 1e-7 * t_star
    for k, param in enumerate(parse(scene, params)):
        value, h = param.value(scene), 1e-5 * param.value(scene)
        up, down = (pm.segregation_time(with_values(scene, [param], [value + d]), tol, **reference) for d in (h, -h))
        fd = (up - down) / (2 * h)
        assert abs(sens.derivatives[k] - fd) < REL * abs(fd), param.name


def test_segregation_time_not_reached_is_a_solver_error():
    with pytest.raises(pm.SolverError, match="never fell to tol") as info:
        pm.sensitivity(FIG2, FIG2_PARAMS, method="cvode", quantity="segregation_time", tol=1e-6)
    assert info.value.method == "cvode"


@pytest.mark.parametrize("kwargs, match", [
    (dict(params=("E",)), "params"),
    (dict(params=("sizes[0]",)), "needs discrete sizes"),
    (dict(method="rk4"), "method"),
    (dict(quantity="mass"), "quantity"),
    (dict(cfl=0.5), "cfl"),
])
def test_bad_requests_are_value_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        pm.sensitivity(FIG2, **({"params": ("C",), "method": "cvode"} | kwargs))


def test_bad_linear_solver_is_a_value_error():
    with pytest.raises(ValueError, match="linear_solver"):
        _forward.integrate(problem_of(FIG2, ("C",)), "cvode", [0.5], dict(SETTINGS, linear_solver="lu"))


def test_failing_runs_are_solver_errors():
    problem = problem_of(FIG2, FIG2_PARAMS)
    with pytest.raises(pm.SolverError, match="too many steps") as info:
        _forward.integrate(problem, "cvode", [0.5], dict(SETTINGS, max_steps=3))
    assert info.value.method == "cvode" and info.value.stats["steps"] == 3
    with pytest.raises(pm.SolverError) as info:  # SUNDIALS refuses tolerances below its precision
        pm.sensitivity(FIG2, FIG2_PARAMS, method="cvode", rtol=1e-30, atol=1e-300)
    assert info.value.method == "cvode"
