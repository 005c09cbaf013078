"""Issue 19, items 11 and 12 and point 2: a steady_tol never reached is said so, failure suggestions
point at what works, and every failure of a solve is a SolverError whatever the back end raised."""

import warnings

import numpy as np

import polyseg_mol as pm

#: fig4b on 10 cells for one time unit (outputs before the end): its steady criterion is still about 0.26 at t = 1
SHORT = pm.Scene.builtin("fig4b").replace(t_end=1.0, nz=10, outputs=[0.0, 0.5])


def test_a_steady_tol_not_reached_by_t_end_is_one_warning_naming_the_floor_reached():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = pm.solve(SHORT, "tvd", steady_tol=1e-30)
    assert result.t_steady is None and result.closest_steady[1] == SHORT.t_end  # ran on past the outputs
    (warning,) = [w for w in caught if issubclass(w.category, pm.SteadyStateNotReached)]
    criterion, when = result.closest_steady
    text = str(warning.message)
    assert text.startswith("solve: the steady criterion never fell to 1e-30 by t = 1; its smallest value at the "
                           f"steps' ends was {criterion:.4g}, at t = {when:.6g}")
    assert "error floor" in text and warning.filename == __file__
    assert len(caught) == 1


def test_a_steady_tol_reached_or_not_asked_for_warns_nothing():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert pm.solve(SHORT, "tvd", steady_tol=10.0).t_steady == 0.0
        assert pm.solve(SHORT, "tvd").t_steady is None


def test_segregation_time_warns_once_not_twice():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert np.isnan(pm.segregation_time(SHORT, tol=1e-30))
    assert [str(w.message).split(":")[0] for w in caught] == ["segregation_time"]
