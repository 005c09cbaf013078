"""The ``polyseg`` command line: run, scenes, methods, plot, and bad input."""

import io
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from polyseg_mol import Scene, SolverError, solve
from polyseg_mol.cli import _main as cli
from polyseg_mol.cli import main, parse_value
from polyseg_mol.integrators import METHODS
from polyseg_mol.io._progress import Progress, TimeBar
from polyseg_mol.io.plotting import plot_fig2, save_figure

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def fig2_nc(tmp_path_factory):
    """One paper-fig2 TVD run written by ``polyseg run --out``, shared by the module."""
    path = tmp_path_factory.mktemp("fig2") / "r.nc"
    assert main(["run", "paper-fig2", "--out", str(path), "--quiet"]) == 0
    return path


def _is_png(path):
    return path.read_bytes()[:8] == PNG_MAGIC


# -- run ----------------------------------------------------------------------
def test_run_writes_netcdf_at_paper_times(fig2_nc):
    with xr.open_dataset(fig2_nc) as ds:
        assert ds["phi"].dims == ("t", "z", "s")
        assert ds["phi"].shape == (4, 20, 10)
        np.testing.assert_allclose(ds["t"].values, [0.0, 2.0, 5.0, 25.0])
        assert ds.attrs["scene_name"] == "paper-fig2"
        assert ds.attrs["method"] == "tvd"
        # big grains end up on top, fines at the base
        assert ds["sbar"].values[-1, -1] > ds["sbar"].values[-1, 0]


def test_run_prints_summary(capsys):
    assert main(["run", "paper-fig2"]) == 0
    out, err = capsys.readouterr()
    for text in ("paper-fig2", "tvd", "20 x 10", "base", "middle", "top", "mass error",
                 "partition error", "steps", "RHS evaluations", "wall time"):
        assert text in out
    assert err == ""  # not a TTY: no progress bar


def test_run_quiet_prints_nothing(capsys, tmp_path):
    assert main(["run", "paper-fig2", "--quiet", "--out", str(tmp_path / "q.nc")]) == 0
    assert capsys.readouterr() == ("", "")
    assert (tmp_path / "q.nc").is_file()


def test_set_overrides_numbers_and_lists(tmp_path):
    out = tmp_path / "c.nc"
    argv = ["run", "paper-fig2", "--set", "physics.C=0.5", "--set", "time.t_end=1.0",
            "--set", "time.outputs=[0.0, 0.5, 1.0]", "--out", str(out), "-q"]
    assert main(argv) == 0
    with xr.open_dataset(out) as ds:
        np.testing.assert_allclose(ds["t"].values, [0.0, 0.5, 1.0])
        scene = Scene.from_dict(tomllib.loads(ds.attrs["scene_toml"]))
    assert scene.C == 0.5 and scene.t_end == 1.0


def test_set_sizes_and_bare_string(tmp_path):
    out = tmp_path / "b.nc"
    argv = ["run", "fig4a", "--set", "sizes.values=[0.4,1.0]", "--set", "numerics.limiter=minmod",
            "--set", "time.t_end=0.5", "--set", "time.outputs=[0.0,0.5]", "--method", "tvd-ssprk2",
            "--cfl", "0.5", "--out", str(out), "-q"]
    assert main(argv) == 0
    with xr.open_dataset(out) as ds:
        np.testing.assert_allclose(ds["s"].values, [0.4, 1.0])
        assert 'limiter = "minmod"' in ds.attrs["scene_toml"]
        assert ds.attrs["method"] == "tvd-ssprk2"


@pytest.mark.parametrize("method, option, value", [("tvd", "cfl", 0.2), ("cvode", "atol", 1e-4)])
def test_cfl_and_atol_reach_the_solver(tmp_path, method, option, value):
    """The run is the API's run with that option, bit for bit, and not the default one (tvd at cfl 0.2
    takes twice its default 0.4's steps; cvode at atol 1e-4 about half of its default 1e-12's)."""
    out = tmp_path / "o.nc"
    argv = ["run", "paper-fig2", "--set", "time.t_end=1.0", "--set", "time.outputs=[0.0, 1.0]", "--method", method,
            f"--{option}", str(value), "--out", str(out), "-q"]
    assert main(argv) == 0
    scene = Scene.builtin("paper-fig2").replace(t_end=1.0, outputs=(0.0, 1.0))
    given, default = solve(scene, method, **{option: value}), solve(scene, method)
    with xr.open_dataset(out) as ds:
        np.testing.assert_array_equal(ds["phi"].values, given.phi)
        assert int(ds.attrs["stats_steps"]) == given.stats["steps"]
    assert abs(given.stats["steps"] - default.stats["steps"]) > 0.4 * default.stats["steps"]
    assert np.abs(given.phi - default.phi).max() > 1e-6


