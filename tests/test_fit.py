"""pm.fit: recovery of C and D from synthetic data, bounds, identifiability, profile intervals, refusals, save/load.

The synthetic data are runs of the package itself (``pm.solve``, an independent path from the
sensitivity engines the fit uses), sampled at the cell centres, with Gaussian noise of a fixed seed.
"""

import math

import numpy as np
import pandas as pd
import pytest

import polyseg_mol as pm
from polyseg_mol.calibration import _profile
from polyseg_mol.calibration._data import read
from polyseg_mol.calibration._fit import _identify
from polyseg_mol.calibration._fit_record import Fit

SIGMA = 1e-3
FINE = pm.Scene.builtin("paper-fig2").replace(t_end=1.0, outputs=(0.0, 1.0))  # 20 x 10, for the tables
BASE = FINE.replace(nz=10, ns=3)  # the fits: a third of the compilation of 20 x 10
TIMES = (0.5, 1.0)
CFL = 0.4
FIT = {"method": "tvd", "cfl": CFL}  # the compiled TVD loop's derivatives: the cheapest exact Jacobian here


def table(scene, times=TIMES, sigma=SIGMA, seed=0):
    """Volume fractions ``phi_j w_j`` of ``scene``'s numpy TVD run at ``times`` on its cell centres, noise ``sigma``."""
    run = pm.solve(scene, method="tvd", t_eval=times, cfl=CFL)
    model = pm.Model.from_scene(scene)
    t, z, s = np.meshgrid(run.t, model.grid.centres, model.sizes.s, indexing="ij")
    phi = (run.phi * model.sizes.w).ravel()
    if sigma:
        phi = phi + np.random.default_rng(seed).normal(0.0, sigma, phi.size)
    return pd.DataFrame({"t": t.ravel(), "z": z.ravel(), "size": s.ravel(), "phi": phi,
                         "sigma": sigma or SIGMA})


_CACHE: dict = {}


def recovered():
    """The fit of C and D to noisy data of C = 0.3, D = 0.004, from the scene's C = 0.2, D = 0.007."""
    if "fit" not in _CACHE:
        _CACHE["fit"] = pm.fit(BASE, table(BASE.replace(C=0.3, D=0.004)), ("C", "D"), convention="fraction",
                               **FIT)
    return _CACHE["fit"]


def test_recovers_C_and_D_within_their_errors():
    f = recovered()
    assert f.success and f.rank == 2 and all(f.identifiable.values()) and not any(f.at_bound.values())
    for name, truth in (("C", 0.3), ("D", 0.004)):
        assert abs(f.estimates[name] - truth) < 4 * f.stderr[name]
        lo, hi = f.intervals[name]
        assert f.interval_kind[name] == "wald"
        assert hi - lo == pytest.approx(2 * 1.959964 * f.stderr[name], rel=1e-6)
    # chi2 of 60 unit normals: within five of its standard deviations of the dof
    assert abs(f.chi2 - f.dof) < 5 * math.sqrt(2 * f.dof)
    assert f.dof == len(f.residuals) - 2 == 2 * 10 * 3 - 2
    np.testing.assert_allclose(np.diag(f.correlation), 1.0)
    np.testing.assert_allclose(f.covariance, f.covariance.T)
    # one sensitivity run per distinct point: residuals and Jacobian from the same run
    assert f.stats["solves"] <= f.stats["nfev"] + 1 and f.stats["gradient_evaluations"] == f.stats["njev"]
    res = f.residuals
    np.testing.assert_allclose(res["residual"], (res["model"] - res["phi"]) / res["sigma"])
    assert f.scene.C == f.estimates["C"] and f.result.method == "tvd"
    assert "C = " in f.summary() and "wald" in f.summary() and "<Fit C=" in repr(f)


def test_model_at_the_estimate_is_the_fitted_run():
    f = recovered()
    run = f.result
    w = run.weights
    k = np.searchsorted(run.t, 1.0)
    rows = f.residuals[f.residuals.t == 1.0]
    np.testing.assert_allclose(rows["model"], (run.phi[k] * w).ravel(), rtol=1e-8, atol=1e-12)


def test_save_and_load_round_trip(tmp_path):
    f = recovered()
    for suffix in (".json", ".nc"):
        back = Fit.load(f.save(tmp_path / f"fit{suffix}"))
        assert back.params == f.params and back.estimates == f.estimates and back.stderr == f.stderr
        assert back.intervals == f.intervals and back.interval_kind == f.interval_kind
        np.testing.assert_array_equal(back.covariance, f.covariance)
        pd.testing.assert_frame_equal(back.residuals, f.residuals, check_dtype=False)
        assert back.scene == f.scene and back.result is None and back.chi2 == f.chi2
    with pytest.raises(ValueError, match="json or .nc"):
        f.save(tmp_path / "fit.csv")


