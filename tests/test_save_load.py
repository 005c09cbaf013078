"""The output seam: ``Result.save`` / ``polyseg_mol.load`` by suffix, result equality, pickling, the point store."""

from __future__ import annotations

import dataclasses
import json
import os
import pickle
import re

import numpy as np
import pandas as pd
import pytest
import xarray as xr

import polyseg_mol as pm
from polyseg_mol import io
from polyseg_mol.io import _files
from polyseg_mol.studies._store import PointStore

SMALL = pm.Scene(name="small", s_min=0.5, s_max=1.0, ns=3, C=0.5, D=0.01, nz=8, t_end=0.5, outputs=[0.0, 0.25, 0.5])
BI = pm.Scene.builtin("fig4b").replace(nz=10)
# the scene of test_exact_manufactured's time orders, so that the suite compiles its forcing once
MANUFACTURED = pm.Scene(s_min=0.5, s_max=1.0, ns=3, C=0.5, D=0.02, manufactured="breathing", t_end=1.0,
                        outputs=[0.0, 1.0], nz=8, limiter="vanalbada")


@pytest.fixture(scope="module")
def runs(solved):
    """A tvd run with an option, a cvode run (statistics it does not count), a run stopped at its steady
    state, one that never got there (closest_steady), and a manufactured-solution run."""
    return {
        "tvd": solved(SMALL, "tvd", cfl=0.3),
        "cvode": solved(SMALL, "cvode", rtol=1e-6, atol=1e-10),
        "steady": solved(BI, "tvd", steady_tol=0.05),
        "not steady": solved(BI.replace(t_end=0.2), "cvode", steady_tol=1e-9),
        "manufactured": solved(MANUFACTURED, "tvd", cfl=0.4),
    }


CASES = ["tvd", "cvode", "steady", "not steady", "manufactured"]


def test_the_runs_cover_what_a_file_must_keep(runs):
    assert runs["tvd"].options == {"cfl": 0.3} and runs["cvode"].options == {"rtol": 1e-6, "atol": 1e-10}
    assert runs["cvode"].stats["linear_solves"] is None
    assert runs["steady"].t_steady is not None and runs["steady"].options == {"steady_tol": 0.05}
    assert runs["not steady"].t_steady is None and runs["not steady"].closest_steady is not None
    assert runs["manufactured"].model.forcing is not None


@pytest.mark.parametrize("case", CASES)
def test_load_of_save_is_the_result(case, runs, tmp_path):
    r = runs[case]
    path = r.save(tmp_path / "run.nc")
    assert path == tmp_path / "run.nc" and sorted(p.name for p in tmp_path.iterdir()) == ["run.nc"]
    back = pm.load(path)
    assert back == r and back is not r
    assert back.scene == r.scene and back.method == r.method and back.backend == r.backend
    assert back.options == r.options and back.stats == r.stats and back.compile_times == r.compile_times
    assert (back.t_steady, back.closest_steady) == (r.t_steady, r.closest_steady)
    for name in ("t", "phi", "z", "s", "weights", "sbar", "velocity", "mass", "mass_error", "partition_error"):
        np.testing.assert_array_equal(getattr(back, name), getattr(r, name), err_msg=name)
    assert [type(back.stats[k]) for k in r.stats] == [type(v) for v in r.stats.values()]
    assert pm.Result.open(path) == r


def test_compile_times_come_back(runs, tmp_path):
    r = dataclasses.replace(runs["tvd"], compile_times={"import jax": 2.5, "rhs": 0.125}, backend="jax")
    assert pm.load(r.save(tmp_path / "run.nc")) == r and r != runs["tvd"]


@pytest.mark.parametrize("case", ["tvd", "not steady"])
def test_from_dataset_of_to_dataset_is_the_result(case, runs):
    r = runs[case]
    ds = r.to_dataset()
    assert isinstance(ds, xr.Dataset) and ds.identical(r.to_xarray())
    assert pm.Result.from_dataset(ds) == r


@pytest.mark.parametrize("case", ["tvd", "cvode"])
def test_result_and_scene_survive_pickle(case, runs):
    r = runs[case]
    back = pickle.loads(pickle.dumps(r))
    assert back == r
    np.testing.assert_array_equal(back.sbar, r.sbar)  # its model was rebuilt from the scene
    np.testing.assert_array_equal(back.steady_criterion, r.steady_criterion)
    assert pickle.loads(pickle.dumps(r.scene)) == r.scene


