"""polyseg sweep and polyseg converge: tables, files beside --out, resume, and bad input (exit 2, nothing written)."""

import csv

import pytest
import xarray as xr

from polyseg_mol.cli import main


def test_sweep_writes_table_store_and_resumes(tmp_path, capsys):
    out = tmp_path / "f4.nc"
    argv = ["sweep", "fig4b", "--set", "grid.nz=8", "--vary", "mixture.fractions=[[0.2, 0.8], [0.5, 0.5]]",
            "--workers", "0", "--out", str(out)]
    assert main(argv) == 0
    first = capsys.readouterr().out
    assert "segregation_time" in first and "(2 computed, 0 loaded" in first
    rows = list(csv.DictReader(open(out.with_suffix(".csv"))))
    assert [r["status"] for r in rows] == ["ok", "ok"] and float(rows[1]["segregation_time"]) > 0
    assert len(list((tmp_path / "f4.nc.points").glob("point-*.nc"))) == 2
    assert main([*argv, "--resume"]) == 0
    assert "(0 computed, 2 loaded" in capsys.readouterr().out
    ds = xr.open_dataset(out)
    assert ds.status.values.tolist() == ["ok", "ok"]
    ds.close()


@pytest.mark.parametrize("extra, message", [
    (["--vary", "physics.C=0.5"], "--vary: the values of physics.C must be a JSON list"),
    (["--vary", "physics.C=[0.5"], "--vary: the values of physics.C are not a JSON list"),
    (["--vary", "physics.Q=[1]"], "physics.Q: not a scene key or solve setting"),
    (["--vary", "physics.C=[1]", "--resume"], "--resume: needs --out"),
    # a fixed option beside the same one swept would be silently replaced by the swept values
    (["--set", "grid.nz=8", "--set", "time.t_end=0.1", "--vary", 'method=["tvd", "cvode"]', "--method", "cvode"],
     "--method: the method is swept (--vary method=...); give one or the other"),
    (["--set", "grid.nz=8", "--set", "time.t_end=0.1", "--vary", "cfl=[0.4, 0.2]", "--cfl", "0.05"],
     "cfl: both swept and given as a fixed setting (0.05); give one or the other"),
])
def test_sweep_bad_input(extra, message, tmp_path, capsys):
    assert main(["sweep", "fig4b", "--workers", "0", *extra]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def test_converge_reports_orders_and_writes_them(tmp_path, capsys):
    out = tmp_path / "conv.nc"
    assert main(["converge", "paper-fig2", "--refine", "cfl=0.8,0.4,0.2", "--method", "tvd", "--set",
                 "time.t_end=1", "--set", "numerics.limiter=vanalbada", "--out", str(out),
                 "--plot", str(tmp_path / "conv.png")]) == 0
    assert "self-convergence" in capsys.readouterr().out
    rows = list(csv.DictReader(open(out.with_suffix(".csv"))))
    assert "order" in rows[0] and abs(float(rows[1]["order"]) - 1.0) < 0.1
    assert (tmp_path / "conv.png").stat().st_size > 0 and out.exists()
    with xr.open_dataset(out) as ds:  # the study's dataset, its settings as attributes
        assert (ds.attrs["refined"], ds.attrs["source"]) == ("cfl", "polyseg_mol.studies.Convergence")
        assert ds["order"].values[1] == pytest.approx(float(rows[1]["order"]))


@pytest.mark.parametrize("extra, message", [
    (["--out", "{tmp}/t.csv"], "--out: '{tmp}/t.csv': '.csv' is CSV, which holds a table, not a dataset"),
    (["--out", "{tmp}/t.txt"], "--out: '{tmp}/t.txt': the suffix '.txt' names no known format"),
    (["--plot", "{tmp}/c.xyz"], "--plot: figure format 'xyz'"),
])
def test_study_outputs_are_checked_before_any_work(extra, message, tmp_path, capsys):
    extra = [a.replace("{tmp}", str(tmp_path)) for a in extra]
    assert main(["converge", "paper-fig2", "--refine", "nz=10,20", *extra]) == 2
    assert message.replace("{tmp}", str(tmp_path)) in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("extra, message", [
    (["--refine", "dz=1,2"], "refine: one of"),
    (["--refine", "nz=a,b"], "--refine: levels must be numbers"),
    (["--refine", "nz=10,20", "--reference", "riemann"], "Riemann solution"),
    (["--refine", "cfl=0.4,0.2", "--cfl", "0.05", "--set", "grid.nz=8", "--set", "time.t_end=0.1"],
     "cfl: both swept and given as a fixed setting (0.05)"),
])
def test_converge_bad_input(extra, message, tmp_path, capsys):
    assert main(["converge", "paper-fig2", "--out", str(tmp_path / "c.nc"), *extra]) == 2
    assert message in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_compare_writes_table_and_picture(tmp_path, capsys):
    out = tmp_path / "wp.nc"
    assert main(["compare", "paper-fig2", "--set", "grid.nz=10", "--set", "sizes.ns=4", "--set", "time.t_end=1",
                 "--methods", "tvd-ssprk3,cvode", "--rtols", "1e-4,1e-6", "--cfls", "0.8,0.4", "--repeats", "1",
                 "--out", str(out), "--plot", str(tmp_path / "wp.png")]) == 0
    printed = capsys.readouterr().out
    assert "Pareto front:" in printed
    rows = list(csv.DictReader(open(out.with_suffix(".csv"))))
    assert [(r["method"], float(r["value"])) for r in rows] == [("tvd-ssprk3", 0.8), ("tvd-ssprk3", 0.4),
                                                               ("cvode", 1e-4), ("cvode", 1e-6)]
    assert (tmp_path / "wp.png").stat().st_size > 0


def test_compare_bad_input(tmp_path, capsys):
    assert main(["compare", "paper-fig2", "--methods", "tvd,nope", "--out", str(tmp_path / "x.nc")]) == 2
    assert "method: unknown method 'nope'" in capsys.readouterr().err
    assert main(["compare", "paper-fig2", "--methods", "cvode", "--rtols", "a"]) == 2
    assert "--rtols: comma-separated numbers" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("option, message", [
    (["--method", "cvode"], "--method: not an option of compare; name the methods to compare with --methods"),
    (["--rtol", "1e-5"], "--rtol: not an option of compare; compare varies rtol: give its values with --rtols"),
    (["--cfl=0.1"], "--cfl: not an option of compare; compare varies cfl: give its values with --cfls"),
    (["--atol", "1e-9"], "--atol: not an option of compare"),
    (["--backend", "numpy"], "unrecognized arguments: --backend numpy"),
])
def test_compare_refuses_the_options_of_one_method(option, message, tmp_path, capsys):
    """compare names its methods and varies their settings: a single method's option would be ignored."""
    assert main(["compare", "paper-fig2", "--set", "grid.nz=8", "--set", "sizes.ns=3", "--set", "time.t_end=0.1",
                 "--methods", "tvd", "--cfls", "0.8", "--repeats", "1", "--quiet", *option,
                 "--out", str(tmp_path / "wp.nc")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("polyseg: error: ") and message in err and err.count("\n") == 1
    assert list(tmp_path.iterdir()) == []
    assert main(["compare", "--help"]) == 0
    shown = capsys.readouterr().out
    assert "--methods" in shown and not any(o in shown.split() for o in ("--method", "--rtol", "--cfl", "--atol"))


def test_stability_command(tmp_path, capsys):
    out = tmp_path / "map.nc"
    assert main(["stability", "--methods", "tvd,cvode", "--scenes", "nz=3;trace 1e-12", "--timeout", "30",
                 "--workers", "2", "--out", str(out), "--plot", str(tmp_path / "map.png")]) == 0
    printed = capsys.readouterr().out
    assert "cells: ok 3, mass 1" in printed
    rows = list(csv.DictReader(open(out.with_suffix(".csv"))))
    # cvode's default atol (1e-9) is far above the trace's volume (1e-12): its mass is not kept
    assert {(r["scene"], r["method"], r["class"]) for r in rows} == {
        ("nz=3", "tvd", "ok"), ("nz=3", "cvode", "ok"), ("trace 1e-12", "tvd", "ok"),
        ("trace 1e-12", "cvode", "mass")}
    assert main(["stability", "--scenes", "nz=4"]) == 2
    assert "--scenes: unknown scene 'nz=4'" in capsys.readouterr().err


def test_written_files_follow_the_umask(tmp_path, capsys):
    import os
    import stat

    out = tmp_path / "s.nc"
    old = os.umask(0o022)
    try:
        assert main(["sweep", "fig4b", "--set", "grid.nz=8", "--vary", "physics.C=[1.0]", "--workers", "0",
                     "--out", str(out)]) == 0
    finally:
        os.umask(old)
    for path in (out, out.with_suffix(".csv"), next((tmp_path / "s.nc.points").glob("point-*.nc"))):
        assert stat.S_IMODE(path.stat().st_mode) == 0o644, path