def test_D_at_zero_is_reported_at_its_bound_with_a_one_sided_interval():
    truth = BASE.replace(C=0.3, D=0.0)
    f = pm.fit(BASE, table(truth, sigma=0.0), ("C", "D"), convention="fraction", **FIT)
    assert f.at_bound["D"] and f.estimates["D"] == 0.0 and f.stderr["D"] is None
    assert f.interval_kind["D"] == "one-sided profile"
    lo, hi = f.intervals["D"]
    assert lo == 0.0 and 0.0 < hi < 0.007
    assert math.isnan(f.covariance[1, 1]) and f.stderr["C"] is not None
    assert f.stats["profile"]["refits"] > 0


def test_collinear_and_zero_columns_are_not_identifiable():
    rng = np.random.default_rng(5)
    a, b = rng.normal(size=(2, 50))
    rank, singular, null = _identify(np.stack([a, b, -2e3 * a], axis=1))  # units do not matter: 3rd = -2000 x 1st
    assert rank == 2 and null.tolist() == [True, False, True] and singular[-1] < 1e-12 * singular[0]
    rank, _, null = _identify(np.stack([a, np.zeros(50)], axis=1))
    assert rank == 1 and null.tolist() == [False, True]
    rank, singular, null = _identify(np.stack([a, b + 1e-3 * a], axis=1))
    assert rank == 2 and not null.any()
    # unit columns: the condition number is that of the two directions, whatever the columns' lengths
    assert singular[0] / singular[-1] == pytest.approx(np.linalg.cond(np.stack([a / np.linalg.norm(a), (
        b + 1e-3 * a) / np.linalg.norm(b + 1e-3 * a)], axis=1)), rel=1e-10)


@pytest.mark.slow
def test_data_at_t0_identify_nothing():
    # phi(0) does not depend on C or D: the weighted Jacobian is zero
    f = pm.fit(BASE, table(BASE, times=(0.0,), sigma=0.0), ("C", "D"), convention="fraction", **FIT)
    assert f.rank == 0 and f.condition == math.inf
    assert not any(f.identifiable.values()) and all(se is None for se in f.stderr.values())
    assert f.intervals == {"C": (0.0, math.inf), "D": (0.0, math.inf)}
    assert np.isnan(f.covariance).all()


def test_profile_interval_of_a_quadratic_chi2():
    # chi2 = ((x0 - 1) / 0.2)^2 + ((x1 - x0) / 0.1)^2: profiling x1 out leaves ((x0 - 1) / 0.2)^2
    def refit(k, value, start):
        return ((value - 1.0) / 0.2) ** 2, np.array([value, value])

    delta = _profile.rise_quantile(0.95)
    assert delta == pytest.approx(1.959964 ** 2, rel=1e-6)
    assert _profile.rise_quantile(0.95, one_sided=True) == pytest.approx(1.644854 ** 2, rel=1e-6)
    (lo, hi), stats = _profile.interval(refit, 0, np.array([1.0, 1.0]), 0.0, (0.0, np.inf), 0.05, delta)
    assert lo == pytest.approx(1 - 0.2 * 1.959964, abs=1e-4) and hi == pytest.approx(1 + 0.2 * 1.959964, abs=1e-4)
    assert stats["refits"] >= 4
    (lo, hi), _ = _profile.interval(refit, 0, np.array([1.0, 1.0]), 0.0, (0.9, 1.1), 0.05, delta)
    assert (lo, hi) == (0.9, 1.1)


# -- the table: the linear map and refusals (no runs) ---------------------------------------------------------

def test_rows_interpolate_linearly_between_cell_centres():
    z = np.array([0.0, 0.025, 0.05, 0.3, 0.99])
    frame = pd.DataFrame({"t": 1.0, "z": z, "size": 0.575, "phi": 0.1, "sigma": 1.0})
    obs = read(frame, (FINE,), "density")
    (group,) = obs.groups
    value = np.random.default_rng(3).random((1, 20, 10))
    centres = (np.arange(20) + 0.5) / 20
    expected = np.interp(z, centres, value[0, :, 1])  # np.interp is constant beyond the ends
    np.testing.assert_allclose(group.values(value), expected, rtol=1e-14)
    deriv = np.stack([value, 2 * value])
    np.testing.assert_allclose(group.jacobian(deriv), np.stack([expected, 2 * expected], axis=1), rtol=1e-14)


