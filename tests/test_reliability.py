"""Reliability at the extremes: runs that would grind or stall fail at once, saying why."""

import math
import os
import re
import signal
import stat
import subprocess
import sys
import textwrap
import warnings

import numpy as np
import pytest

import polyseg_mol as pm
from polyseg_mol.model._model import Model
from polyseg_mol.studies import extreme_scenes

#: discrete sizes 0.01 and 1: valid, and the explicit step shrinks 5000-fold as the mixture separates
TINY_FINES = pm.Scene(sizes=[0.01, 1.0], mixture="fractions", fractions=(0.5, 0.5), C=1.0, D=0.0, nz=20,
                      t_end=10.0, outputs=[0.0, 10.0])


def separated_steps(scene, cfl=0.4):
    """Steps to t_end at the stable step of a separated mixture, from eq. 3.1: a trace of the coarsest
    grains in the finest moves at C sqrt(1 - z) / s_min (s_max / s_min - 1), fastest at the first face."""
    s, dz = sorted(scene.sizes), 1.0 / scene.nz
    speed = scene.C * math.sqrt(1.0 - dz) / s[0] * (s[-1] / s[0] - 1.0)
    return scene.t_end * (speed / dz + 2.0 * scene.D / dz**2) / cfl


@pytest.mark.parametrize("method", ["tvd", "tvd-ssprk3", "tvd-jax"])
def test_explicit_scheme_refuses_a_run_its_stable_step_predicts_too_long(method):
    with pytest.raises(pm.SolverError, match=r"once the mixture separates: about ([0-9.e+]+) steps to reach "
                                             r"t_end = 10") as info:
        pm.solve(TINY_FINES, method)
    err = info.value
    assert err.stats["steps"] == 0 and err.t_reached == 0.0  # refused before the first step
    predicted = float(re.search(r"about ([0-9.e+]+) steps", err.reason).group(1))
    assert predicted == pytest.approx(separated_steps(TINY_FINES), rel=1e-3)
    limit = 1_000_000 if method.endswith("-jax") else 100_000
    assert f"max_steps = {limit}" in err.reason and "implicit method" in err.suggestion
    assert err.step is None and err.cause.startswith("the explicit step is bounded by the fastest segregation")


def test_the_prediction_counts_the_step_of_the_separated_mixture():
    """fig4a separates almost fully: its steps come within a few per cent of the separated estimate
    (the current step at t = 0 alone predicts 4.5 times fewer); a budget below it is refused at t = 0."""
    scene = pm.Scene.builtin("fig4a")
    predicted = separated_steps(scene)
    steps = pm.solve(scene, "tvd").stats["steps"]
    assert 0.95 * predicted <= steps <= 1.01 * predicted  # 2942 against 2920: the last steps land on outputs
    with pytest.raises(pm.SolverError, match="steps to reach t_end = 30") as info:
        pm.solve(scene, "tvd", max_steps=int(0.9 * steps))
    assert info.value.stats["steps"] == 0


def test_a_stalled_adaptive_method_fails_saying_it_stagnated():
    """ida on five density bins without diffusion stalls near t = 0.1266 (steps that advance nothing)."""
    scene = extreme_scenes()["densities, five bins"]
    with pytest.raises(pm.SolverError, match="stagnated: the last 100 steps advanced t by") as info:
        pm.solve(scene, "ida")
    err = info.value
    assert err.t_reached < scene.t_end
    assert err.stats["steps"] < 10_000  # long before max_steps = 10^6
    # the failure names its last step and its likely cause, the superbee limiter among them
    assert 0 < err.step < 1e-3 * err.t_reached and f"(last step {err.step:.3g})" in str(err)
    assert err.cause.startswith("stiffness") and "without diffusion the fronts stay sharp" in err.cause
    assert f"Likely cause: {err.cause}." in str(err)
    assert err.suggestion.startswith("set numerics.limiter = upwind")


