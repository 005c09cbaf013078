"""The sweep engine: points, executors (in-process, worker processes, dask), containment, store and resume."""

import os
import re
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

import polyseg_mol as pm

BI = pm.Scene.builtin("fig4b").replace(nz=10)
VARY = {"mixture.fractions": [[0.2, 0.8], [0.5, 0.5]], "grid.nz": [8, 10]}


def crash(result):
    """A quantity that kills its process, as SuperLU_MT's exit on an allocation failure does."""
    os._exit(7)


def without_timing(ds):
    out = ds.drop_vars(["wall_time", "compile_time", "peak_rss_mb"])
    out.attrs = {}
    return out


@pytest.fixture(scope="module")
def in_process():
    return pm.sweep(BI, VARY, outputs=["segregation_time", "sbar", "mass_error"], workers=0)


def test_product_sweep_is_labelled_and_matches_single_runs(in_process):
    ds = in_process
    # dots as double underscores, so that attribute access works; list values a numeric coordinate
    assert dict(ds.sizes) == {"mixture__fractions": 2, "grid__nz": 2, "cell": 10, "mixture__fractions_item": 2}
    assert ds.grid__nz.values.tolist() == [8, 10] and ds.grid__nz.attrs["key"] == "grid.nz"
    assert ds.mixture__fractions.values.tolist() == [0, 1]  # the index of the values
    values = ds.mixture__fractions_values
    assert values.dims == ("mixture__fractions", "mixture__fractions_item") and values.dtype == float
    assert values.values.tolist() == [[0.2, 0.8], [0.5, 0.5]] and values.attrs["key"] == "mixture.fractions"
    assert (ds.status == "ok").all() and ds.attrs["computed"] == 4
    assert (ds.attrs["methods"], ds.attrs["quantities"]) == ("tvd", "segregation_time, sbar, mass_error")
    single = pm.segregation_time(BI.replace(fractions=(0.5, 0.5), nz=8))
    assert ds.segregation_time.sel(grid__nz=8, mixture__fractions=1).values == single
    assert np.isnan(ds.sbar.sel(grid__nz=8).values[:, 8:]).all()  # padded beyond nz = 8
    assert (ds.steps > 0).all() and (ds.mass_error < 1e-12).all()


def test_zip_and_solve_settings_sweep():
    ds = pm.sweep(BI, {"method": ["tvd", "cvode"], "rtol": [None, 1e-6]}, zip=True, outputs=["t_final"],
                  workers=0)
    assert dict(ds.sizes) == {"point": 2}
    assert ds.method.values.tolist() == ["tvd", "cvode"] and (ds.status == "ok").all()
    assert ds.rtol.dtype == float and np.isnan(ds.rtol.values[0]) and ds.rtol.values[1] == 1e-6  # not "null"
    cfl = pm.sweep(BI, {"cfl": [0.4, 0.2]}, outputs=["t_final"], workers=0)
    assert cfl.steps.values[1] > 1.9 * cfl.steps.values[0]


@pytest.mark.parametrize("vary, options, message", [
    ({"physics.X": [1]}, {}, "physics.X: not a scene key or solve setting"),
    ({"physics.C": 1.0}, {}, "physics.C: the values to sweep must be a list"),
    ({"physics.C": [1.0], "grid.nz": [8, 9]}, {"zip": True}, "zipped lists must have equal lengths"),
    ({"physics.C": [-1.0]}, {}, "physics.C: must be"),
    ({"method": ["nope"]}, {}, "method: unknown method 'nope'"),
    ({"physics.C": [1.0]}, {"outputs": ["speed"]}, "outputs: unknown quantity 'speed'"),
    ({"physics.C": [1.0]}, {"resume": True}, "resume: needs the store"),
    ({"cfl": [0.4, 0.2]}, {"cfl": 0.1}, r"cfl: both swept and given as a fixed setting \(0.1\); give one or the other"),
    ({"physics.C": [1.0]}, {"workers": -1}, "workers: a number of worker processes"),
    ({"physics.C": [1.0]}, {"workers": 0, "timeout": 1.0}, "timeout: needs worker processes"),
])
def test_bad_input_is_one_clear_error_before_any_work(vary, options, message, tmp_path):
    with pytest.raises(ValueError, match=message):
        pm.sweep(BI, vary, store=tmp_path / "s" if "resume" not in options else None, **options)
    assert not (tmp_path / "s").exists()


