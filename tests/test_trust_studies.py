"""Studies and exact references that refuse a plausible wrong number: unsteady runs against a steady state,
refinement levels out of order, settings a method does not take, and malformed study input."""

import re

import numpy as np
import pytest

import polyseg_mol as pm
from polyseg_mol import exact
from polyseg_mol.cli import main
from polyseg_mol.studies import _convergence, _work_precision

# segregating until about t = 12; at t = 2 it is far from steady
BIMIXTURE = pm.Scene(sizes=(0.5, 1.0), mixture="fractions", fractions=(0.4, 0.6), C=1.0, D=0.05, shear="uniform",
                     limiter="vanalbada", nz=10, t_end=2.0, outputs=[0.0, 2.0])
CRITERION = r"steady criterion int int \|dphi/dt\| dz ds is "


@pytest.fixture(scope="module")
def steady():
    return exact.steady_state(BIMIXTURE)


@pytest.fixture
def no_work(monkeypatch):
    """Make any sweep an error: what these tests refuse must be refused before work starts."""
    def refuse(*args, **kwargs):
        raise AssertionError("work started")

    monkeypatch.setattr(_convergence, "sweep", refuse)
    monkeypatch.setattr(_work_precision, "sweep", refuse)


# -- a steady reference needs a steady run --------------------------------------------------
def test_error_refuses_a_run_that_is_not_steady(steady):
    result = pm.solve(BIMIXTURE, "tvd")
    value = result.steady_criterion[-1]
    with pytest.raises(ValueError, match=CRITERION + re.escape(f"{value:.3g} at t = 2, above 1e-08 (the default")):
        exact.error(steady, result)


def test_error_refuses_a_run_that_missed_its_steady_tol(steady):
    result = pm.solve(BIMIXTURE, "tvd", steady_tol=1e-10)
    assert result.t_steady is None
    with pytest.raises(ValueError, match=r"above 1e-10 \(the run's steady_tol.*did not reach its steady_tol by t = 2"):
        exact.error(steady, result)


def test_a_run_stopped_at_its_steady_tol_is_accepted(steady):
    result = pm.solve(BIMIXTURE.replace(t_end=30.0), "tvd", steady_tol=1e-4)
    assert result.t_steady is not None and result.steady_criterion[-1] > 1e-8  # above the default: its own tol
    norms = exact.error(steady, result)
    assert norms.t.tolist() == [result.t_steady] and 0 < norms.max < 0.1


def test_convergence_against_a_steady_state_refuses_unsteady_levels(steady):
    with pytest.raises(ValueError, match=r"refine.nz = 10: not at a steady state.*" + CRITERION + r".* at t = 2,"):
        pm.convergence(BIMIXTURE, {"nz": [10, 20]}, reference=steady)


def test_cli_converge_against_steady_refuses_an_unsteady_run(capsys):
    code = main(["converge", "paper-fig2", "--refine", "nz=10,20", "--reference", "steady", "--set",
                 "time.t_end=1", "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and "refine.nz = 10: not at a steady state" in err and "Traceback" not in err


def test_work_precision_against_a_steady_state_refuses_after_one_round(monkeypatch, steady):
    rounds = []

    def counted(*args, **kwargs):
        rounds.append(1)
        return pm.sweep(*args, **kwargs)

    monkeypatch.setattr(_work_precision, "sweep", counted)
    with pytest.raises(ValueError, match=r"method 'tvd' at cfl = 0.4: not at a steady state.*" + CRITERION):
        pm.work_precision(BIMIXTURE, ["tvd"], settings={"tvd": [0.4]}, reference=steady,
                          repeats=3, workers=0)
    assert len(rounds) == 1


# -- refinement levels and settings, refused before any work ------------------------------
@pytest.mark.parametrize("refine, method, message", [
    ({"cfl": [0.1, 0.2, 0.4]}, "tvd", "refine.cfl: levels must go from coarse to fine (cfl decreasing), "
                                      "e.g. [0.4, 0.2, 0.1]; got [0.1, 0.2, 0.4]"),
    ({"nz": [20, 40, 10]}, "tvd", "refine.nz: levels must go from coarse to fine (nz increasing), e.g. [10, 20, 40]"),
    ({"rtol": [1e-6, 1e-4]}, "cvode", "refine.rtol: levels must go from coarse to fine (rtol decreasing)"),
    ({"nz": [10, 10]}, "tvd", "refine.nz: levels must differ"),
    ({"nz": ["10", "20"]}, "tvd", "refine.nz: levels must be finite numbers"),
    ({"rtol": [1e-4, 1e-6]}, "tvd", "refine.rtol: method 'tvd' takes no rtol (it is explicit: refine cfl)"),
    ({"cfl": [0.4, 0.2]}, "cvode", "refine.cfl: method 'cvode' takes no cfl (it is adaptive: refine rtol)"),
    ({"cfl": [0.4, -0.2]}, "tvd", "refine.cfl: option 'cfl' of method 'tvd': must be"),
])
def test_convergence_refuses_bad_levels_before_any_work(refine, method, message, no_work):
    with pytest.raises(ValueError, match=re.escape(message)):
        pm.convergence(BIMIXTURE, refine, method=method)


def test_cli_converge_refuses_fine_to_coarse_levels(capsys, no_work):
    assert main(["converge", "paper-fig2", "--refine", "cfl=0.1,0.2,0.4"]) == 2
    err = capsys.readouterr().err
    assert "refine.cfl: levels must go from coarse to fine" in err and "Traceback" not in err


@pytest.mark.parametrize("methods, settings, message", [
    (["tvd"], {"tvd": [{"cfl": 0.4}]}, "settings['tvd']: a list of cfl values (numbers), e.g. {'tvd': [0.4, 0.2]}; "
                                       "got [{'cfl': 0.4}]"),
    (["tvd"], {"tvd": 0.4}, "settings['tvd']: a list of cfl values, e.g. {'tvd': [0.4, 0.2]}; got 0.4"),
    (["tvd"], [0.4], "settings: a dict of method -> list of rtol (adaptive) or cfl (explicit) values"),
    (["tvd"], {"cvode": [1e-4]}, "settings: 'cvode' is not one of the methods (tvd)"),
    (["cvode"], {"cvode": []}, "settings['cvode']: method 'cvode' needs at least one rtol"),
    (["cvode"], {"cvode": [1e-4, 0.0]}, "settings['cvode']: option 'rtol' of method 'cvode'"),
    (["tvd", "tvd"], None, "methods: 'tvd' is given more than once"),
    ([], None, "methods: give at least one method"),
    ([3], None, "methods: names of methods (strings), got 3"),
])
def test_work_precision_refuses_malformed_input_before_any_work(methods, settings, message, no_work):
    with pytest.raises(ValueError, match=re.escape(message)):
        pm.work_precision(BIMIXTURE, methods, settings=settings, repeats=1, workers=0)


def test_work_precision_takes_one_method_name():
    wp = pm.work_precision(BIMIXTURE, "tvd", settings={"tvd": [0.4]}, repeats=1, workers=0)
    assert wp.table["method"].tolist() == ["tvd"] and np.isfinite(wp.table["error"]).all()