def test_upwind_passes_where_the_limited_reconstructions_stall():
    """The suggestion the failure above makes, checked: ida on the paper flux without diffusion."""
    scene = extreme_scenes()["never steady (paper flux)"]
    with pytest.raises(pm.SolverError, match="fronts stay sharp"):  # vanalbada fails alike (measured)
        pm.solve(scene, "ida")
    assert pm.solve(scene.replace(limiter="upwind"), "ida").t[-1] == scene.t_end


def test_the_likely_cause_names_the_culprits_the_settings_show():
    from polyseg_mol.integrators._causes import likely_cause

    def cause(kind, method, scene, **options):
        return likely_cause(kind, pm.METHODS[method](Model.from_scene(scene), **options))

    diffusive = pm.Scene.builtin("paper-fig2")
    plain = cause("error_test", "cvode", diffusive)
    assert plain.startswith("the local error cannot be brought within tolerance") and ";" not in plain
    fronts = pm.Scene.builtin("fig4b")  # D = 0
    assert fronts.D == 0 and "without diffusion the fronts stay sharp and the superbee" in cause(
        "convergence", "ida", fronts)
    assert ";" not in cause("convergence", "ida", fronts.replace(limiter="upwind"))
    assert ";" not in cause("nonfinite", "tvd", fronts)  # no Newton there


def test_ida_refuses_a_system_superlu_mt_would_exit_on_and_the_process_lives():
    """paper-fig2 at nz = 100, ns = 90: SuperLU_MT's factors overflow their allocation (measured: the
    process exits with status 255); the fill check refuses the run with a SolverError instead."""
    code = textwrap.dedent("""
        import polyseg_mol as pm
        scene = pm.Scene.builtin("paper-fig2").replace(nz=100, ns=90, t_end=0.05, outputs=None)
        try:
            pm.solve(scene, "ida")
        except pm.SolverError as exc:
            print("refused:", exc.reason, "|", exc.suggestion)
    """)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "refused: the sparse LU of the DAE Jacobian" in done.stdout and "cvode-gmres" in done.stdout
    assert "Memory allocation failed" not in done.stdout + done.stderr


def test_cvode_nonnegative_option_keeps_positivity_and_conservation():
    """The uniform-shear bimixture without diffusion: CVODE's state dips below zero at the sorting
    front; ``nonnegative=True`` corrects it conservatively and restarts the solver, so phi stays above
    -atol and the volume of each size is kept as well as without it."""
    scene = extreme_scenes()["uniform shear bimixture D=0"]
    free = pm.solve(scene, "cvode")
    kept = pm.solve(scene, "cvode", nonnegative=True)
    assert free.stats["min_phi"] < -1e-12 * free.phi[0].max()  # measured -6.9e-12 (relative -1.4e-11)
    assert -1e-12 <= kept.stats["min_phi"] < 0  # measured -9.2e-13
    assert free.stats["restarts"] == 0 < kept.stats["restarts"]  # measured 1
    assert kept.stats["steps"] <= 1.1 * free.stats["steps"]
    assert kept.stats["min_phi"] <= float(kept.phi.min())
    assert max(free.mass_error.max(), kept.mass_error.max()) < 1e-13  # measured 2.8e-15 both


SMALL = pm.Scene.builtin("paper-fig2").replace(t_end=0.1, outputs=[0.0, 0.1])


