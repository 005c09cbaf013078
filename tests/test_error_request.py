"""``solve(scene, error=...)``: the predicted setting meets the request by the run's own estimate, a named
method gets only its tolerance chosen, a miss tightens once, and a final miss warns."""

from __future__ import annotations

import functools
import warnings

import numpy as np
import pytest

import polyseg_mol as pm
from polyseg_mol._records import MethodChoice
from polyseg_mol.accuracy import _knowledge as knowledge
from polyseg_mol.accuracy import _request as request

#: paper-fig2 to t = 1: 200 unknowns, a few dozen steps per run
SCENE = pm.Scene.builtin("paper-fig2").replace(t_end=1.0)


@functools.cache
def chosen(error, method=None):
    """One request's result, shared by the tests that read it."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", request.ErrorRequestMissed)
        return pm.solve(SCENE, error=error, method=method)


def test_chosen_run_meets_the_request_by_its_estimate():
    r = chosen(1e-5)
    assert isinstance(r.choice, MethodChoice)
    assert r.choice.request == "error" and r.choice.target == 1e-5 and not r.choice.space
    assert r.error_estimate.time.value is not None and r.error_estimate.time.value <= 1e-5
    assert r.choice.method == r.method
    assert r.choice.attempts[-1].status == "ok" and r.choice.attempts[-1].estimate == r.error_estimate.time.value
    # the first attempt runs the cheapest prediction
    first, _ = request.plans(SCENE, 1e-5)
    assert r.choice.attempts[0].method == first[0][0].method


def test_chosen_run_meets_the_request_against_a_tight_reference():
    """The achieved error, against an independent tight solve (cvode at rtol 1e-9, atol 1e-12, whose own
    error on the paper scene is about 3e-8 by comparisons/accuracy_knowledge.py), is within the request:
    the estimate is checked by a solve it did not make."""
    r = chosen(1e-5)
    ref = pm.solve(SCENE, "cvode", rtol=1e-9, atol=1e-12)
    assert np.max(np.abs(r.phi - ref.phi)) <= 1e-5


def test_named_method_gets_only_its_tolerance_chosen():
    r = chosen(1e-5, "cvode")
    assert r.method == "cvode" and {a.method for a in r.choice.attempts} == {"cvode"}
    predicted = knowledge.predict_adaptive("cvode", knowledge.AIM * 1e-5, SCENE.nz * SCENE.n_sizes)
    assert r.choice.attempts[0].options["rtol"] == predicted.value
    assert r.choice.attempts[0].options["atol"] == pytest.approx(knowledge.ATOL_RATIO * predicted.value)


@pytest.mark.parametrize("given", [{"rtol": 1e-6}, {"atol": 1e-9}, {"cfl": 0.4}])
def test_tolerances_with_error_are_refused(given):
    with pytest.raises(ValueError, match="error= chooses"):
        pm.solve(SCENE, error=1e-5, **given)


def test_bad_requests_are_refused():
    with pytest.raises(ValueError, match="error"):
        pm.solve(SCENE, error=-1.0)
    with pytest.raises(ValueError, match="space"):
        pm.solve(SCENE, space=True)


def _optimistic(monkeypatch, method, factor):
    """The measured curves of ``method`` (on every scene) made ``factor`` times too optimistic: its first
    setting misses."""
    table = knowledge.MEASURED["adaptive"][method]
    monkeypatch.setitem(knowledge.MEASURED["adaptive"], method,
                        {**table, "error": [e / factor for e in table["error"]]})
    for curves in knowledge.MEASURED.get("curves", {}).values():
        if method in curves:
            monkeypatch.setitem(curves, method,
                                {**curves[method], "error": [e / factor for e in curves[method]["error"]]})


def test_a_miss_tightens_once_and_records_both_attempts(monkeypatch):
    # cvode's errors taken 100x smaller than measured: the predicted rtol is about 100^(1/0.74) times too
    # loose, so the first run's own estimate must be above the request
    _optimistic(monkeypatch, "cvode", 100.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", request.ErrorRequestMissed)
        r = pm.solve(SCENE, error=1e-5, method="cvode")
    first, last = r.choice.attempts
    assert first.status == "missed" and first.estimate > 1e-5
    assert last.status == "ok" and last.estimate <= 1e-5
    assert last.options["rtol"] < first.options["rtol"]
    assert r.choice.options == last.options and r.error_estimate.time.value == last.estimate
    assert "tightened" in r.choice.reason


def test_a_final_miss_warns_with_the_request_and_the_estimate(monkeypatch):
    # no tightening at all (the aim put above the request): the second run repeats the missed setting
    _optimistic(monkeypatch, "cvode", 100.0)
    monkeypatch.setattr(request, "TIGHTEN_SAFETY", 1e6)
    with pytest.warns(request.ErrorRequestMissed, match=r"error=1e-05.*above the request") as caught:
        r = pm.solve(SCENE, error=1e-5, method="cvode")
    assert f"{r.error_estimate.time.value:.3g}" in str(caught[0].message)
    assert [a.status for a in r.choice.attempts] == ["missed", "ok"]
    assert r.error_estimate.time.value > 1e-5


def test_unreachable_candidates_drop_out_with_their_reason():
    chosen_, dropped = request.plans(SCENE, 1e-14)
    reasons = dict(dropped)
    assert all(p.setting == "cfl" for p, _, _ in chosen_)  # only the explicit schemes can go below rtol's floor
    assert "below" in reasons["cvode"] and "below" in reasons["cvode-gmres"]


def test_choose_nz_is_even_capped_and_explains():
    # second order: a quarter of the error needs twice the cells (and the safety margin a bit more)
    nz = request.choose_nz(20, 4e-4, 2.0, 1e-4)
    assert nz % 2 == 0 and nz >= 40
    assert request.choose_nz(20, 1e-5, 2.0, 1e-4) == 20
    with pytest.raises(ValueError, match="needs about nz"):
        request.choose_nz(20, 1e-2, 1.0, 1e-7)
    with pytest.raises(ValueError, match="could not be estimated"):
        request.choose_nz(20, None, 2.0, 1e-4)


@pytest.mark.slow
def test_space_request_meets_the_total_by_its_estimate():
    # the paper scene at its steady end: the space error at nz = 20 is the larger part
    r = pm.solve(pm.Scene.builtin("paper-fig2"), error=1e-2, space=True, t_eval=[0.0, 25.0])
    assert r.choice.space and r.scene.nz > 20 and r.scene.nz % 2 == 0
    assert r.choice.attempts[0].options["nz"] == 20 and r.choice.attempts[-1].options["nz"] == r.scene.nz
    assert r.error_estimate.time is not None and r.error_estimate.space is not None
    assert r.error_estimate.total <= 1e-2


def test_central_curve_is_the_geometric_mean_over_the_measured_scenes(monkeypatch):
    measured = knowledge.curves("cvode")
    assert len(measured) >= 3  # the ladder's scene and those of MEASURED["curves"]
    rtol, error, _ = knowledge.central("cvode")
    lowest = np.min([e for _, e, _ in measured], axis=0)
    highest = np.max([e for _, e, _ in measured], axis=0)
    assert np.all(lowest <= error) and np.all(error <= highest)
    # one scene's errors 8x larger: the central curve k-th root of 8 larger (k scenes), the scatter grows
    before = knowledge.scatter()
    _, curves = next(iter(knowledge.MEASURED["curves"].items()))
    monkeypatch.setitem(curves, "cvode", {**curves["cvode"], "error": [8 * e for e in curves["cvode"]["error"]]})
    assert knowledge.central("cvode")[1] == pytest.approx(error * 8 ** (1 / len(measured)))
    assert knowledge.scatter() > before and 0 < knowledge.AIM < 1
