"""Work-precision: interleaved repeats, errors against a reference, the Pareto front and costs at an error."""

import math

import numpy as np
import pytest

import polyseg_mol as pm
from polyseg_mol.io.plotting import save_figure
from polyseg_mol.studies._worker import peak_rss_mb

SCENE = pm.Scene.builtin("paper-fig2").replace(nz=10, ns=4, t_end=1.0, outputs=[0.0, 1.0], limiter="vanalbada")


@pytest.fixture(scope="module")
def study():
    return pm.work_precision(SCENE, ["tvd-ssprk3", "cvode"], settings={"tvd-ssprk3": [0.8, 0.4], "cvode": [1e-4, 1e-7]},
                             repeats=2, workers=0)


def test_table_has_every_point_and_errors_fall_with_the_setting(study):
    t = study.table
    assert t["method"].tolist() == ["tvd-ssprk3", "tvd-ssprk3", "cvode", "cvode"]
    assert (t["status"] == "ok").all()
    for method, rows in t.groupby("method"):
        errors = rows["error"].to_numpy()
        assert errors[1] < errors[0], method  # looser first, tighter second
    assert (t["wall_min"] <= t["wall_median"]).all() and (t["steps"] > 0).all()
    assert np.isnan(t.loc[t["method"] == "tvd-ssprk3", "jac_evals"]).all() or (
        t.loc[t["method"] == "tvd-ssprk3", "jac_evals"] == 0).all()


def test_pareto_front_and_cost_at_an_error(study):
    front = study.pareto
    assert len(front) >= 1
    assert front["error"].is_monotonic_decreasing and front["wall_min"].is_monotonic_increasing
    t = study.table
    cvode = t[t["method"] == "cvode"]
    middle = math.sqrt(cvode["error"].iloc[0] * cvode["error"].iloc[1])
    cost = study.cost_at(middle)
    assert cost.index.tolist() == ["tvd-ssprk3", "cvode"] and cost.loc["cvode", "bound"] == "interpolated"
    assert cvode["wall_min"].min() <= cost.loc["cvode", "wall_min"] <= cvode["wall_min"].max()
    unreached = study.cost_at(1e-30)
    assert math.isnan(unreached.loc["cvode", "wall_min"]) and (unreached["bound"] == "unreached").all()


def test_cost_at_an_error_every_point_beats_is_at_most_the_cheapest(study):
    t = study.table
    loose = 10 * t["error"].max()  # every point of every method is more accurate
    cost = study.cost_at(loose)
    assert (cost["bound"] == "at most").all()
    for method, rows in t.groupby("method"):
        assert cost.loc[method, "wall_min"] == rows["wall_min"].min()
    with pytest.raises(ValueError, match="error: a positive number"):
        study.cost_at(0.0)


def test_exact_reference_and_fresh_worker_memory(tmp_path):
    scene = pm.Scene(sizes=(0.5, 1.0), mixture="fractions", fractions=(0.4, 0.6), C=1.0, D=0.05,
                     shear="uniform", nz=10, t_end=30.0, outputs=[0.0, 30.0], limiter="vanalbada")
    steady = pm.exact.steady_state(scene)
    ballast = np.ones(600 * 2**17)  # 600 MB in this process, which the worker is forked from
    wp = pm.work_precision(scene, ["tvd"], settings={"tvd": [0.4]}, reference=steady, repeats=1, workers=1)
    row = wp.table.iloc[0]
    assert row["status"] == "ok" and 1e-4 < row["error"] < 1e-1  # nz = 10 discretisation error
    # the worker's own memory: numpy and the package imported, none of the parent's 600 MB
    assert 20 < row["peak_rss_mb"] < 300 < peak_rss_mb() and ballast.sum() > 0
    fig = wp.plot()
    assert len(fig.axes) == 1 and len(fig.axes[0].get_lines()) == 1  # one line per method
    assert save_figure(fig, tmp_path / "wp.png").stat().st_size > 0


def test_bad_input():
    with pytest.raises(ValueError, match="method: unknown method"):
        pm.work_precision(SCENE, ["nope"])
    with pytest.raises(ValueError, match="repeats: a positive integer"):
        pm.work_precision(SCENE, ["tvd"], repeats=0)
    with pytest.raises(ValueError, match="norm: one of"):
        pm.work_precision(SCENE, ["tvd"], norm="l4")
