"""``polyseg fit``: the summary printed, the fit, its residuals and the fitted run written together; bad input
exits with code 2 and writes nothing."""

import numpy as np
import pandas as pd
import pytest
import xarray as xr

import polyseg_mol as pm
from polyseg_mol.calibration import Fit
from polyseg_mol.cli import main

# the paper scene's physics on the grid of tests/test_fit.py (its fits' compiled program)
SETS = ["--set", "grid.nz=10", "--set", "sizes.ns=3", "--set", "time.t_end=1.0", "--set", "time.outputs=[0.0,1.0]"]
SCENE = pm.Scene.builtin("paper-fig2").replace(nz=10, ns=3, t_end=1.0, outputs=(0.0, 1.0))
SETTINGS = ["--method", "tvd", "--cfl", "0.4"]


@pytest.fixture(scope="module")
def data_csv(tmp_path_factory):
    """Volume fractions of a numpy tvd run at C = 0.3, D = 0.004 on the cell centres, with noise 1e-3."""
    run = pm.solve(SCENE.replace(C=0.3, D=0.004), method="tvd", t_eval=(0.5, 1.0), cfl=0.4)
    t, z, s = np.meshgrid(run.t, run.z, run.s, indexing="ij")
    phi = (run.phi * run.weights).ravel() + np.random.default_rng(5).normal(0.0, 1e-3, t.size)
    path = tmp_path_factory.mktemp("fit") / "data.csv"
    pd.DataFrame({"t": t.ravel(), "z": z.ravel(), "size": s.ravel(), "phi": phi, "sigma": 1e-3}).to_csv(path,
                                                                                                        index=False)
    return path


def test_fit_prints_the_estimates_and_writes_the_fit_residuals_and_run(data_csv, tmp_path, capsys):
    out = tmp_path / "fit.nc"
    rc = main(["fit", "paper-fig2", str(data_csv), "--params", "C,D", "--convention", "fraction", *SETS,
               *SETTINGS, "--out", str(out)])
    printed = capsys.readouterr().out
    assert rc == 0, printed
    fit = Fit.load(out)
    assert set(fit.params) == {"C", "D"} and fit.rank == 2
    assert abs(fit.estimates["C"] - 0.3) < 4 * fit.stderr["C"]
    assert f"C = {fit.estimates['C']:.6g} +- {fit.stderr['C']:.3g}" in printed
    assert "gradient evaluations" in printed
    residuals = pd.read_csv(tmp_path / "fit.residuals.csv")
    assert list(residuals.columns[-2:]) == ["model", "residual"] and len(residuals) == 2 * 10 * 3
    np.testing.assert_allclose(residuals["residual"], (residuals["model"] - residuals["phi"]) / 1e-3, rtol=1e-9)
    with xr.open_dataset(tmp_path / "fit.run.nc") as run:
        assert run.attrs["method"] == "tvd" and run.phi.shape[1:] == (10, 3)
    for p in (out, tmp_path / "fit.residuals.csv", tmp_path / "fit.run.nc"):
        assert f"wrote            {p}" in printed


@pytest.mark.parametrize(("extra", "field"), [
    (["--params", "C,D"], "convention"),                                # phi on bins without its convention
    (["--params", "C,E", "--convention", "fraction"], "params"),
    (["--params", "C", "--convention", "fraction", "--method", "scipy-bdf"], "method"),
    (["--params", "C", "--convention", "fraction", "--level", "1.5"], "level"),
])
def test_bad_input_exits_2_and_writes_nothing(data_csv, tmp_path, capsys, extra, field):
    out = tmp_path / "fit.nc"
    rc = main(["fit", "paper-fig2", str(data_csv), *extra, *SETS, "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and err.startswith("polyseg: error: ") and field in err and err.count("\n") == 1
    assert list(tmp_path.iterdir()) == []


def test_a_missing_table_exits_2(tmp_path, capsys):
    rc = main(["fit", "paper-fig2", str(tmp_path / "none.csv"), "--params", "C"])
    assert rc == 2 and "DATA.csv" in capsys.readouterr().err
