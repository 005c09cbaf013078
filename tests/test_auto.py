"""``method="auto"``: the candidates ranked from the scene, the fall-back chain and its record."""

import dataclasses
import math

import pytest

import polyseg_mol as pm
from polyseg_mol.accuracy._auto import EXPLICIT, Candidate, candidates, explicit_steps, solve_auto
from polyseg_mol.integrators import METHODS
from polyseg_mol.model._model import model_and_initial_state

# A bimixture without diffusion on a coarse grid, to a short end time: a few dozen explicit steps.
TINY = pm.Scene(name="tiny", nz=8, sizes=(0.5, 1.0), C=1.0, D=0.0, t_end=0.2, outputs=(0.0, 0.1, 0.2))
# The same with diffusion and no segregation: IDA has no DAE form for it.
NO_SEGREGATION = TINY.replace(C=0.0, D=0.05)


def methods(chain):
    return [c.method for c in chain]


def test_explicit_first_where_its_predicted_steps_are_few():
    chain = candidates(TINY)
    assert chain[0].method == EXPLICIT
    assert all(isinstance(c, Candidate) and c.reason for c in chain)
    assert "ida" not in methods(chain)  # no diffusion: fronts stay sharp, where IDA fails in the stability study


def test_explicit_left_out_where_it_would_refuse_and_last_beyond_the_first_threshold():
    model, phi0 = model_and_initial_state(TINY)
    steps = explicit_steps(model, phi0, TINY.t_end, 0.4)
    assert 1 < steps < 1000
    assert EXPLICIT not in methods(candidates(TINY, options={"max_steps": math.floor(steps) - 1}))
    # A cfl so small that the steps pass the first-place threshold but stay within max_steps: the last resort.
    late = candidates(TINY, options={"cfl": 0.4 * steps / 20_000})
    assert methods(late)[-1] == EXPLICIT and methods(late)[0] != EXPLICIT


def test_the_prediction_is_the_one_the_explicit_scheme_refuses_with():
    model, phi0 = model_and_initial_state(TINY)
    steps = explicit_steps(model, phi0, TINY.t_end, 0.4)
    with pytest.raises(pm.SolverError, match=f"about {steps:.3g} steps"):
        pm.solve(TINY, "tvd", max_steps=math.floor(steps) - 1)


def test_gmres_first_on_large_or_smooth_scenes_and_filters():
    smooth = pm.Scene(nz=20, s_min=0.5, s_max=1.0, ns=5, D=0.05, limiter="vanalbada", t_end=50.0)
    assert methods(candidates(smooth))[0] == "cvode-gmres"
    large = pm.Scene(nz=400, s_min=0.5, s_max=1.0, ns=10, D=0.007, t_end=25.0)
    assert methods(candidates(large))[0] == "cvode-gmres"
    assert "ida" not in methods(candidates(NO_SEGREGATION))  # Integrator.unsupported: no DAE form
    manufactured = pm.Scene(s_min=0.5, s_max=1.0, ns=3, C=0.5, D=0.02, manufactured="drift", t_end=0.5, nz=8)
    chain = methods(candidates(manufactured))
    assert chain and all(METHODS[m].takes_forcing for m in chain)
    assert "cvode-sparse" not in chain


def test_falls_back_past_a_refusal_and_records_every_attempt():
    steps = "max_steps"
    chain = [Candidate("tvd", {steps: 2}, "first"), Candidate("ida", {}, "second"),
             Candidate("tvd-ssprk3", {}, "third")]
    result = solve_auto(NO_SEGREGATION, None, None, None, None, None, {"cfl": 0.3}, chain=chain)
    assert result.method == "tvd-ssprk3"
    choice = result.choice
    assert (choice.request, choice.method, choice.reason) == ("auto", "tvd-ssprk3", "third")
    assert [(a.method, a.status) for a in choice.attempts] == [("tvd", "refused"), ("ida", "refused"),
                                                              ("tvd-ssprk3", "ok")]
    assert "max_steps = 2" in choice.attempts[0].message and "DAE form" in choice.attempts[1].message
    assert all(a.wall_time is not None and a.wall_time >= 0 for a in choice.attempts)
    # the user's cfl goes to both explicit schemes over the candidate's options; the refusal keeps max_steps
    assert choice.attempts[0].options == {steps: 2, "cfl": 0.3}
    assert result.options == {"cfl": 0.3} == choice.options