def test_worker_processes_agree_contain_a_crash_and_time_out(in_process):
    ds = pm.sweep(BI, VARY, outputs=["segregation_time", "sbar", "mass_error"], workers=2)
    assert without_timing(ds).identical(without_timing(in_process))
    crashed = pm.sweep(BI, {"grid.nz": [8, 10]}, outputs={"x": crash}, workers=2)
    assert crashed.status.values.tolist() == ["crashed", "crashed"]
    assert "exit status 7" in str(crashed.message.values[0])
    # a run of a few dozen steps, and one that cannot finish: tens of millions of steps at nz = 600
    mixed = pm.sweep(BI, {"grid.nz": [8, 600], "time.t_end": [1.0, 1e4]}, zip=True, outputs=["t_final"], workers=2,
                     timeout=3.0, max_steps=10**8)
    assert mixed.status.values.tolist() == ["ok", "timeout"]
    assert mixed.t_final.values[0] == 1.0 and np.isnan(mixed.t_final.values[1])
    # the worker reported its progress (at its first step, then once a second): the timeout says how far
    # the run got; the pace it adds once two reports came is test_a_timeout_message_gives_the_time_and_pace's
    assert re.fullmatch(r"stopped after 3 s \(timeout\) at t = [0-9.e-]+ of t_end = 10000(; .*)?",
                        str(mixed.message.values[1]))


def test_a_timeout_message_gives_the_time_and_pace():
    from polyseg_mol.studies._executors import timeout_message

    assert timeout_message(3.0, []) == "stopped after 3 s (timeout)"
    head = "stopped after 3 s (timeout) at t = 5 of t_end = 100"
    assert timeout_message(3.0, [(0.1, 5.0, 100.0)]) == head
    assert timeout_message(3.0, [(0.1, 0.0, 100.0), (1.1, 2.0, 100.0), (2.1, 5.0, 100.0)]) == (
        head + "; at its pace over the last 2 s, about 38 s more")  # 95 left at 2.5 a second
    assert timeout_message(3.0, [(0.1, 5.0, 100.0), (2.1, 5.0, 100.0)]) == head + "; no progress over the last 2 s"


def test_points_of_one_shape_share_the_compiled_program_in_a_worker():
    """C and D are arguments of the compiled program: only the first point of a worker compiles."""
    vary = {"physics.C": [0.5, 1.0, 2.0], "physics.D": [0.01, 0.02, 0.005]}
    ds = pm.sweep(BI, vary, zip=True, method="tvd-jax", outputs=["sbar"], workers=1)
    assert (ds.status == "ok").all()
    assert ds.compile_time.values[0] > 0 and (ds.compile_time.values[1:] == 0).all()
    numpy = pm.sweep(BI, vary, zip=True, method="tvd", outputs=["sbar"], workers=0)
    np.testing.assert_allclose(ds.sbar.values, numpy.sbar.values, rtol=1e-12)
    assert np.ptp(ds.sbar.values[:, 0]) > 1e-3  # the points differ


def test_ragged_and_non_numeric_list_values_are_coordinates():
    from polyseg_mol.studies._points import coordinates
    from polyseg_mol.studies._sweep import point_table

    sizes = coordinates("sizes.values", [[0.5, 1.0], [0.3, 0.6, 1.0]], "point", own_dimension=False)
    dims, values, attrs = sizes["sizes__values_values"]
    assert dims == ("point", "sizes__values_item") and attrs["key"] == "sizes.values"
    np.testing.assert_array_equal(values, [[0.5, 1.0, np.nan], [0.3, 0.6, 1.0]])
    layers = [[{"top": 0.5, "fractions": [1, 0]}, {"top": 1.0, "fractions": [0, 1]}],
              [{"top": 1.0, "fractions": [1, 0]}]]
    coords = coordinates("mixture.layers", layers, "mixture__layers", own_dimension=True)
    assert coords["mixture__layers"][1].tolist() == [0, 1]
    assert coords["mixture__layers_values"][0] == "mixture__layers"  # JSON text: no numbers to tabulate
    assert coords["mixture__layers_values"][1][1] == '[{"top": 1.0, "fractions": [1, 0]}]'
    scene = BI.replace(nz=6, t_end=0.1)
    ds = pm.sweep(scene, {"sizes.values": [[0.5, 1.0], [0.4, 1.0]], "method": ["tvd", "cvode"]}, zip=True,
                  outputs=["t_final"], workers=0)
    frame = point_table(ds)  # what polyseg sweep prints and writes as CSV: the values as text again
    assert frame["sizes__values"].tolist() == ["[0.5, 1.0]", "[0.4, 1.0]"]
    assert frame["method"].tolist() == ["tvd", "cvode"]