@pytest.mark.parametrize("call, error, message", [
    (lambda: pm.solve(SMALL, "cvode-gmres", krylov_dim="a"), ValueError, "option 'krylov_dim'.*integer >= 1"),
    (lambda: pm.solve(SMALL, "cvode-gmres", krylov_dim=0), ValueError, "option 'krylov_dim'.*integer >= 1"),
    (lambda: pm.solve(SMALL, "scipy-bdf", max_steps=None), ValueError, "option 'max_steps'"),
    (lambda: pm.solve(SMALL, "ida", max_steps=1.5), ValueError, "option 'max_steps'"),
    (lambda: pm.solve(SMALL, "tvd", t_eval="0,1"), pm.SceneError, "t_eval: must be a sequence"),
    (lambda: pm.solve(SMALL, "tvd", steady_tol=True), ValueError, "steady_tol: must be a positive"),
    (lambda: pm.Scene.from_toml("."), pm.SceneError, "cannot be read"),
    (lambda: pm.Scene.from_dict(None), pm.SceneError, "scene: expected a mapping, got NoneType"),
    (lambda: SMALL.override([1, 2]), pm.SceneError, "overrides: expected a mapping, got list"),
    (lambda: pm.Scene(sizes=[0.5, 1.0], nz=10**12), pm.SceneError, r"grid.nz: must be an integer in \[3, 1e\+07\]"),
    (lambda: pm.Scene(sizes=[0.5, 1.0], t_end=1e308), pm.SceneError, r"time.t_end: must be <= 1e\+09"),
    (lambda: pm.Scene(sizes=[0.5, 1.0], mixture="fractions", fractions=(True, False)), pm.SceneError,
     "mixture.fractions: must be a number, got True"),
])
def test_api_inputs_get_one_clear_error_naming_them(call, error, message):
    with pytest.raises(error, match=message):
        call()


def test_to_netcdf_names_the_missing_directory_of_the_users_path(tmp_path):
    with pytest.raises(FileNotFoundError, match="nodir' does not exist"):
        pm.solve(SMALL, "tvd").to_netcdf(tmp_path / "nodir" / "x.nc")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("method", ["tvd", "cvode", "ida", "scipy-bdf"])
def test_a_criterion_met_at_t0_is_a_steady_time_of_0_with_one_output(method):
    """fig4b with C = 0.05 and sizes (0.9, 1): the criterion is below 0.01 already at t = 0."""
    scene = pm.Scene.builtin("fig4b").replace(C=0.05, sizes=(0.9, 1.0))
    result = pm.solve(scene, method, steady_tol=0.01)
    assert result.t_steady == 0.0 and result.t.tolist() == [0.0]
    assert pm.segregation_time(scene, method=method) == 0.0 == pm.segregation_time(result)


def _times(path):
    import netCDF4

    with netCDF4.Dataset(path) as nc:
        return nc["t"][:].tolist()


def test_replacing_a_file_keeps_its_mode_and_writes_through_a_symlink(tmp_path):
    result = pm.solve(SMALL, "tvd")
    private = tmp_path / "private.nc"
    private.write_bytes(b"old")
    os.chmod(private, 0o600)
    result.to_netcdf(private)
    assert stat.S_IMODE(private.stat().st_mode) == 0o600 and _times(private) == result.t.tolist()
    elsewhere = tmp_path / "data"
    elsewhere.mkdir()
    target = elsewhere / "run.nc"
    target.write_bytes(b"old")
    link = tmp_path / "link.nc"
    link.symlink_to(target)
    result.to_netcdf(link)
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert _times(target) == result.t.tolist()
    assert sorted(p.name for p in elsewhere.iterdir()) == ["run.nc"]  # no temporary file left


#: hooks that make a ``python -m polyseg_mol`` child print a line on stdout at one moment of its work, so
#: that a test signals it then (an event) rather than after a sleep that machine load can make too short
ANNOUNCE = {
    # the explicit stepper's first advance: the run is solving
    "stepping": """
        from polyseg_mol.integrators import _tvd
        advance = _tvd.ExplicitTVD.advance
        def announced(self, *args):
            if not getattr(self, "_announced", False):
                self._announced = True
                print("stepping", flush=True)
            return advance(self, *args)
        _tvd.ExplicitTVD.advance = announced
    """,
    # the diffrax program's XLA compile is about to start (one long XLA call, no signal handler inside)
    "compiling": """
        from polyseg_mol.integrators.diffrax import _program
        lowered = _program.lowered
        class Announced:
            def __init__(self, low):
                self.low = low
            def compile(self):
                print("compiling", flush=True)
                return self.low.compile()
        _program.lowered = lambda *args, **kwargs: Announced(lowered(*args, **kwargs))
    """,
    # the data is in the output's temporary file, which is about to replace the old file: the child
    # waits there for the signal (a sleep the signal interrupts), so that it surely lands in the write
    "publishing": """
        import time
        from polyseg_mol.io import _files
        publish = _files.publish
        def announced(*args, **kwargs):
            print("publishing", flush=True)
            time.sleep(SAFETY)
            return publish(*args, **kwargs)
        _files.publish = announced
    """,
}