def test_equality_sees_every_part(runs):
    r = runs["tvd"]
    phi = r.phi.copy()
    phi[-1, 0, 0] = np.nextafter(phi[-1, 0, 0], 1.0)
    changed = [dataclasses.replace(r, phi=phi), dataclasses.replace(r, method="tvd-ssprk3"),
               dataclasses.replace(r, options={"cfl": 0.4}), dataclasses.replace(r, stats={**r.stats, "steps": 0}),
               dataclasses.replace(r, scene=r.scene.replace(C=0.6)), dataclasses.replace(r, t_steady=0.5)]
    assert all(c != r for c in changed)
    assert dataclasses.replace(r, stats={**r.stats, "wall_time": float("nan")}) == dataclasses.replace(
        r, stats={**r.stats, "wall_time": float("nan")})
    assert r != "a result" and r == r


@pytest.mark.parametrize("name, message", [
    ("run.txt", r"'\.txt' names no known format; a dataset is written as one of \.nc"),
    ("run.csv", r"'\.csv' is CSV, which holds a table, not a dataset; a dataset is written as one of \.nc"),
    ("run", r"no suffix to name its format"),
])
def test_an_unknown_suffix_is_refused_and_nothing_written(name, message, runs, tmp_path):
    with pytest.raises(ValueError, match=message):
        runs["tvd"].save(tmp_path / name)
    with pytest.raises(ValueError, match=message):
        pm.load(tmp_path / name)
    assert list(tmp_path.iterdir()) == []


