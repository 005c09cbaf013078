"""Convergence studies: observed orders in time and space, Richardson and GCI, conservative transfer."""

import numpy as np
import pytest

import polyseg_mol as pm
from polyseg_mol import exact
from polyseg_mol.studies._transfer import coarsen

# the acceptance setting of the time study: paper-fig2 to t = 2 with van Albada
SHORT = pm.Scene.builtin("paper-fig2").replace(t_end=2.0, outputs=[0.0, 2.0], limiter="vanalbada")


@pytest.mark.parametrize("method, order", [("tvd", 1.0), ("tvd-ssprk2", 2.0), ("tvd-ssprk3", 3.0)])
def test_time_orders_by_self_convergence(method, order):
    study = pm.convergence(SHORT, {"cfl": [0.8, 0.4, 0.2, 0.1]}, method=method)
    assert study.to_dataset().attrs["method"] == method
    orders = study.table["order"].dropna().to_numpy()
    assert orders.size == 2 and np.all(np.abs(orders - order) < 0.1 * order), orders
    assert study.table["asymptotic"].dropna().all()
    gci = study.table["gci"].to_numpy()
    assert np.isnan(gci[:2]).all() and np.all(gci[2:] > 0) and gci[3] < gci[2]


def test_space_order_against_an_exact_reference():
    base = pm.Scene(sizes=(0.5, 1.0), mixture="fractions", fractions=(0.4, 0.6), C=1.0, D=0.05, shear="uniform",
                    limiter="vanalbada", t_end=500.0, outputs=[0.0, 500.0])
    steady = exact.steady_state(base)
    options = dict(method="cvode", rtol=1e-10, atol=1e-12, steady_tol=1e-11)
    study = pm.convergence(base, {"nz": [20, 40, 80]}, quantity="sbar", norm="max", reference=steady, **options)
    assert study.reference == "steady state"
    orders = study.table["order"].dropna().to_numpy()
    assert np.all(np.abs(orders - 2.0) < 0.3), orders  # 2.10, 2.23 measured


def bottom_fifth_sbar(result):
    """Mean size of the bottom fifth of the depth: one quantity on every grid of 5 k cells."""
    nz = result.model.nz
    return float(result.sbar[-1, : nz // 5].mean())


def test_richardson_extrapolation_of_a_scalar():
    base = pm.Scene(sizes=(0.5, 1.0), mixture="fractions", fractions=(0.4, 0.6), C=1.0, D=0.05, shear="uniform",
                    limiter="vanalbada", t_end=500.0, outputs=[0.0, 500.0])
    options = dict(method="cvode", rtol=1e-10, atol=1e-12, steady_tol=1e-11)
    study = pm.convergence(base, {"nz": [10, 20, 40, 80]}, quantity=bottom_fifth_sbar, **options)
    table = study.table
    exact_value = exact.steady_state(base).cell_averages(80)[:16] @ np.array([0.5, 1.0])
    exact_value = float(exact_value.mean())
    finest, extrapolated = table["value"].iloc[-1], table["extrapolated"].iloc[-1]
    assert abs(extrapolated - exact_value) < 0.2 * abs(finest - exact_value)


def test_conservative_transfer_keeps_volumes():
    rng = np.random.default_rng(3)
    phi = rng.random((2, 12, 6))
    w = np.full(6, 0.5 / 6)
    coarse = coarsen(phi, 4, 3, w)
    assert coarse.shape == (2, 4, 3)
    np.testing.assert_allclose(coarse.sum(axis=1) * (1 / 4) @ np.full(3, 0.5 / 3),
                               phi.sum(axis=1) * (1 / 12) @ w, rtol=1e-14)
    with pytest.raises(ValueError, match="integer factors"):
        coarsen(phi, 5, 3, w)


@pytest.mark.parametrize("refine, options, message", [
    ({"dz": [1, 2]}, {}, "refine: one of"),
    ({"nz": [10]}, {}, "at least two levels"),
    ({"nz": [10, 20]}, {"norm": "l3"}, "norm: one of"),
    ({"nz": [10, 20]}, {"quantity": "mass"}, "quantity: phi, sbar"),
])
def test_bad_input(refine, options, message):
    with pytest.raises(ValueError, match=message):
        pm.convergence(SHORT, refine, **options)


def test_a_failed_level_is_a_solver_error_naming_the_level():
    scene = pm.Scene.builtin("paper-fig2").replace(nz=10, ns=4, t_end=0.5, outputs=None)
    with pytest.raises(pm.SolverError, match=r"convergence level refine\.nz = 10: .*max_steps = 3") as info:
        pm.convergence(scene, {"nz": [10, 20]}, method="tvd", max_steps=3)
    error = info.value
    assert error.method == "tvd" and error.t_reached == 0.0 and error.stats["steps"] == 0
    assert "raise max_steps" in error.suggestion


def test_the_command_line_prints_errors_to_three_significant_figures(capsys, tmp_path):
    """pandas' own display printed the errors with six decimals (an error of 4.2e-6 as 0.000004)."""
    import re

    import xarray as xr

    from polyseg_mol.cli import main
    from polyseg_mol.studies._protocol import format_number

    out = tmp_path / "c.nc"
    assert main(["converge", "paper-fig2", "--refine", "cfl=0.4,0.2,0.1", "--method", "tvd-ssprk3", "--set",
                 "grid.nz=10", "--set", "sizes.ns=4", "--set", "time.t_end=0.5", "--set", "numerics.limiter=vanalbada",
                 "--workers", "0", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    with xr.open_dataset(out) as ds:
        errors = ds["error"].values[:2]
        assert (ds.attrs["method"], ds.attrs["quantity"], ds.attrs["norm"]) == ("tvd-ssprk3", "phi", "l1")
    assert np.all(errors < 1e-4) and errors[1] < 1e-5  # six decimals flattened these to 0.00003x, 0.00000x
    assert all(format_number(e) in printed for e in errors), printed
    assert not re.search(r"\d\.\d{6}", printed), printed
