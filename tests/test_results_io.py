"""Result diagnostics and I/O: kinematics, segregation time, netCDF round trip."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest
import xarray as xr
from scipy.integrate import quad

import polyseg_mol as pm
from polyseg_mol import Scene
from polyseg_mol.io import _netcdf

RHEOLOGY = dict(theta=27.0, mu_c=0.32, k=0.7)


@pytest.fixture(scope="module")
def fig2_result(solved, fig2_scene):
    return solved(fig2_scene, "tvd")


@pytest.fixture(scope="module")
def rheology_result(solved, bi_scene):
    return solved(bi_scene.replace(**RHEOLOGY, t_end=2.0, outputs=[0.0, 1.0, 2.0]), "tvd")


# -- kinematics (eq. 2.20 and its integral) -------------------------------------


def _prefactor(scene):
    if scene.theta is None:
        return 1.0
    th = math.radians(scene.theta)
    # Eq. 2.20 with g = 1: gammadot = (tan th - mu_c) / (k sbar) sqrt(3/2 cos th (1 - z)).
    return (math.tan(th) - scene.mu_c) * math.sqrt(1.5 * math.cos(th)) / scene.k


@pytest.mark.parametrize("which", ["fig2_result", "rheology_result"])
def test_shear_rate(which, request):
    r = request.getfixturevalue(which)
    sbar = (r.phi * r.weights * r.s).sum(axis=-1)
    np.testing.assert_allclose(r.sbar, sbar, rtol=1e-14)
    expect = _prefactor(r.scene) * np.sqrt(1.0 - r.z)[None, :] / sbar
    np.testing.assert_allclose(r.shear_rate, expect, rtol=1e-13)
    if which == "fig2_result":
        assert _prefactor(r.scene) == 1.0
    else:
        # (tan 27 - 0.32) sqrt(1.5 cos 27) / 0.7, by hand
        assert _prefactor(r.scene) == pytest.approx(0.31301, abs=1e-5)


@pytest.mark.parametrize("which", ["fig2_result", "rheology_result"])
def test_velocity_is_quadrature_of_shear_rate(which, request):
    r = request.getfixturevalue(which)
    nz = len(r.z)
    faces = np.linspace(0.0, 1.0, nz + 1)
    K = _prefactor(r.scene)
    for k in (0, len(r.t) - 1):
        sbar = r.sbar[k]
        rate = lambda z, sb: K * math.sqrt(1.0 - z) / sb  # noqa: E731
        expect = []
        for i, zc in enumerate(r.z):
            below = sum(quad(rate, faces[m], faces[m + 1], args=(sbar[m],), epsabs=1e-14, epsrel=1e-13)[0]
                        for m in range(i))
            expect.append(below + quad(rate, faces[i], zc, args=(sbar[i],), epsabs=1e-14, epsrel=1e-13)[0])
        np.testing.assert_allclose(r.velocity[k], expect, rtol=1e-10, err_msg=f"t = {r.t[k]}")


def test_velocity_closed_form_for_uniform_mixture(fig2_result):
    r = fig2_result
    u = r.velocity[0]
    np.testing.assert_allclose(u, (2.0 / 3.0) * (1.0 - (1.0 - r.z) ** 1.5) / 0.75, rtol=1e-13)


@pytest.mark.parametrize("which", ["fig2_result", "rheology_result"])
def test_velocity_increases_with_height(which, request):
    u = request.getfixturevalue(which).velocity
    assert np.all(u[:, 0] > 0)
    assert np.all(np.diff(u, axis=-1) > 0)


def test_segregation_intensifies_the_velocity(fig2_result):
    """Paper section 4.2: segregation feeds back to intensify the downslope velocity."""
    u = fig2_result.velocity
    assert u[-1, -1] > u[0, -1]


# -- segregation time -------------------------------------------------------------


def _crossing(t, values, tol):
    """First linear crossing of ``tol`` (independent of polyseg_mol.model._diagnostics)."""
    for k in range(len(t)):
        if values[k] <= tol:
            if k == 0:
                return t[0]
            frac = (values[k - 1] - tol) / (values[k - 1] - values[k])
            return t[k - 1] + frac * (t[k] - t[k - 1])
    return math.nan


@pytest.fixture(scope="module")
def seg_case(solved, bi_scene):
    dense_t = np.round(np.arange(501) * 0.01, 12)
    dense = solved(bi_scene.replace(t_end=5.0), "tvd", dense_t)
    return bi_scene, dense


def test_segregation_time_matches_dense_output(seg_case):
    scene, dense = seg_case
    t_scene = pm.segregation_time(scene)
    crit = dense.steady_criterion
    t_dense = _crossing(dense.t, crit, 0.01)
    # Largest explicit step on this run: dt = cfl / (max|v| / dz + 2 D / dz^2), cfl = 0.4.
    dz = 1.0 / scene.nz
    vmax = max(np.abs(dense.model.segregation.face_velocity(p, np)).max() for p in dense.phi)
    dt = 0.4 / (vmax / dz + 2.0 * scene.D / dz**2)
    print(f"segregation time fig4a: from scene {t_scene:.6g}, dense output {t_dense:.6g}, dt {dt:.3g}")
    assert 0.5 < t_scene < 5.0
    assert abs(t_scene - t_dense) <= dt
    assert pm.segregation_time(dense) == pytest.approx(t_dense, abs=1e-12)
    # The criterion really was above tol before and below after.
    assert crit[0] > 0.01 and crit[-1] < 0.01


def test_steady_tol_reports_the_same_time(bi_scene):
    t_seg = pm.segregation_time(bi_scene)
    r = pm.solve(bi_scene, t_eval=[0.0], steady_tol=0.01)  # the same steps as segregation_time
    assert r.t_steady == t_seg
    assert r.t[-1] < bi_scene.t_end  # it stopped early
    assert r.steady_criterion[-1] == pytest.approx(0.01, rel=1e-2)  # the state at the crossing
    # With the scene's 51 outputs the steps land on them: the same time within a step (~0.01).
    assert pm.solve(bi_scene, steady_tol=0.01).t_steady == pytest.approx(t_seg, abs=0.011)


def test_segregation_time_nan_when_never_reached(bi_scene, seg_case):
    short = bi_scene.replace(t_end=1.0)
    with pytest.warns(pm.SteadyStateNotReached, match=r"never fell to 0.01 by t = 1; its smallest value at "
                      r"the steps' ends was [0-9.]+, at t = 1; returning nan"):
        assert math.isnan(pm.segregation_time(short))
    _, dense = seg_case
    smallest = dense.steady_criterion.min()
    with pytest.warns(pm.SteadyStateNotReached, match=f"at the outputs was {smallest:.4g}"):
        assert math.isnan(pm.segregation_time(dense, tol=1e-12))
    # cvode: the smallest value seen at its steps' ends, at a time inside the run
    with pytest.warns(pm.SteadyStateNotReached) as caught:
        assert math.isnan(pm.segregation_time(short, method="cvode"))
    when = float(str(caught[0].message).split("at t = ")[1].split(";")[0])
    assert 0.5 < when <= 1.0
    # A threshold above the initial criterion is met at once.
    assert pm.segregation_time(short, tol=1e3) == 0.0


def test_segregation_time_later_for_stricter_tolerance(seg_case):
    _, dense = seg_case
    assert pm.segregation_time(dense, tol=0.05) < pm.segregation_time(dense, tol=0.01)


# -- netCDF ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def rich_result():
    scene = Scene(name="io", description="layered, dense, rheology", sizes=[0.5, 1.0], mixture="layered",
                  layers=[{"top": 0.5, "fractions": [0.0, 1.0]}, {"top": 1.0, "fractions": [1.0, 0.0]}],
                  density=[1.5, 1.0], **RHEOLOGY, C=1.0, D=0.003, nz=12, t_end=60.0, outputs=[0, 1, 2])
    return pm.solve(scene, steady_tol=0.05)


@pytest.mark.parametrize("which", ["fig2_result", "rich_result"])
def test_netcdf_round_trip(which, request, tmp_path):
    r = request.getfixturevalue(which)
    path = r.to_netcdf(tmp_path / "run.nc")
    assert path == tmp_path / "run.nc"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.nc"]  # no temp file left
    with xr.open_dataset(path) as ds:
        ds.load()
    assert ds["phi"].dims == ("t", "z", "s")
    np.testing.assert_array_equal(ds["phi"].values, r.phi)
    np.testing.assert_array_equal(ds["t"].values, r.t)
    np.testing.assert_array_equal(ds["z"].values, r.z)
    np.testing.assert_array_equal(ds["s"].values, r.s)
    np.testing.assert_array_equal(ds["weight"].values, r.weights)
    np.testing.assert_array_equal(ds["sbar"].values, r.sbar)
    np.testing.assert_array_equal(ds["velocity"].values, r.velocity)
    np.testing.assert_array_equal(ds["mass"].values, r.mass)
    assert ds.attrs["method"] == r.method
    assert ds.attrs["scene_name"] == r.scene.name
    assert Scene.from_dict(tomllib.loads(ds.attrs["scene_toml"])) == r.scene
    for key, value in r.stats.items():  # a statistic the method does not count is NaN, not a string
        assert np.isnan(ds.attrs[f"stats_{key}"]) if value is None else ds.attrs[f"stats_{key}"] == value
    if r.t_steady is not None:
        assert ds.attrs["t_steady"] == r.t_steady
    assert ds["phi"].attrs["long_name"]


@pytest.mark.parametrize("which", ["fig2_result", "rich_result"])
def test_netcdf_is_the_file_xarray_writes(which, request, tmp_path):
    """``to_netcdf`` writes without xarray; the file matches xarray's own, attribute by attribute."""
    import netCDF4

    r = request.getfixturevalue(which)
    ours, theirs = r.to_netcdf(tmp_path / "ours.nc"), tmp_path / "theirs.nc"
    r.to_xarray().to_netcdf(theirs)
    written = ("date_created", "history")  # when and by what the file was written: ours only
    with xr.open_dataset(ours) as a, xr.open_dataset(theirs) as b:
        assert all(k in a.attrs and k not in b.attrs for k in written)
        a.attrs = {k: v for k, v in a.attrs.items() if k not in written}
        assert a.identical(b) and a.identical(r.to_xarray())
    with netCDF4.Dataset(ours) as a, netCDF4.Dataset(theirs) as b:
        assert a.data_model == b.data_model and list(a.dimensions) == list(b.dimensions)
        assert list(a.variables) == list(b.variables)

        def attrs(obj):
            return [(k, repr(obj.getncattr(k))) for k in obj.ncattrs() if k not in written]

        assert attrs(a) == attrs(b)
        for name in a.variables:
            va, vb = a[name], b[name]
            assert (va.dimensions, va.dtype, va.chunking(), attrs(va)) == (
                vb.dimensions, vb.dtype, vb.chunking(), attrs(vb)), name