def test_every_failure_raises_one_solver_error_naming_the_chain():
    chain = [Candidate("tvd", {"max_steps": 2}, "a"), Candidate("tvd-ssprk3", {"max_steps": 2}, "b")]
    with pytest.raises(pm.SolverError, match="tvd -> tvd-ssprk3") as info:
        solve_auto(TINY, None, None, None, None, None, {}, chain=chain)
    message = str(info.value)
    assert "1. tvd (refused)" in message and "2. tvd-ssprk3 (refused)" in message
    assert [a.method for a in info.value.attempts] == ["tvd", "tvd-ssprk3"]


def test_solve_auto_routes_tolerances_to_adaptive_methods_only():
    chain = [Candidate("tvd", {"max_steps": 2}, "a"), Candidate("scipy-bdf", {}, "b")]
    result = solve_auto(TINY, None, 1e-5, 1e-9, None, None, {"cfl": 0.2}, chain=chain)
    assert result.method == "scipy-bdf" and result.options == {"rtol": 1e-5, "atol": 1e-9}
    assert result.choice.attempts[0].options == {"max_steps": 2, "cfl": 0.2}


def test_solve_method_auto_end_to_end_and_its_file(tmp_path):
    result = pm.solve(TINY, method="auto", cfl=0.3)
    assert result.method == EXPLICIT == result.choice.method and result.options == {"cfl": 0.3}
    assert len(result.choice.attempts) == 1 and result.choice.attempts[0].status == "ok"
    loaded = pm.load(result.save(tmp_path / "auto.nc"))
    assert loaded.choice == result.choice and loaded.method == EXPLICIT


@pytest.mark.parametrize("options, match", [({"bogus": 1}, "not understood by any method of the auto chain"),
                                            ({"cfl": 3.0}, "option 'cfl'")])
def test_bad_options_refused_before_any_run(options, match):
    with pytest.raises(ValueError, match=match):
        pm.solve(TINY, method="auto", **options)


def test_tolerances_refused_where_no_candidate_takes_them():
    with pytest.raises(ValueError, match="no adaptive method"):
        solve_auto(TINY, None, 1e-6, None, None, None, {}, chain=[Candidate("tvd", {}, "only")])


def test_the_choice_and_estimate_rows_keep_the_repr_short():
    """A long chain and both estimate parts add one short row each; the repr stays under 1,000 characters."""
    result = pm.solve(TINY, method="auto")
    attempts = tuple(pm.Attempt(m, {"max_steps": 2}, "solver_error", "x" * 500, 1.0) for m in METHODS)
    long_chain = dataclasses.replace(result.choice, attempts=attempts + result.choice.attempts)
    estimate = pm.ErrorEstimate("max", time=pm.EstimatePart(1.5e-4, "half the cfl"),
                                space=pm.EstimatePart(None, "nz/2", note="orders disagree"))
    shown = dataclasses.replace(result, choice=long_chain, error_estimate=estimate,
                                options={f"option_{k}": list(range(50)) for k in range(20)},
                                scene=result.scene.replace(name="a-long-name-" * 30))
    text = repr(shown)
    assert len(text) < 1000
    assert f"  choice: auto: {EXPLICIT} (attempts: tvd solver_error" in text
    assert "  error: time 0.00015, space no estimate (max norm)" in text
    assert shown._repr_html_().count("<tr>") == len(shown._summary())
    assert "choice: auto: " + EXPLICIT + " (attempts: " + EXPLICIT + " ok)" in repr(result)


def test_a_value_only_some_methods_take_leaves_the_others_out():
    chain = [Candidate("tvd", {}, "numpy or numba only"), Candidate("scipy-bdf", {}, "takes jax")]
    result = solve_auto(TINY, None, None, None, None, None, {"backend": "numpy"}, chain=chain)
    assert result.method == "tvd" and result.options == {"backend": "numpy"}  # both take numpy
    with pytest.raises(ValueError, match="option 'backend'"):  # neither takes it
        solve_auto(TINY, None, None, None, None, None, {"backend": "cuda"}, chain=chain)


@pytest.mark.slow  # the scipy-bdf run on jax compiles its RHS (seconds)
def test_a_value_only_some_methods_take_is_a_refusal_of_those():
    chain = [Candidate("tvd", {}, "numpy or numba only"), Candidate("scipy-bdf", {}, "takes jax")]
    result = solve_auto(TINY, None, None, None, None, None, {"backend": "jax"}, chain=chain)
    assert [(a.method, a.status) for a in result.choice.attempts] == [("tvd", "refused"), ("scipy-bdf", "ok")]
    assert "'backend'" in result.choice.attempts[0].message and result.choice.attempts[0].wall_time == 0.0


def test_tolerances_put_the_adaptive_candidates_first():
    plain, tolerant = methods(candidates(TINY)), methods(candidates(TINY, rtol=1e-6))
    assert plain[0] == EXPLICIT and tolerant == [*plain[1:], EXPLICIT]