def test_set_inline_tables_for_layers(tmp_path):
    out = tmp_path / "l.nc"
    layers = "[{top = 0.5, fractions = [0.0, 1.0]}, {top = 1.0, fractions = [1.0, 0.0]}]"
    argv = ["run", "fig4a", "--set", "mixture.kind=layered", "--set", f"mixture.layers={layers}",
            "--set", "time.t_end=0.5", "--set", "time.outputs=[0.0,0.5]", "--out", str(out), "-q"]
    assert main(argv) == 0
    with xr.open_dataset(out) as ds:
        sbar0 = ds["sbar"].values[0]
    assert sbar0[0] == pytest.approx(1.0) and sbar0[-1] == pytest.approx(0.5)


@pytest.mark.parametrize(("text", "value"), [
    ("0.5", 0.5), ("3", 3), ("-1e-3", -1e-3), ("[0.4, 1.0]", [0.4, 1.0]), ("true", True),
    ("minmod", "minmod"), ('"quoted"', "quoted"), ("a b", "a b"), ("1\nx = 2", "1\nx = 2"),
])
def test_parse_value(text, value):
    assert parse_value(text) == value


def _png_size(path):
    """``(width, height)`` in pixels from the PNG's IHDR chunk."""
    head = path.read_bytes()[:24]
    assert head[:8] == PNG_MAGIC and head[12:16] == b"IHDR"
    return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")


def _drawn_figures(monkeypatch):
    """The figures the CLI hands to save_figure, kept (and still written) so that a test can read them."""
    import polyseg_mol.io.plotting as plotting

    drawn, save = [], plotting.save_figure

    def keep(fig, path):
        drawn.append(fig)
        return save(fig, path)
    monkeypatch.setattr(plotting, "save_figure", keep)
    return drawn


def _check_fig2(fig, ds):
    """The Fig. 2 figure of ``ds``: the sbar map holds sbar(t, z), each third's panel one curve of the
    mean phi(s) over its cells per output time, labelled and styled as the paper's."""
    phi, sbar, t = ds["phi"].values, ds["sbar"].values, ds["t"].values
    axes = fig.axes
    assert len(axes) == 5  # the map, the top, middle and bottom thirds, the map's colour bar
    assert (axes[0].get_xlabel(), axes[0].get_ylabel(), axes[0].get_title()) == ("$t$", "$z$", "paper-fig2 (tvd)")
    (mesh,) = axes[0].collections
    np.testing.assert_array_equal(np.asarray(mesh.get_array()).reshape(sbar.T.shape), sbar.T)
    nz = phi.shape[1]
    thirds = np.array_split(np.arange(nz), 3)[::-1]  # cells bottom up: the top third first
    for panel, cells, label in zip(axes[1:4], thirds, ("top", "middle", "bottom"), strict=True):
        assert panel.get_title().startswith(f"{label} third") and panel.get_ylabel() == r"$\phi$"
        lines = panel.get_lines()
        assert [line.get_label() for line in lines] == [f"t = {x:g}" for x in t]
        assert [line.get_linestyle() for line in lines][-1] == "-"  # solid at the last time
        for k, line in enumerate(lines):
            np.testing.assert_array_equal(line.get_xdata(), ds["s"].values)
            np.testing.assert_allclose(line.get_ydata(), phi[k, cells].mean(axis=0), rtol=1e-14)
    assert axes[3].get_xlabel() == "$s$"


