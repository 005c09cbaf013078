"""``polyseg run`` with ``--method auto``, ``--error E [--space]`` and ``--estimate-error``: what it prints,
what the file keeps, and bad input (exit 2, one line, nothing written)."""

import dataclasses

import pytest

import polyseg_mol as pm
from polyseg_mol import accuracy
from polyseg_mol._records import Attempt, ErrorEstimate, EstimatePart, MethodChoice
from polyseg_mol.cli import main

# fig4b on a coarse grid to a short end time: a few dozen explicit steps.
TINY = ["fig4b", "--set", "grid.nz=8", "--set", "time.t_end=0.2", "--set", "time.outputs=[0.0, 0.1, 0.2]"]


def _usage_error(capsys, argv, field, out):
    rc = main(argv)
    stdout, stderr = capsys.readouterr()
    assert rc == 2, (argv, stdout, stderr)
    assert "Traceback" not in stdout + stderr
    lines = stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("polyseg: error: ") and field in lines[0], stderr
    assert not out.exists()


@pytest.mark.parametrize(("args", "field"), [
    (["--space"], "--space"),
    (["--error", "1e-5", "--rtol", "1e-6"], "--rtol"),
    (["--error", "1e-5", "--cfl", "0.2"], "--cfl"),
    (["--error", "-1e-5"], "--error"),
    (["--error", "0"], "--error"),
    (["--error", "nan"], "--error"),
    (["--error", "inf"], "--error"),
    (["--error", "abc"], "--error"),
    (["--method", "automatic"], "method"),
    (["--method", "auto", "--cfl", "3"], "cfl"),
])
def test_bad_accuracy_options_exit_2_and_write_nothing(capsys, tmp_path, args, field):
    out = tmp_path / "out.nc"
    _usage_error(capsys, ["run", *TINY, *args, "--out", str(out)], field, out)
    assert list(tmp_path.iterdir()) == []


def test_method_auto_prints_the_choice_and_the_file_keeps_it(capsys, tmp_path):
    out = tmp_path / "auto.nc"
    assert main(["run", *TINY, "--method", "auto", "--cfl", "0.3", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    loaded = pm.load(out)
    choice = loaded.choice
    assert choice is not None and choice.request == "auto" and choice.method == loaded.method
    assert str(choice) in printed and "attempt 1: " in printed
    assert f"method           {loaded.method}" in printed and loaded.options == {"cfl": 0.3}


def _fake_estimate(result, parts=("time", "space"), **_):
    """A stand-in for accuracy.estimate_error: the CLI's printing and the file, apart from the estimator."""
    part = EstimatePart(value=1.5e-4, how="a second run at half the cfl, Richardson", order=1.0, wall_time=0.01,
                        cost=0.5)
    estimate = ErrorEstimate(norm="max", time=part if "time" in parts else None,
                             space=EstimatePart(value=None, how="nz/2", note="orders disagree")
                             if "space" in parts else None)
    stats = {**result.stats, "estimate_wall_time": 0.01, "estimate_time_cost": 0.5}
    return dataclasses.replace(result, error_estimate=estimate, stats=stats)


def test_estimate_error_is_printed_and_saved(capsys, tmp_path, monkeypatch):
    monkeypatch.setitem(vars(accuracy), "estimate_error", _fake_estimate)  # no import of the real one
    out = tmp_path / "est.nc"
    assert main(["run", *TINY, "--estimate-error", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    loaded = pm.load(out)
    assert loaded.error_estimate == _fake_estimate(loaded).error_estimate
    assert str(loaded.error_estimate) in printed and "no estimate" in printed  # the space part gives no number
    assert "estimate cost    0.01 s of extra runs (time part 0.5x the run)" in printed


def test_error_request_passes_its_settings_and_prints_the_attempts(capsys, tmp_path, monkeypatch):
    seen = {}

    def fake_request(scene, error, *, space, method, t_eval, steady_tol, progress, rtol, atol, options):
        seen.update(error=error, space=space, method=method, rtol=rtol, options=options)
        result = pm.solve(scene, "tvd", t_eval=t_eval)
        attempts = (Attempt("tvd", {"cfl": 0.4}, "missed", "estimate above the request", 0.01, 2e-3),
                    Attempt("tvd", {"cfl": 0.1}, "ok", "", 0.02, 8e-4))
        choice = MethodChoice("error", "tvd", {"cfl": 0.1}, "tightened once", target=error, space=space,
                              attempts=attempts)
        return dataclasses.replace(result, choice=choice)

    monkeypatch.setitem(vars(accuracy), "solve_to_error", fake_request)
    out = tmp_path / "req.nc"
    assert main(["run", *TINY, "--error", "1e-3", "--space", "--backend", "numpy", "--out", str(out)]) == 0
    assert seen == {"error": 1e-3, "space": True, "method": None, "rtol": None, "options": {"backend": "numpy"}}
    printed = capsys.readouterr().out
    loaded = pm.load(out)
    assert loaded.choice.target == 1e-3 and loaded.choice.space
    assert "attempt 1: tvd cfl=0.4 missed" in printed and "attempt 2: tvd cfl=0.1 ok" in printed


# -- with the package's own estimator and request (tiny runs) ------------------------------------------------------
def test_estimate_error_run_prints_what_the_file_keeps(capsys, tmp_path):
    out = tmp_path / "real-est.nc"
    assert main(["run", *TINY, "--estimate-error", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    loaded = pm.load(out)
    estimate = loaded.error_estimate
    assert estimate is not None and estimate.time is not None and estimate.space is not None
    assert str(estimate) in printed
    assert f"estimate cost    {loaded.stats['estimate_wall_time']:.3g} s of extra runs" in printed


def test_error_request_run_prints_the_choice_the_file_keeps(capsys, tmp_path):
    out = tmp_path / "real-req.nc"
    assert main(["run", *TINY, "--error", "1e-3", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    loaded = pm.load(out)
    choice = loaded.choice
    assert (choice.request, choice.target, choice.method) == ("error", 1e-3, loaded.method)
    assert choice.attempts and str(choice) in printed and str(loaded.error_estimate) in printed
