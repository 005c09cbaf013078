"""Issue 19, items 11 and 12 and point 2: a steady_tol never reached is said so, failure suggestions
point at what works, and every failure of a solve is a SolverError whatever the back end raised."""

import warnings

import numpy as np
import pytest

import polyseg_mol as pm

#: fig4b on 10 cells for one time unit (outputs before the end): its steady criterion is still about 0.26 at t = 1
SHORT = pm.Scene.builtin("fig4b").replace(t_end=1.0, nz=10, outputs=[0.0, 0.5])


def test_a_steady_tol_not_reached_by_t_end_is_one_warning_naming_the_floor_reached():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = pm.solve(SHORT, "tvd", steady_tol=1e-30)
    assert result.t_steady is None and result.closest_steady[1] == SHORT.t_end  # ran on past the outputs
    (warning,) = [w for w in caught if issubclass(w.category, pm.SteadyStateNotReached)]
    criterion, when = result.closest_steady
    text = str(warning.message)
    assert text.startswith("solve: the steady criterion never fell to 1e-30 by t = 1; its smallest value at the "
                           f"steps' ends was {criterion:.4g}, at t = {when:.6g}")
    assert "error floor" in text and warning.filename == __file__
    assert len(caught) == 1


def test_a_steady_tol_reached_or_not_asked_for_warns_nothing():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert pm.solve(SHORT, "tvd", steady_tol=10.0).t_steady == 0.0
        assert pm.solve(SHORT, "tvd").t_steady is None


def test_segregation_time_warns_once_not_twice():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert np.isnan(pm.segregation_time(SHORT, tol=1e-30))
    assert [str(w.message).split(":")[0] for w in caught] == ["segregation_time"]


#: fines over coarse grains without diffusion (a Riemann problem), the smooth limiter: ida fails at t ~ 1e-12
#: with SUNDIALS' flag -4 (measured), and passes with upwind
FINES_OVER_COARSE = pm.Scene(sizes=(0.5, 1.0), mixture="layered", C=1.0, D=0.0, shear="uniform", nz=12,
                             layers=[{"top": 0.5, "fractions": [0.0, 1.0]}, {"top": 1.0, "fractions": [1.0, 0.0]}],
                             limiter="vanalbada", t_end=0.2, outputs=[0.0, 0.2])


def _sundials_fails_with(monkeypatch, status, message):
    """SUNDIALS' one-step call answers ``status`` at once (as IDA's did on the scene above)."""
    from types import SimpleNamespace

    from polyseg_mol.integrators.sundials import _common

    begin = _common.SundialsIntegrator.begin

    def failing_begin(self, solver, *initial):
        begin(self, solver, *initial)
        y = np.asarray(initial[0])
        self.solver = SimpleNamespace(step=lambda *a, **k: SimpleNamespace(
            success=False, status=status, message=message, t=1e-12, y=y, njev=1))

    monkeypatch.setattr(_common.SundialsIntegrator, "begin", failing_begin)


@pytest.mark.parametrize("status, exact", [(-4, True), (-4, False), (-3, False)])
def test_a_newton_failure_at_sharp_fronts_suggests_upwind_first_and_no_smooth_limiter(monkeypatch, status, exact):
    from polyseg_mol.integrators.sundials._cvode import CVODEBand

    _sundials_fails_with(monkeypatch, status, "Convergence tests failed too many times")
    monkeypatch.setattr(CVODEBand, "exact_jacobian", exact, raising=False)
    for limiter in ("vanalbada", "superbee"):
        with pytest.raises(pm.SolverError) as info:
            pm.solve(FINES_OVER_COARSE.replace(limiter=limiter), "cvode")
        advice = info.value.suggestion
        assert advice.startswith("set numerics.limiter = upwind"), advice
        assert "vanalbada" not in advice and "smooth limiter" not in advice, advice
        assert "without diffusion the fronts stay sharp" in info.value.cause


def test_the_smooth_limiter_advice_stays_where_diffusion_smooths_the_fronts(monkeypatch):
    _sundials_fails_with(monkeypatch, -3, "error test failed")
    with pytest.raises(pm.SolverError) as info:
        pm.solve(FINES_OVER_COARSE.replace(limiter="superbee", D=0.01), "cvode")
    assert info.value.suggestion == "loosen rtol/atol, use a smooth limiter (vanalbada), or check the scene"
    with pytest.raises(pm.SolverError) as info:  # but not to a run that has it already
        pm.solve(FINES_OVER_COARSE.replace(D=0.01), "cvode")
    assert info.value.suggestion == "loosen rtol/atol, or check the scene"