def test_load_refuses_what_is_no_run(runs, tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.nc': no such file"):
        pm.load(tmp_path / "missing.nc")
    (tmp_path / "junk.nc").write_text("not netCDF")
    with pytest.raises(ValueError, match=r"junk.nc': cannot read it as netCDF \(NetCDF: Unknown file format\)"):
        pm.load(tmp_path / "junk.nc")
    xr.Dataset({"x": ("n", np.arange(3.0))}).to_netcdf(tmp_path / "other.nc")
    with pytest.raises(ValueError, match="other.nc': not a run saved by Result.save: it has no 'scene_toml'"):
        pm.load(tmp_path / "other.nc")
    ds = runs["tvd"].to_dataset()
    ds.attrs["scene_toml"] = SMALL.replace(nz=9).to_toml()
    with pytest.raises(ValueError, match=r"phi: expected dimensions \(t, z, s\) of shape \(3, 9, 3\)"):
        pm.Result.from_dataset(ds)


def test_a_saved_run_follows_cf_and_holds_its_criterion_and_invariants(runs, tmp_path):
    """xarray.open_dataset shows the CF-1.10 attributes; no numeric attribute is a string; the steady
    criterion per output and the invariants are stored, and load reads the file back equal."""
    r = runs["cvode"]  # it counts no linear_solves: stored NaN, read back None
    path = r.save(tmp_path / "run.nc")
    with xr.open_dataset(path) as ds:
        ds.load()
    assert ds.attrs["Conventions"] == "CF-1.10" and ds.attrs["polyseg_mol_version"] == pm.__version__
    created = ds.attrs["date_created"]
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", created)
    assert ds.attrs["history"].startswith(f"{created} polyseg_mol {pm.__version__}")
    assert ds.z.attrs["axis"] == "Z" and ds.z.attrs["positive"] == "up"
    for name in (*ds.data_vars, *ds.coords):
        assert ds[name].attrs["long_name"] and ds[name].attrs["units"] == "1", name
    assert not [k for k, v in ds.attrs.items() if k.startswith(("stats_", "invariant_")) and isinstance(v, str)]
    assert np.isnan(ds.attrs["stats_linear_solves"])
    np.testing.assert_array_equal(ds["steady_criterion"].values, r.steady_criterion)
    assert {k: ds.attrs[f"invariant_{k}"] for k in r.invariants} == r.invariants
    back = pm.load(path)
    assert back == r and back.stats["linear_solves"] is None and back.invariants == r.invariants


def test_a_file_with_n_a_statistics_still_loads(runs, tmp_path):
    """Files written before statistics were stored as NaN said "n/a"; they read back as None."""
    r = runs["cvode"]
    ds = r.to_dataset()
    ds.attrs["stats_linear_solves"] = "n/a"
    ds.to_netcdf(tmp_path / "old.nc")
    assert pm.load(tmp_path / "old.nc") == r


def test_a_file_without_the_newer_attributes_still_loads(runs, tmp_path):
    r = runs["tvd"]
    ds = r.to_dataset()
    for name in ("options", "compile_times"):
        del ds.attrs[name]
    ds.to_netcdf(tmp_path / "old.nc")
    back = pm.load(tmp_path / "old.nc")
    assert back.options == {} and back.compile_times == {}
    assert back == dataclasses.replace(r, options={}, compile_times={})


def test_another_format_is_one_registration(runs, tmp_path, monkeypatch):
    """A format defined here, with no package file changed, saves and loads a result by its suffix."""
    def write(path, data):
        with open(path, "wb") as fh:
            pickle.dump(data, fh)

    def read(path):
        with open(path, "rb") as fh:
            return pickle.load(fh)

    monkeypatch.setattr(io._formats, "FORMATS", dict(io.FORMATS))
    io.register(io.Format(".pkl", "pickled DatasetParts", ("dataset",), write, read))
    assert io.known("dataset") == [".nc", ".pkl"]
    r = runs["cvode"]
    assert pm.load(r.save(tmp_path / "run.pkl")) == r
    with pytest.raises(ValueError, match="a lower-case suffix starting with '.'"):
        io.register(io.Format("pkl", "no dot", ("dataset",), write, read))


def test_save_together_writes_all_or_none(tmp_path, monkeypatch):
    table = pd.DataFrame({"a": [1, 2], "b": [0.5, float("nan")]})
    paths = io.save_together([(tmp_path / "t.nc", table, "dataset"), (tmp_path / "t.csv", table, "table")])
    assert paths == [tmp_path / "t.nc", tmp_path / "t.csv"]
    assert (tmp_path / "t.csv").read_text() == "a,b\n1,0.5\n2,\n"
    with xr.open_dataset(tmp_path / "t.nc") as ds:
        np.testing.assert_array_equal(ds["a"].values, [1, 2])

    def broken(path, table):
        raise RuntimeError("disk full")

    monkeypatch.setitem(io.FORMATS, ".csv", dataclasses.replace(io.FORMATS[".csv"], write=broken))
    with pytest.raises(RuntimeError, match="disk full"):
        io.save_together([(tmp_path / "u.nc", table, "dataset"), (tmp_path / "u.csv", table, "table")])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv", "t.nc"]  # neither u file, no temporary


def test_the_point_store_keeps_a_record_exactly(tmp_path):
    store = PointStore(tmp_path / "points")
    record = {"status": "ok", "message": "", "stats": {"steps": 3, "wall_time": 0.25, "min_phi": float("nan")},
              "values": {"q": np.float64(0.1), "profile": np.array([0.1, np.nan, 1e-300]),
                         "phi": np.arange(6.0).reshape(2, 3) / 7}}
    store.save(4, "key-4", record)
    assert store.path(4).name == "point-00004.nc"
    back = store.load(4, "key-4")
    assert (back["status"], back["message"]) == ("ok", "")
    assert json.dumps(back["stats"]) == json.dumps(record["stats"])
    assert back["values"].keys() == record["values"].keys()
    for name, value in record["values"].items():
        np.testing.assert_array_equal(back["values"][name], value, err_msg=name)
    assert store.load(4, "another key") is None and store.load(5, "key-4") is None


def test_an_interrupt_just_after_the_temporary_file_appears_leaves_no_file(tmp_path, monkeypatch):
    """The temporary file's name is recorded before the file exists: a Ctrl-C between its creation
    and the first write (seen when a loaded machine deschedules the writer there) leaves nothing."""
    real_open = os.open

    def open_then_interrupt(*args, **kwargs):
        os.close(real_open(*args, **kwargs))
        raise KeyboardInterrupt

    monkeypatch.setattr(_files.os, "open", open_then_interrupt)
    table = {"a": [1.0, 2.0]}

    with pytest.raises(KeyboardInterrupt):
        io.save(tmp_path / "t.csv", pd.DataFrame(table), kind="table")
    with pytest.raises(KeyboardInterrupt), _files.written(tmp_path / "u.nc"):
        pass
    assert list(tmp_path.iterdir()) == []