def _rows(**changes):
    frame = pd.DataFrame({"t": [0.5, 1.0], "z": [0.025, 0.5], "size": [0.525, 0.975], "phi": [0.1, 0.1],
                          "sigma": [1e-3, 1e-3]})
    for k, v in changes.items():
        frame[k] = v
    return frame


@pytest.mark.parametrize(("frame", "kwargs", "message"), [
    (_rows(), {}, "convention='fraction'.*convention='density'"),
    (_rows(), {"convention": "volume"}, "one of 'fraction', 'density'"),
    (_rows(size=[0.525, 0.6]), {"convention": "fraction"}, r"row 1 has size = 0.6.*0.525, 0.575"),
    (_rows(sbar=0.7), {"convention": "fraction"}, r"exactly one observed column.*\['phi', 'sbar'\]"),
    (_rows().drop(columns="phi"), {}, "exactly one observed column.*none"),
    (_rows(sigma=[1e-3, 0.0]), {"convention": "fraction"}, "row 1 has sigma = 0.0"),
    (_rows(sigma=[-1.0, 1e-3]), {"convention": "fraction"}, "row 0 has sigma = -1.0"),
    (_rows(phi=[0.1, np.nan]), {"convention": "fraction"}, "row 1 has nan in column 'phi'"),
    (_rows(t=[0.5, 2.0]), {"convention": "fraction"}, r"row 1 has t = 2.0, outside \[0.0, 1.0\]"),
    (_rows(z=[-0.1, 0.5]), {"convention": "fraction"}, r"row 0 has z = -0.1, outside \[0.0, 1.0\]"),
    (_rows().drop(columns="size"), {"convention": "fraction"}, "columns t, z, size, phi, sigma; missing size"),
    (_rows(scene=[0, 1]), {"convention": "fraction"}, "row 1 has scene = 1.0"),
    (_rows(), {"convention": "fraction", "x0": [0.2]}, "x0: one value per parameter"),
    (_rows(), {"convention": "fraction", "x0": {"D": -1.0}}, "x0: D = -1.0"),
    (_rows(), {"convention": "fraction", "level": 1.0}, "level"),
    (_rows(), {"convention": "fraction", "max_nfev": 0}, "max_nfev: a positive integer"),
    (_rows(), {"convention": "fraction", "method": "scipy-bdf"}, "method: fits use"),
])
def test_bad_tables_and_settings_are_refused_before_any_run(frame, kwargs, message):
    with pytest.raises(ValueError, match=message):
        pm.fit(FINE, frame, ("C", "D"), **kwargs)


def test_the_table_says_its_convention_and_discrete_sizes_need_none():
    frame = _rows()
    frame.attrs["convention"] = "fraction"
    assert read(frame, (FINE,)).convention == "fraction"
    with pytest.raises(ValueError, match="contradicts"):
        read(frame, (FINE,), "density")
    bi = pm.Scene(nz=10, sizes=(0.5, 1.0), mixture="uniform", C=0.2, D=0.01, t_end=1.0)
    obs = read(pd.DataFrame({"t": [1.0], "z": [0.5], "size": [1.0], "phi": [0.5], "sigma": [0.1]}), (bi,))
    assert obs.convention is None and obs.groups[0].bins.tolist() == [1]
    with pytest.raises(ValueError, match="needs a column 'scene'"):
        read(_rows(), (FINE, FINE), "fraction")


def test_an_xarray_dataset_is_read_like_its_table():
    frame = _rows(t=[1.0, 1.0], z=[0.025, 0.5])
    ds = frame.to_xarray()
    ds.attrs["convention"] = "density"
    obs = read(ds, (FINE,))
    assert obs.convention == "density" and obs.observed.tolist() == [0.1, 0.1] and len(obs.table) == 2


# -- slow: other engines, quantities and identifiability cases ------------------------------------------------

BI = pm.Scene(name="bi", nz=10, sizes=(0.5, 1.0), mixture="uniform", C=0.2, D=0.01, t_end=1.0, outputs=(0.0, 1.0))


