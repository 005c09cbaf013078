"""Derivatives of the TVD schemes by forward-mode differentiation of the compiled loop, against central
finite differences of the same scheme's runs (``pm.solve`` with method ``tvd-ssprk3``, numpy)."""

import dataclasses

import numpy as np
import pytest

import polyseg_mol as pm
from polyseg_mol.calibration import _tvd_ad
from polyseg_mol.calibration._parameters import parse, problem_of, with_values
from polyseg_mol.integrators import get_integrator

# the paper scene's physics on a coarser grid: the compilation's time grows with the classes
FIG2 = pm.Scene.builtin("paper-fig2").replace(nz=10, ns=3, t_end=1.0, outputs=(0.0, 0.5, 1.0))
FIG4B = pm.Scene.builtin("fig4b").replace(nz=10, t_end=1.0, outputs=(0.0, 0.5, 1.0))
CFL = get_integrator("tvd-ssprk3").defaults()["cfl"]  # the scheme's default, which pm.sensitivity takes too
REL = 1e-6  # agreement asked of derivatives against central differences (relative to the largest)


def central(scene, name, quantity="phi", rel_step=1e-6):
    """``(d quantity / d name, steps)`` by central differences of numpy tvd-ssprk3 runs; both runs
    must take the same steps, or the difference would jump with the step sequence."""
    (param,) = parse(scene, [name])
    value = param.value(scene)
    h = rel_step * abs(value)
    runs = [pm.solve(with_values(scene, [param], [value + sign * h]), method="tvd-ssprk3", cfl=CFL)
            for sign in (1, -1)]
    assert runs[0].stats["steps"] == runs[1].stats["steps"]
    up, down = (getattr(r, quantity) for r in runs)
    return (up - down) / (2 * h), runs[0].stats["steps"]


def relative_error(derivative, reference):
    return float(np.max(np.abs(derivative - reference)) / np.max(np.abs(reference)))


@pytest.fixture(scope="module")
def fig2():
    return pm.sensitivity(FIG2, ("C", "D", "s_min"), method="tvd-ssprk3", quantity="phi")


@pytest.mark.parametrize("name", ["C", "D", "s_min"])
def test_fig2_derivatives_are_those_of_the_schemes_runs(fig2, name):
    reference, steps = central(FIG2, name)
    assert fig2.stats["steps"] == steps
    assert relative_error(fig2[name], reference) < REL


def test_value_and_cost_are_the_runs(fig2):
    run = pm.solve(FIG2, method="tvd-ssprk3", cfl=CFL)  # numpy: tvd-ssprk3-jax's numbers, without a compilation
    np.testing.assert_allclose(fig2.value, run.phi, rtol=0, atol=1e-12)
    assert fig2.stats["steps"] == run.stats["steps"] > 1
    assert fig2.stats["rhs_evals"] == 3 * fig2.stats["steps"] + 1
    assert fig2.stats["compile_time"] >= 0 and fig2.stats["wall_time"] > 0


def test_sbar_reuses_the_program_and_matches_differences(fig2):
    sbar = pm.sensitivity(FIG2, ("C", "D", "s_min"), method="tvd-ssprk3-jax", quantity="sbar")
    assert sbar.stats["compile_time"] == 0  # the phi fixture's program: one skeleton, scheme and P
    reference, _ = central(FIG2, "s_min", quantity="sbar")
    assert relative_error(sbar["s_min"], reference) < REL


def test_failures_are_solver_errors_naming_the_scheme(fig2, monkeypatch):
    """A non-finite state and the step budget (the same compiled program: both are its arguments)."""
    problem = problem_of(FIG2, ("C", "D", "s_min"))
    t_eval = np.asarray(FIG2.output_times)
    bad = dataclasses.replace(problem, y0=np.full_like(problem.y0, np.nan))
    with pytest.raises(pm.SolverError, match="'tvd-ssprk3' failed .*NaN or infinite"):
        _tvd_ad.integrate(bad, "tvd-ssprk3", t_eval, {"cfl": CFL})
    monkeypatch.setattr(_tvd_ad, "MAX_STEPS", 1)  # the run takes more (test above)
    with pytest.raises(pm.SolverError, match=r"more than max_steps steps .*\(max_steps = 1\)"):
        _tvd_ad.integrate(problem, "tvd-ssprk3", t_eval, {"cfl": CFL})
    with pytest.raises(ValueError, match="option 'cfl' of method 'tvd-ssprk3': must be a number in"):
        pm.sensitivity(FIG2, ("C", "D", "s_min"), method="tvd-ssprk3", cfl=1.5)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["sizes[0]", "fractions[0]", "C"])
def test_fig4b_derivatives_are_those_of_the_schemes_runs(name):
    """A second compilation (another skeleton), so with -m slow; the discrete sizes and the
    fractions' tangent of the initial state."""
    sens = pm.sensitivity(FIG4B, ("sizes[0]", "fractions[0]", "C"), method="tvd-ssprk3", quantity="phi")
    reference, steps = central(FIG4B, name)
    assert sens.stats["steps"] == steps
    assert relative_error(sens[name], reference) < REL