#: a child's first lines: Ctrl-C as at a terminal.  A command started in the background of a
#: non-interactive shell (a CI script's ``cmd &``) runs with SIGINT ignored, which its children inherit
#: and Python then keeps, so the tests' children would never see the SIGINT they are sent
AT_A_TERMINAL = "import signal\nsignal.signal(signal.SIGINT, signal.default_int_handler)\n"

#: seconds a child may take after the signal, or to start and finish: a net against a hang, generous
#: because a loaded machine slows a fresh process (importing JAX) several times; pass or fail is
#: decided by the exit status and the messages
SAFETY = 120


def cli_announcing(moment, args):
    """``python -m polyseg_mol args`` in a child that prints ``moment`` on stdout when it gets there
    (:data:`ANNOUNCE`); returns the process once it has."""
    child = f"SAFETY = {SAFETY}\n" + AT_A_TERMINAL + textwrap.dedent(ANNOUNCE[moment]) + textwrap.dedent("""
        import sys
        from polyseg_mol.__main__ import console
        sys.argv = ["polyseg", *sys.argv[1:]]
        raise SystemExit(console())
    """)
    proc = subprocess.Popen([sys.executable, "-c", child, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    line = proc.stdout.readline()  # blocks until the moment, or '' if the child ended first
    assert line == f"{moment}\n", (line, proc.wait(), proc.stderr.read()[-2000:])
    return proc


@pytest.mark.parametrize("signum, code, word",
                         [(signal.SIGTERM, 143, "terminated"), (signal.SIGINT, 130, "interrupted")])
def test_a_signal_during_a_run_ends_the_cli_with_a_message_and_the_old_file_untouched(tmp_path, signum, code, word):
    out = tmp_path / "r.nc"
    out.write_bytes(b"old")
    proc = cli_announcing("stepping", ["run", "paper-fig2", "--set", "grid.nz=200", "--set", "sizes.ns=40",
                                       "--out", str(out)])  # tvd: about a minute on 2 cores
    proc.send_signal(signum)  # at its first steps
    _, err = proc.communicate(timeout=SAFETY)
    assert proc.returncode == code and f"polyseg: error: {word}" in err and "Traceback" not in err, err[-500:]
    assert out.read_bytes() == b"old" and sorted(p.name for p in tmp_path.iterdir()) == ["r.nc"]


def test_ctrl_c_inside_a_compiled_diffrax_program_ends_the_cli_at_once(tmp_path):
    """Compiling and running the diffrax program are each one long XLA call, in which the main thread
    runs no signal handler: the CLI solves in a thread and waits in the main one.  The process then
    ends without interpreter finalisation, which would abort (SIGABRT, ``terminate called ...``) when
    the XLA call returns into the finalising interpreter, as it often did on loaded CPUs."""
    out = tmp_path / "r.nc"
    proc = cli_announcing("compiling", ["run", "paper-fig2", "--method", "diffrax-tsit5", "--no-cache",
                                        "--set", "grid.nz=300", "--out", str(out)])  # well over a minute
    proc.send_signal(signal.SIGINT)  # as the XLA compile starts
    _, err = proc.communicate(timeout=SAFETY)  # measured: 0.4 to 0.6 s after the signal (before: still running at 40 s)
    assert proc.returncode == 130 and "polyseg: error: interrupted" in err and "Traceback" not in err, err[-500:]
    assert list(tmp_path.iterdir()) == []


def test_an_interrupt_that_leaves_the_work_running_ends_the_process_without_finalisation():
    """After Ctrl-C the solve thread may still be inside an XLA call, which a finalising interpreter
    cannot end safely: the entry point's exit status flushes the output and ends the process at once
    (no atexit handler runs), with the command's code.  The interrupted wait must still see the work
    running, which ``Thread.join`` interrupted by Ctrl-C misreports in Python 3.11."""
    child = AT_A_TERMINAL + textwrap.dedent("""
        import atexit, os, signal, time
        from polyseg_mol.cli._signals import exit_status, interruptible, work_left_running
        print("done", interruptible(lambda: 7), work_left_running(), exit_status(0))
        atexit.register(print, "finalised")
        try:  # Ctrl-C from the work itself: the main thread is then surely waiting for it
            interruptible(lambda: (os.kill(os.getpid(), signal.SIGINT), time.sleep(60)))
        except KeyboardInterrupt:
            print("interrupted", work_left_running())
            raise SystemExit(exit_status(130))
        """)
    proc = subprocess.run([sys.executable, "-c", child], capture_output=True, text=True, timeout=SAFETY)
    assert (proc.returncode, proc.stdout, proc.stderr) == (130, "done 7 False 0\ninterrupted True\n", "")


@pytest.mark.parametrize("signum, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_during_the_write_leaves_the_old_file_and_no_temporary_file(tmp_path, signum, code):
    """phi of 2000 x 200 cells at 51 outputs (163 MB): the signal lands when the temporary file holds
    all of it and has not yet replaced the old file (the child waits there for it)."""
    out = tmp_path / "r.nc"
    out.write_bytes(b"old")
    proc = cli_announcing("publishing", ["run", "paper-fig2", "--set", "grid.nz=2000", "--set", "sizes.ns=200",
                                      "--set", "time.t_end=1e-6", "--out", str(out)])
    proc.send_signal(signum)  # with the whole file written into its temporary, before it replaces r.nc
    _, err = proc.communicate(timeout=SAFETY)
    assert proc.returncode == code and "Traceback" not in err, err[-500:]
    assert out.read_bytes() == b"old" and sorted(p.name for p in tmp_path.iterdir()) == ["r.nc"]


#: the documented bounds of docs/integrators.md#invariants, per method family
ROUND_OFF = 1e-13
FAMILIES = {
    "tvd": "explicit", "tvd-ssprk3": "explicit",
    "cvode-sparse": "exact", "cvode-gmres": "exact",  # diffrax-kvaerno5 too (measured; its compile is long)
    "cvode": "approximate", "scipy-bdf": "approximate", "ida": "dae",
}


@pytest.mark.parametrize("method", list(FAMILIES))
def test_each_method_family_keeps_its_documented_invariant_bound(method):
    """Sorting fronts without diffusion (the stability set's uniform-shear bimixture)."""
    scene = extreme_scenes()["uniform shear bimixture D=0"]
    worst = pm.solve(scene, method).invariants
    family = FAMILIES[method]
    if family == "explicit":
        assert worst["mass_error"] <= ROUND_OFF and worst["partition_error"] <= ROUND_OFF
        assert worst["min_phi"] >= 0.0
        return
    defaults = pm.METHODS[method].defaults()
    assert worst["min_phi_relative"] >= -250 * defaults["atol"]
    assert worst["mass_error"] <= (defaults["rtol"] if family == "approximate" else ROUND_OFF)
    assert worst["partition_error"] <= (ROUND_OFF * 10 if family == "exact" else defaults["rtol"])


def test_the_implicit_negativity_bound_scales_with_atol():
    scene = extreme_scenes()["uniform shear bimixture D=0"]
    loose, tight = (pm.solve(scene, "cvode", atol=atol).invariants["min_phi_relative"] for atol in (1e-9, 1e-12))
    assert -250e-9 <= loose < -1e-10  # measured -1.6e-8
    assert -250e-12 <= tight and tight > 100 * loose  # measured -8.6e-12


def _failing_splu(monkeypatch, after, overflows, fail=True):
    """scipy's BDF factorises with SuperLU; from the factorisation ``after`` on, this one overflows
    ``overflows`` times (numpy's RuntimeWarnings, as a Jacobian that blew up gives) and, with ``fail``,
    raises SuperLU's own RuntimeError, as scipy-bdf did on the layered-sharp scene of issue 19."""
    import scipy.integrate._ivp.bdf as bdf

    real, calls = bdf.splu, []

    def splu(a):
        calls.append(1)
        if len(calls) >= after:
            for _ in range(overflows):
                np.multiply(np.array(1e308), 10.0)
            if fail:
                raise RuntimeError("Factor is exactly singular")
        return real(a)

    monkeypatch.setattr(bdf, "splu", splu)


def test_an_exception_inside_a_scipy_step_is_a_solver_error_without_a_flood_of_warnings(monkeypatch):
    """A bare RuntimeError after hundreds of RuntimeWarnings became one SolverError naming the back
    end's error, its likely cause and the count of floating-point errors; no warning reaches the caller."""
    _failing_splu(monkeypatch, after=3, overflows=200)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with pytest.raises(pm.SolverError, match=r"scipy's BDF raised RuntimeError: Factor is exactly singular "
                                                 r"\(after 200 floating-point errors \(overflow 200\) inside the run\)"
                           ) as info:
            pm.solve(SMALL, "scipy-bdf")
    assert not caught, [str(w.message) for w in caught]
    err = info.value
    assert 0 < err.t_reached < SMALL.t_end and err.stats["jac_evals"] >= 1
    assert err.cause.startswith("the Newton matrix could not be factorised")
    assert isinstance(err.__cause__, RuntimeError)  # the back end's exception is kept for a traceback


def test_floating_point_errors_of_a_finished_run_are_one_warning(monkeypatch):
    _failing_splu(monkeypatch, after=2, overflows=50, fail=False)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = pm.solve(SMALL, "scipy-bdf")
    assert r.t[-1] == SMALL.t_end
    assert [w.category for w in caught] == [RuntimeWarning], [str(w.message) for w in caught]
    message = str(caught[0].message)
    assert message.startswith("method 'scipy-bdf': ") and "floating-point errors (overflow " in message
    assert caught[0].filename == __file__  # it points at the caller's solve


#: issue 19's scene: three sizes in four sharp layers, no diffusion
LAYERED_SHARP = pm.Scene(name="layered-sharp", nz=40, sizes=(0.3, 0.6, 1.0), mixture="layered",
                         layers=[{"top": 0.25, "fractions": [0, 0, 1]}, {"top": 0.5, "fractions": [0, 1, 0]},
                                 {"top": 0.75, "fractions": [1, 0, 0]}, {"top": 1.0, "fractions": [0, 0, 1]}],
                         C=1.0, D=0.0, t_end=10.0)


@pytest.mark.slow
@pytest.mark.parametrize("method, fails", [("scipy-bdf", "singular"), ("scipy-radau", "singular"),
                                           ("cvode", None), ("ida", "stagnated")])
def test_the_layered_sharp_scene_fails_as_a_solver_error_with_at_most_one_warning(method, fails):
    """scipy's finite-difference Jacobian overflows near t = 0.1 (SuperLU then finds the Newton matrix
    singular), ida stagnates there, cvode finishes (measured)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            r = pm.solve(LAYERED_SHARP, method)
        except pm.SolverError as exc:
            assert fails is not None and fails in str(exc), str(exc)
        else:
            assert fails is None and r.t[-1] == LAYERED_SHARP.t_end
    assert len([w for w in caught if issubclass(w.category, RuntimeWarning)]) <= 1, [str(w.message) for w in caught]