def test_resume_recomputes_only_missing_points(in_process, tmp_path):
    store = tmp_path / "points"
    first = pm.sweep(BI, VARY, outputs=["segregation_time", "sbar", "mass_error"], workers=0, store=store)
    assert len(list(store.glob("point-*.nc"))) == 4
    again = pm.sweep(BI, VARY, outputs=["segregation_time", "sbar", "mass_error"], workers=0, store=store,
                     resume=True)
    assert (again.attrs["computed"], again.attrs["loaded"]) == (0, 4)
    first.attrs, again.attrs = {}, {}
    assert again.identical(first)  # timings too: every point was read back
    (store / "point-00002.nc").unlink()
    partly = pm.sweep(BI, VARY, outputs=["segregation_time", "sbar", "mass_error"], workers=0, store=store,
                      resume=True)
    assert (partly.attrs["computed"], partly.attrs["loaded"]) == (1, 3)
    assert without_timing(partly).identical(without_timing(in_process))
    # another scene does other work: nothing stored is reused
    other = pm.sweep(BI.replace(C=0.5), VARY, outputs=["segregation_time", "sbar", "mass_error"], workers=0,
                     store=store, resume=True)
    assert other.attrs["loaded"] == 0


def test_a_new_sweep_leaves_no_point_of_an_earlier_one_in_its_store(tmp_path):
    store = tmp_path / "points"
    scene = BI.replace(nz=6, t_end=0.2)
    pm.sweep(scene, {"physics.C": [0.5, 1.0, 1.5]}, outputs=["t_final"], workers=0, store=store)
    (store / ".point-00001.nc.0123456789ab.tmp").write_text("")  # what a write killed midway leaves
    (store / "notes.txt").write_text("mine")
    smaller = pm.sweep(scene, {"physics.C": [2.0, 2.5]}, outputs=["t_final"], workers=0, store=store)
    assert smaller.attrs["computed"] == 2
    assert sorted(p.name for p in store.iterdir()) == ["notes.txt", "point-00000.nc", "point-00001.nc"]
    # resumed: the points it can reuse are loaded, those beyond its own are removed
    pm.sweep(scene, {"physics.C": [2.0, 2.5, 3.0]}, outputs=["t_final"], workers=0, store=store)
    resumed = pm.sweep(scene, {"physics.C": [2.0, 2.5]}, outputs=["t_final"], workers=0, store=store, resume=True)
    assert (resumed.attrs["computed"], resumed.attrs["loaded"]) == (0, 2)
    assert sorted(p.name for p in store.iterdir()) == ["notes.txt", "point-00000.nc", "point-00001.nc"]


def test_killed_sweep_resumes_without_recomputing(tmp_path):
    script = tmp_path / "run.py"
    script.write_text(textwrap.dedent(f"""
        import sys, time
        import polyseg_mol as pm

        def slow(result):  # the first run stops at its third point until it is killed: the kill lands there
            if len(sys.argv) == 1 and result.scene.C > 1.0:
                time.sleep(600)
            return result.t[-1]

        ds = pm.sweep(pm.Scene.builtin("fig4b").replace(nz=8), {{"physics.C": [0.5, 1.0, 1.5, 2.0, 2.5, 3.0]}},
                      outputs={{"t": slow}}, workers=0, store={str(tmp_path / 'points')!r},
                      resume=len(sys.argv) > 1)
        print(ds.attrs["computed"], ds.attrs["loaded"], ds.t.values.tolist())
    """))
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while len(list((tmp_path / "points").glob("point-*.nc"))) < 2 and time.time() < deadline:
        time.sleep(0.05)
    proc.kill()
    proc.wait()
    finished = len(list((tmp_path / "points").glob("point-*.nc")))
    assert finished == 2
    out = subprocess.run([sys.executable, str(script), "resume"], capture_output=True, text=True, check=True)
    computed, loaded, t = out.stdout.split(maxsplit=2)
    assert (int(computed), int(loaded)) == (6 - finished, finished)
    assert len(list((tmp_path / "points").glob(".*.tmp"))) == 0


