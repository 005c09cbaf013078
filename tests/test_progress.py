"""Progress reports of a run (one signature: ``progress(p)``, p a Progress), the tqdm bar of
``progress=True``, and the solver decisions sent to the ``polyseg_mol`` logger."""

from __future__ import annotations

import logging
import pickle

import numpy as np
import pytest

import polyseg_mol as pm
from polyseg_mol.integrators import _backend
from polyseg_mol.model import _jax
from polyseg_mol.model._model import model_and_initial_state

SMALL = dict(sizes=[0.5, 1.0], C=1.0, D=0.01, nz=10, t_end=0.5, outputs=[0.0, 0.25, 0.5])


@pytest.fixture(scope="module")
def scene():
    return pm.Scene(**SMALL)


def test_a_default_argument_lambda_keeps_its_argument_and_reads_t_and_dt(scene):
    """The loop-closure idiom ``lambda p, i=i: ...``: i stays i (it was handed dt when callbacks were sniffed)."""
    calls = {}
    for i in range(2):
        calls[i] = []
        pm.solve(scene, "tvd", progress=lambda p, i=i: calls[i].append((p.t, p.dt, p.t_end, p.steps, i)))
    for i in range(2):
        t, dt, t_end, steps, ii = np.array(calls[i]).T
        assert np.all(ii == i)
        assert np.all(dt > 0) and np.allclose(np.diff(t), dt[1:])  # each report's dt is the step just taken
        assert np.all(t_end == 0.5) and t[-1] == 0.5
        assert list(steps) == list(range(1, len(t) + 1))
    assert calls[0] == [c[:4] + (0,) for c in calls[1]]


def test_a_report_is_the_time_as_a_float(scene):
    seen = []
    result = pm.solve(scene, "tvd", progress=seen.append)
    assert len(seen) == result.stats["steps"] and seen[-1] == 0.5 and seen == sorted(seen)
    p = seen[3]
    assert isinstance(p, pm.Progress) and isinstance(p, float) and p.t == float(p) and type(p.t) is float
    assert p + 1 == float(p) + 1
    back = pickle.loads(pickle.dumps(p))
    assert (float(back), back.dt, back.t_end, back.steps) == (float(p), p.dt, p.t_end, p.steps)
    assert repr(p).startswith("Progress(t=")


@pytest.mark.parametrize("bad", [lambda t, dt: None, lambda: None])
def test_a_callable_that_cannot_take_one_argument_is_refused_before_any_work(scene, bad):
    with pytest.raises(ValueError, match=r"^progress: is called with one argument, progress\(p\)"):
        pm.solve(scene, "tvd", progress=bad)


def test_progress_false_is_no_callback(scene):
    assert pm.solve(scene, "tvd", progress=False).stats["steps"] == pm.solve(scene, "tvd").stats["steps"]


def test_progress_true_draws_a_tqdm_auto_bar_on_stderr(scene, capsys, monkeypatch):
    import tqdm.auto

    made = []

    class Shown(tqdm.auto.tqdm):  # shown at once: the real bar waits half a second before it appears
        def __init__(self, *args, **kwargs):
            made.append(kwargs)
            super().__init__(*args, **{**kwargs, "delay": 0, "mininterval": 0})

    monkeypatch.setattr(tqdm.auto, "tqdm", Shown)
    pm.solve(scene, "tvd", progress=True)
    err = capsys.readouterr().err
    assert len(made) == 1 and made[0]["total"] == 0.5 and made[0]["leave"] is False
    assert "%|" in err and "t = " in err and " / 0.5  dt = " in err and "steps to go" in err
    assert err.endswith("\r")  # erased at the end


def test_backend_auto_logs_its_choice_and_why(caplog):
    model, _ = model_and_initial_state(pm.Scene(**SMALL))
    with caplog.at_level(logging.DEBUG, logger="polyseg_mol"):
        assert _backend.resolve(model, "auto") == "numpy"
        assert _backend.resolve(model, "jax") == "jax"
    auto, forced = caplog.records
    assert auto.name == "polyseg_mol.integrators._backend" and auto.levelno == logging.INFO
    assert auto.getMessage() == ("backend='auto' chose numpy: 20 unknowns (nz x ns) < NUMBA_FROM_UNKNOWNS = "
                                 f"{_backend.NUMBA_FROM_UNKNOWNS}")
    assert forced.levelno == logging.DEBUG and forced.getMessage() == "backend 'jax', as requested"


def test_a_solve_logs_the_backend_it_ran_on(caplog):
    with caplog.at_level(logging.INFO, logger="polyseg_mol"):
        result = pm.solve(pm.Scene(**SMALL), "cvode")
    assert result.backend == "numpy"
    assert [r.getMessage() for r in caplog.records if r.name.startswith("polyseg_mol.integrators")] == [
        "backend='auto' chose numpy: 20 unknowns (nz x ns) < STIFF_NUMBA_FROM_UNKNOWNS = "
        f"{_backend.STIFF_NUMBA_FROM_UNKNOWNS}"]


def test_persistent_cache_events_are_logged(caplog, monkeypatch):
    monkeypatch.setattr(_jax, "CACHE_EVENTS", {"cache_hits": 0, "cache_misses": 0})
    with caplog.at_level(logging.DEBUG, logger="polyseg_mol"):
        _jax._count_cache_event("/jax/compilation_cache/cache_hits")
        _jax._count_cache_event("/jax/compilation_cache/cache_misses")
        _jax._count_cache_event("/jax/something_else")
    assert _jax.CACHE_EVENTS == {"cache_hits": 1, "cache_misses": 1}
    assert [(r.name, r.getMessage()) for r in caplog.records] == [
        ("polyseg_mol.model._jax", "persistent cache: program loaded"),
        ("polyseg_mol.model._jax", "persistent cache: program compiled")]


def test_the_package_installs_only_a_null_handler():
    handlers = logging.getLogger("polyseg_mol").handlers
    assert [type(h) for h in handlers] == [logging.NullHandler]