@pytest.mark.slow
def test_cvode_sensitivities_recover_C_and_D():
    truth = BI.replace(C=0.3, D=0.006)
    run = pm.solve(truth, method="cvode", t_eval=TIMES, rtol=1e-10, atol=1e-12)
    t, z, s = np.meshgrid(run.t, run.z, run.s, indexing="ij")
    phi = run.phi.ravel() + np.random.default_rng(2).normal(0.0, SIGMA, run.phi.size)
    frame = pd.DataFrame({"t": t.ravel(), "z": z.ravel(), "size": s.ravel(), "phi": phi, "sigma": SIGMA})
    f = pm.fit(BI, frame, ("C", "D"), method="cvode", rtol=1e-6, atol=1e-8)  # discrete sizes: no convention needed
    assert f.success and f.method == "cvode" and f.result.method == "cvode"
    for name, value in (("C", 0.3), ("D", 0.006)):
        assert abs(f.estimates[name] - value) < 4 * f.stderr[name]


@pytest.mark.slow
def test_a_common_scale_of_the_densities_is_not_identifiable():
    # the velocity reads rho_j / rhobar only: scaling every density leaves the run unchanged
    scene = BI.replace(density=(1.0, 1.5))
    run = pm.solve(scene.replace(C=0.3), method="tvd", t_eval=TIMES, cfl=CFL)
    t, z, s = np.meshgrid(run.t, run.z, run.s, indexing="ij")
    frame = pd.DataFrame({"t": t.ravel(), "z": z.ravel(), "size": s.ravel(), "phi": run.phi.ravel(), "sigma": SIGMA})
    f = pm.fit(scene, frame, ("C", "density[0]", "density[1]"), **FIT)
    assert f.rank == 2 and f.condition > 1e8
    assert f.identifiable == {"C": True, "density[0]": False, "density[1]": False}
    assert f.stderr["C"] is not None and f.stderr["density[0]"] is None and f.stderr["density[1]"] is None
    assert f.estimates["C"] == pytest.approx(0.3, rel=1e-6)
    assert f.intervals["density[1]"] == (0.0, math.inf) and f.interval_kind["density[1]"] == "bounds"


@pytest.mark.slow
def test_profile_intervals_agree_with_wald_where_the_model_is_nearly_linear():
    wald = recovered()
    f = pm.fit(BASE, wald.residuals[["t", "z", "size", "phi", "sigma"]], ("C", "D"), convention="fraction",
               profile=True, **FIT)
    assert f.interval_kind == {"C": "profile", "D": "profile"}
    for name in ("C", "D"):
        (lo, hi), (wlo, whi) = f.intervals[name], wald.intervals[name]
        assert lo < f.estimates[name] < hi
        assert abs(lo - wlo) < 0.05 * (whi - wlo) and abs(hi - whi) < 0.05 * (whi - wlo)
    assert f.stats["profile"]["refits"] >= 8 and f.stats["profile"]["solves"] > 0


@pytest.mark.slow
def test_sbar_profiles_recover_C_and_D():
    run = pm.solve(BASE.replace(C=0.3, D=0.004), method="tvd", t_eval=TIMES, cfl=CFL)
    t, z = np.meshgrid(run.t, run.z, indexing="ij")
    sbar = run.sbar.ravel() + np.random.default_rng(4).normal(0.0, SIGMA, t.size)
    frame = pd.DataFrame({"t": t.ravel(), "z": z.ravel(), "sbar": sbar, "sigma": SIGMA})
    f = pm.fit(BASE, frame, ("C", "D"), **FIT)
    assert f.quantity == "sbar"
    for name, value in (("C", 0.3), ("D", 0.004)):
        assert abs(f.estimates[name] - value) < 4 * f.stderr[name]


@pytest.mark.slow
def test_segregation_times_of_two_mixtures_fit_their_shared_C(tmp_path):
    scenes = [BI.replace(mixture="fractions", fractions=f, t_end=30.0, outputs=None) for f in ((0.3, 0.7), (0.7, 0.3))]
    times = [pm.segregation_time(s.replace(C=0.3), method="tvd", cfl=CFL) for s in scenes]  # the numpy loop's
    frame = pd.DataFrame({"scene": [0, 1], "segregation_time": times, "sigma": [0.05, 0.05]})
    f = pm.fit(scenes, frame, "C", **FIT)
    assert f.estimates["C"] == pytest.approx(0.3, rel=1e-5) and f.dof == 1
    assert isinstance(f.scene, tuple) and len(f.result) == 2
    np.testing.assert_allclose([r.t_steady for r in f.result], times, rtol=1e-3)
    back = Fit.load(f.save(tmp_path / "fit.nc"))
    assert back.scene == f.scene and back.estimates == f.estimates and "segregation_time" in back.summary()