def test_run_plot_writes_png(tmp_path, monkeypatch):
    drawn = _drawn_figures(monkeypatch)
    fig, out = tmp_path / "fig.png", tmp_path / "r.nc"
    assert main(["run", "paper-fig2", "--plot", str(fig), "--out", str(out), "-q"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig.png", "r.nc"]  # no temporary files left
    (figure,) = drawn
    with xr.open_dataset(out) as ds:
        _check_fig2(figure, ds)
    width, height = _png_size(fig)
    assert (width, height) == tuple(round(x * figure.dpi) for x in figure.get_size_inches())  # 6 x 8 inches


def test_run_scene_from_toml_file(tmp_path, capsys):
    path = tmp_path / "mine.toml"
    Scene.builtin("paper-fig2").replace(name="mine", t_end=1.0, outputs=(0.0, 1.0)).to_toml(path)
    assert main(["run", str(path)]) == 0
    assert "mine" in capsys.readouterr().out


# -- scenes, methods ----------------------------------------------------------
def test_scenes_lists_builtins(capsys):
    assert main(["scenes"]) == 0
    out = capsys.readouterr().out
    for name in ("paper-fig2", "fig4a", "fig4b"):
        assert name in out
    assert "Fig. 2" in out  # descriptions too


def test_methods_lists_registry(capsys):
    assert main(["methods"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == list(METHODS)
    assert all(len(line.split()) > 1 for line in lines)


def test_python_dash_m_scenes():
    proc = subprocess.run([sys.executable, "-m", "polyseg_mol", "scenes"], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "paper-fig2" in proc.stdout


def test_help_exits_zero(capsys):
    assert main(["--help"]) == 0
    assert "run" in capsys.readouterr().out


# -- plot ---------------------------------------------------------------------
def test_plot_writes_png(fig2_nc, tmp_path, monkeypatch):
    drawn = _drawn_figures(monkeypatch)
    fig = tmp_path / "fig2.png"
    assert main(["plot", str(fig2_nc), "--out", str(fig)]) == 0
    (figure,) = drawn
    with xr.open_dataset(fig2_nc) as ds:
        _check_fig2(figure, ds)
    assert _png_size(fig) == tuple(round(x * figure.dpi) for x in figure.get_size_inches())


def test_plot_default_name_and_other_format(fig2_nc, tmp_path):
    local = tmp_path / "copy.nc"
    local.write_bytes(fig2_nc.read_bytes())
    assert main(["plot", str(local)]) == 0
    assert _is_png(tmp_path / "copy.png")
    assert main(["plot", str(local), "--out", str(tmp_path / "copy.pdf")]) == 0
    assert (tmp_path / "copy.pdf").read_bytes()[:4] == b"%PDF"


def test_plot_fig2_takes_a_result_with_many_times(tmp_path):
    scene = Scene.builtin("fig4a").replace(t_end=2.0, outputs=None)  # 51 output times
    result = solve(scene)
    path = save_figure(plot_fig2(result), tmp_path / "many.png")
    assert _is_png(path)
    one = solve(scene, t_eval=[2.0])  # a single output time still draws
    assert _is_png(save_figure(plot_fig2(one.to_xarray()), tmp_path / "one.png"))


# -- bad input ----------------------------------------------------------------
def _assert_usage_error(capsys, argv, field, out_path, code=2):
    rc = main(argv)
    out, err = capsys.readouterr()
    assert rc == code, (argv, out, err)
    assert "Traceback" not in out + err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("polyseg: error: ")
    assert field in lines[0], (field, lines[0])
    assert not out_path.exists()


BAD_RUNS = [
    (["nosuch-scene"], "nosuch-scene"),
    (["{tmp}/missing.toml"], "missing.toml"),
    (["paper-fig2", "--set", "physics.foo=1"], "physics.foo"),
    (["paper-fig2", "--set", "numerics.limiter=bogus"], "numerics.limiter"),
    (["paper-fig2", "--set", "numerics.flux=bogus"], "numerics.flux"),
    (["paper-fig2", "--method", "bogus"], "method"),
    (["paper-fig2", "--set", "physics.C=abc"], "physics.C"),
    (["paper-fig2", "--set", "grid.nz=2.5"], "grid.nz"),
    (["paper-fig2", "--set", "physics.C=-1"], "physics.C"),
    (["paper-fig2", "--set", "physics.D=-0.001"], "physics.D"),
    (["paper-fig2", "--set", "grid.nz=2"], "grid.nz"),
    (["fig4a", "--set", "sizes.values=[0.4,1.2]"], "sizes.values"),
    (["fig4a", "--set", "sizes.values=[0.0,1.0]"], "sizes.values"),
    (["fig4a", "--set", "sizes.values=[1.0,0.5]"], "sizes.values"),
    (["fig4a", "--set", "mixture.fractions=[0.3,0.3]"], "mixture.fractions"),
    (["paper-fig2", "--set", "time.t_end=0"], "time.t_end"),
    (["paper-fig2", "--set", "time.t_end=-1"], "time.t_end"),
    (["paper-fig2", "--set", "nokeyvalue"], "--set"),
    (["paper-fig2", "--rtol", "1e-6"], "rtol"),
    (["paper-fig2", "--rtol", "abc"], "--rtol"),
    (["paper-fig2", "--cfl", "2"], "cfl"),
    (["paper-fig2", "--plot", "{tmp}/nodir/fig.png"], "--plot"),
    (["paper-fig2", "--plot", "{tmp}/fig.xyz"], "--plot"),
    (["paper-fig2", "--plot", "{tmp}"], "--plot"),
    (["paper-fig2", "--bogus-option"], "--bogus-option"),
]


@pytest.mark.parametrize(("args", "field"), BAD_RUNS)
def test_run_bad_input_exits_2(capsys, tmp_path, args, field):
    out = tmp_path / "out.nc"
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    _assert_usage_error(capsys, ["run", *args, "--out", str(out)], field, out)
    assert list(tmp_path.iterdir()) == []


def test_run_bad_scene_file(capsys, tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[physics]\nfoo = 1\n")
    out = tmp_path / "out.nc"
    _assert_usage_error(capsys, ["run", str(path), "--out", str(out)], "physics.foo", out)
    path.write_text("[physics\n")
    _assert_usage_error(capsys, ["run", str(path), "--out", str(out)], "bad.toml", out)


@pytest.mark.parametrize("where", ["nodir/out.nc", "."])
def test_run_unwritable_out(capsys, tmp_path, where):
    out = tmp_path / where
    _assert_usage_error(capsys, ["run", "paper-fig2", "--out", str(out)], "--out",
                        tmp_path / "nodir" / "out.nc")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0, reason="root can write anywhere")
def test_run_read_only_directory(capsys, tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        out = ro / "out.nc"
        _assert_usage_error(capsys, ["run", "paper-fig2", "--out", str(out)], "--out", out)
        assert list(ro.iterdir()) == []
    finally:
        ro.chmod(0o755)


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="needs Linux /proc")
def test_run_unwritable_directory_even_for_root(capsys):
    out = Path("/proc/polyseg-out.nc")
    _assert_usage_error(capsys, ["run", "paper-fig2", "--out", str(out)], "--out", out)


def test_saving_onto_a_directory_names_the_path_given(tmp_path):
    """Result.save / to_netcdf onto a directory: the error names that path (not a temporary file),
    says it is a directory, and nothing is written into it."""
    result = solve(Scene.builtin("paper-fig2").override({"grid.nz": 8, "time.t_end": 0.1}), "tvd")
    for name in ("a_directory", "run.nc"):
        (tmp_path / name).mkdir()
    (tmp_path / "link.nc").symlink_to(tmp_path / "run.nc")
    for name in ("a_directory", "run.nc", "link.nc"):
        given = str(tmp_path / name)
        for write in (result.to_netcdf, result.save):
            with pytest.raises(IsADirectoryError) as caught:
                write(given)
            assert str(caught.value) == f"{given!r} is a directory; give the name of a file to write"
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["a_directory", "link.nc", "run.nc"]


def test_run_same_out_and_plot(capsys, tmp_path):
    out, fig = tmp_path / "same.nc", tmp_path / "same.png"
    fig.symlink_to(out)  # two names, one file
    _assert_usage_error(capsys, ["run", "paper-fig2", "--out", str(out), "--plot", str(fig)], "--plot: must differ",
                        out)


@pytest.mark.parametrize("name, message", [
    ("r.txt", "--out: '{path}': the suffix '.txt' names no known format; a dataset is written as one of .nc"),
    ("r.csv", "--out: '{path}': '.csv' is CSV, which holds a table, not a dataset; a dataset is written as one of .nc"),
    ("r", "--out: '{path}': no suffix to name its format; a dataset is written as one of .nc"),
])
def test_run_out_suffix_names_the_format(capsys, tmp_path, name, message):
    out = tmp_path / name
    _assert_usage_error(capsys, ["run", "paper-fig2", "--out", str(out)], message.format(path=out), out)
    assert list(tmp_path.iterdir()) == []


def test_plot_bad_input(capsys, tmp_path, fig2_nc):
    fig = tmp_path / "fig.png"
    _assert_usage_error(capsys, ["plot", str(tmp_path / "missing.nc"), "--out", str(fig)], "missing.nc", fig)
    junk = tmp_path / "junk.nc"
    junk.write_text("not netCDF")
    _assert_usage_error(capsys, ["plot", str(junk), "--out", str(fig)], "junk.nc", fig)
    _assert_usage_error(capsys, ["plot", str(fig2_nc), "--out", str(tmp_path / "no" / "f.png")], "--out",
                        tmp_path / "no" / "f.png")
    _assert_usage_error(capsys, ["plot", str(fig2_nc), "--out", str(tmp_path / "f.xyz")], "--out",
                        tmp_path / "f.xyz")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["junk.nc"]


def test_plot_netcdf_without_phi(capsys, tmp_path):
    other = tmp_path / "other.nc"
    xr.Dataset({"x": ("n", np.arange(3.0))}).to_netcdf(other)
    fig = tmp_path / "fig.png"
    _assert_usage_error(capsys, ["plot", str(other), "--out", str(fig)], "phi", fig)


@pytest.mark.parametrize("argv", [[], ["bogus"], ["run"], ["plot"]])
def test_missing_or_unknown_command(capsys, argv):
    rc = main(argv)
    out, err = capsys.readouterr()
    assert rc == 2
    assert len(err.splitlines()) == 1 and err.startswith("polyseg: error: ")
    assert "Traceback" not in out + err


def test_solver_error_exits_1(capsys, tmp_path, monkeypatch):
    def failing_solve(scene, **kwargs):
        raise SolverError("tvd", 1.5, {"steps": 3, "wall_time": 0.1}, "the state became NaN", "lower cfl")

    monkeypatch.setattr(cli, "solve", failing_solve)
    out = tmp_path / "out.nc"
    _assert_usage_error(capsys, ["run", "paper-fig2", "--out", str(out), "--plot", str(tmp_path / "f.png")],
                        "failed at t = 1.5", out, code=1)
    assert list(tmp_path.iterdir()) == []


# -- progress bar -------------------------------------------------------------
class _TTY(io.StringIO):
    def isatty(self):
        return True


def test_progress_bar_silent_without_tty():
    stream = io.StringIO()
    with TimeBar(10.0, stream, terminal_only=True, delay=0, interval=0) as bar:
        bar(Progress(5.0, 1e-3, 10.0, 3))
    assert not bar.active and stream.getvalue() == ""


def test_progress_bar_is_tqdm_on_a_tty_shows_t_dt_and_steps_to_go_and_clears():
    stream = _TTY()
    with TimeBar(10.0, stream, terminal_only=True, delay=0, interval=0) as bar:
        from tqdm.std import tqdm

        assert isinstance(bar._bar, tqdm)
        bar(Progress(5.0, 1e-3, 10.0, 3))
        drawn = stream.getvalue()
        assert drawn.endswith(" 50.0%|#####     | t = 5 / 10  dt = 1.00e-03, ~5e+03 steps to go")
    assert stream.getvalue().endswith("\r")  # erased (tqdm's leave=False)
    with TimeBar(10.0, stream, terminal_only=True, delay=0, interval=0) as bar:
        bar(Progress(2.5, float("nan"), 10.0, None))  # a compiled diffrax solve: t only
        assert stream.getvalue().endswith(" 25.0%|##5       | t = 2.5 / 10")
    quiet = _TTY()
    with TimeBar(10.0, quiet, enabled=False, terminal_only=True, delay=0, interval=0) as bar:
        bar(Progress(5.0, 1e-3, 10.0, 3))
    assert quiet.getvalue() == ""


def test_run_draws_no_bar_off_a_terminal_and_the_bar_on_one(capsys, monkeypatch):
    """polyseg run: stderr stays empty when it is not a terminal; on one the tqdm bar gets the run's reports."""
    import polyseg_mol.cli._main as cli_main

    assert main(["run", "fig4a", "--set", "time.t_end=0.2", "--set", "grid.nz=10"]) == 0
    assert capsys.readouterr().err == ""
    reports = []

    class Recorder(TimeBar):
        def __call__(self, p):
            reports.append(p)

    monkeypatch.setattr(cli_main, "TimeBar", lambda t_end, **kw: Recorder(t_end, _TTY(), **kw))
    assert main(["run", "fig4a", "--set", "time.t_end=0.2", "--set", "grid.nz=10"]) == 0
    assert reports and all(isinstance(p, Progress) and p.t_end == 0.2 and p.dt > 0 for p in reports)
    assert float(reports[-1]) == 0.2 and reports[-1].steps == len(reports)


def test_run_backend_and_cache_options(capsys, tmp_path, monkeypatch):
    from polyseg_mol import cache

    monkeypatch.setattr(cache, "_configured", [])  # --cache-dir configures this process
    assert main(["run", "paper-fig2", "--method", "cvode-gmres", "--backend", "numpy",
                 "--cache-dir", str(tmp_path / "programs")]) == 0
    out = capsys.readouterr().out
    assert "method           cvode-gmres (RHS on numpy)\n" in out and "program cache" not in out
    assert cache.directory() == str(tmp_path / "programs")
    assert main(["run", "paper-fig2", "--backend", "jax"]) == 2
    assert "option 'backend' of method 'tvd': must be one of 'auto', 'numpy', 'numba'" in capsys.readouterr().err
    assert main(["run", "paper-fig2", "--cache-dir", str(tmp_path), "--no-cache"]) == 2
    assert "not allowed with argument" in capsys.readouterr().err
    monkeypatch.undo()
    if "jax" in sys.modules:  # point JAX back at the session's cache
        cache.apply()
