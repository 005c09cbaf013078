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


def test_a_run_that_reports_no_criterion_between_its_stops_names_the_smallest_at_its_outputs():
    """A compiled diffrax solve's loop sees no criterion between its stops (``closest_steady`` None): the
    warning names the outputs' smallest value instead (checked on a tvd result without it)."""
    from polyseg_mol._solve import _closest

    result = pm.solve(SHORT, "tvd")
    values = result.steady_criterion
    assert result.closest_steady is None and values[1] < values[0]
    assert _closest(result) == (SHORT.t_end, float(values[1]), 0.5, "at the outputs")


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


#: a cheap scene for the failure tests below (a few CVODE steps)
TINY = pm.Scene.builtin("paper-fig2").replace(nz=6, ns=3, t_end=0.05, outputs=[0.0, 0.05])


def test_an_exception_in_a_sundials_callback_is_a_solver_error(monkeypatch):
    """LAPACK's LinAlgError from the preconditioner's factorisation, inside CVODE's step."""
    from polyseg_mol.linalg._preconditioner import SeparablePreconditioner

    def singular(self, gamma):
        raise np.linalg.LinAlgError("Singular matrix")

    monkeypatch.setattr(SeparablePreconditioner, "factor", singular)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with pytest.raises(pm.SolverError) as info:
            pm.solve(TINY, "cvode-gmres", backend="numpy")
    err = info.value
    assert "scikit-sundae's CVODE raised LinAlgError: Singular matrix" in err.reason
    assert isinstance(err.__cause__, np.linalg.LinAlgError)
    assert err.cause.startswith("the Newton matrix could not be factorised") and "cvode-sparse" in err.suggestion
    assert not [w for w in caught if issubclass(w.category, RuntimeWarning)]


def test_a_failing_sundials_call_is_a_solver_error(monkeypatch):
    """scikit-sundae raises a RuntimeError where a SUNDIALS call fails (IDACalcIC at the initial state)."""
    from polyseg_mol.integrators.sundials import _cvode

    class Failing:
        def __init__(self, *args, **kwargs):
            pass

        def init_step(self, *args):
            raise RuntimeError("IDACalcIC - the linesearch algorithm failed")

    monkeypatch.setattr(_cvode, "build_quietly", lambda cls, *a, **k: Failing())
    with pytest.raises(pm.SolverError, match=r"at t = 0: scikit-sundae's Failing raised RuntimeError: "
                                             "IDACalcIC - the linesearch") as info:
        pm.solve(TINY, "cvode")
    assert info.value.cause.startswith("the back end stopped with an error of its own")
    assert isinstance(info.value.__cause__, RuntimeError)


@pytest.mark.parametrize("error", ["jax", "equinox"])
def test_a_runtime_error_of_the_compiled_diffrax_program_is_a_solver_error(monkeypatch, error):
    """JAX's JaxRuntimeError (XlaRuntimeError) or equinox's EquinoxRuntimeError from the solve; the
    program is replaced by one that raises (no import of diffrax, no compile)."""
    from types import SimpleNamespace

    import equinox
    import jax

    from polyseg_mol.integrators._loop import Run
    from polyseg_mol.integrators.diffrax import _integrator

    monkeypatch.setattr(_integrator, "_program_module", lambda: SimpleNamespace())

    exc = (jax.errors.JaxRuntimeError if error == "jax" else equinox.EquinoxRuntimeError)(
        "INTERNAL: a check failed\nmore lines of the traceback")

    def program(self, key, build, label=None):
        def run(*args):
            raise exc
        return run

    monkeypatch.setattr(Run, "program", program)
    with pytest.raises(pm.SolverError) as info:
        pm.solve(TINY, "diffrax-tsit5")
    assert f"the compiled diffrax-tsit5 program raised {type(exc).__name__}: INTERNAL: a check failed" in str(
        info.value)
    assert "more lines" not in info.value.reason and info.value.__cause__ is exc


def test_a_method_whose_back_end_is_not_installed_names_the_package(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "sksundae", None)  # import sksundae raises ModuleNotFoundError
    for method in ("cvode", "ida"):
        with pytest.raises(ImportError, match=f"method '{method}' needs the scikit-sundae package "
                                              r"\(module 'sksundae'\), which is not installed: "
                                              "pip install scikit-sundae") as info:
            pm.solve(TINY, method)
        assert isinstance(info.value, ValueError)  # a refusal before any work, as the CLI reports it