def test_rich_result_stopped_at_steady(rich_result):
    assert rich_result.t_steady is not None and rich_result.t_steady < 60.0


def test_netcdf_into_missing_directory(fig2_result, tmp_path):
    target = tmp_path / "missing" / "run.nc"
    with pytest.raises(OSError):
        fig2_result.to_netcdf(target)
    assert not (tmp_path / "missing").exists()
    assert list(tmp_path.iterdir()) == []


def test_netcdf_failure_leaves_old_file_and_no_temp(fig2_result, tmp_path, monkeypatch):
    target = tmp_path / "run.nc"
    target.write_bytes(b"previous")

    def broken(path, *args, **kwargs):
        with open(path, "wb") as fh:
            fh.write(b"half")
        raise RuntimeError("disk full")

    monkeypatch.setattr(_netcdf, "write", broken)
    with pytest.raises(RuntimeError, match="disk full"):
        fig2_result.to_netcdf(target)
    assert target.read_bytes() == b"previous"
    assert [p.name for p in tmp_path.iterdir()] == ["run.nc"]


def test_to_xarray_shapes_and_coordinates(fig2_result):
    ds = fig2_result.to_xarray()
    nt, nz, ns = fig2_result.phi.shape
    assert dict(ds.sizes) == {"t": nt, "z": nz, "s": ns}
    assert ds["mass"].dims == ("t", "s") and ds["sbar"].dims == ("t", "z")
    np.testing.assert_array_equal(ds["partition_error"].values, fig2_result.partition_error)