def test_dask_local_cluster_gives_the_same_numbers_and_contains_a_crash(in_process):
    pytest.importorskip("distributed")
    ds = pm.sweep(BI, VARY, outputs=["segregation_time", "sbar", "mass_error"], scheduler="local", workers=2)
    assert ds.attrs["executor"] == "dask"
    assert without_timing(ds).identical(without_timing(in_process))
    crashed = pm.sweep(BI, {"grid.nz": [8]}, outputs={"x": crash}, scheduler="local", workers=1)
    assert crashed.status.values.tolist() == ["crashed"]


def test_without_the_dask_extra_sweeps_run_and_a_scheduler_names_the_extra(monkeypatch, tmp_path, capsys):
    from polyseg_mol.cli import main

    monkeypatch.setitem(sys.modules, "dask", None)  # as if not installed: importing it raises ImportError
    monkeypatch.setitem(sys.modules, "distributed", None)
    scene = BI.replace(nz=6, t_end=0.2)
    ds = pm.sweep(scene, {"physics.C": [0.5, 1.0]}, outputs=["t_final"], workers=0, store=tmp_path / "s")
    assert (ds.status == "ok").all()
    extra = re.escape("install the extra: pip install 'polyseg_mol[dask]'")
    with pytest.raises(ValueError, match=r"scheduler: running on dask needs dask and distributed, .*" + extra):
        pm.sweep(scene, {"physics.C": [0.5]}, scheduler="local", store=tmp_path / "d")
    assert not (tmp_path / "d").exists()  # refused before any work
    assert main(["sweep", "fig4b", "--set", "grid.nz=6", "--vary", "physics.C=[1.0]", "--scheduler", "local",
                 "--out", str(tmp_path / "d.nc")]) == 2
    assert "pip install 'polyseg_mol[dask]'" in capsys.readouterr().err
    assert not (tmp_path / "d.nc").exists()


def test_a_study_at_the_top_level_of_a_script_fails_at_once_naming_the_function_and_the_guard(tmp_path):
    """Spawned workers import the script again: the study called there is one error naming it (work_precision,
    not the sweep inside it), and the workers are quiet."""
    script = tmp_path / "study.py"
    script.write_text(textwrap.dedent("""
        import polyseg_mol as pm

        scene = pm.Scene.builtin("fig4b").replace(nz=6, t_end=0.2)
        try:
            pm.work_precision(scene, ["tvd"], settings={"tvd": [0.4]}, repeats=1, workers=1)
        except RuntimeError as exc:
            print(exc)
    """))
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert out.stdout.splitlines() == [
        f"work_precision() was called at the top level of the script {script}: its worker processes are spawned and "
        "each imports that script again, so call it under 'if __name__ == \"__main__\":' (or pass workers=0)"]
    assert "Traceback" not in out.stderr and "bootstrapping" not in out.stderr


def test_points_count_their_runtime_warnings_and_still_show_them():
    """A point's RuntimeWarnings are counted into its stats (the stability table's column) and shown;
    in a thread, where ``catch_warnings`` would race other points, nothing is counted."""
    import threading
    import warnings

    from polyseg_mol.studies._worker import counting_warnings

    stats = {}
    with pytest.warns((RuntimeWarning, UserWarning)) as shown:
        with counting_warnings(stats):
            warnings.warn("overflow", RuntimeWarning, stacklevel=1)
            warnings.warn("overflow again", RuntimeWarning, stacklevel=1)
            warnings.warn("not numerical", UserWarning, stacklevel=1)
    assert stats["runtime_warnings"] == 2
    assert sum(w.category is RuntimeWarning for w in shown) == 2
    in_thread = {}

    def count():
        with counting_warnings(in_thread):
            pass
    worker = threading.Thread(target=count)
    worker.start()
    worker.join()
    assert np.isnan(in_thread["runtime_warnings"])
