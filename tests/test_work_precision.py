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


def test_table_has_every_point_and_errors_fall_at_the_expected_rate(study):
    """The reference is a tight cvode run on the same grid, so the errors are those of time stepping:
    tvd-ssprk3's falls at third order in cfl (measured 3.2), cvode's with rtol (a factor 370 over three
    decades) and stays within two decades above it (measured 7 rtol and 20 rtol); each tighter point costs
    more steps and right-hand sides."""
    t = study.table
    assert t["method"].tolist() == ["tvd-ssprk3", "tvd-ssprk3", "cvode", "cvode"]
    assert (t["status"] == "ok").all()
    tvd, cvode = (t[t["method"] == m].reset_index(drop=True) for m in ("tvd-ssprk3", "cvode"))
    assert tvd["value"].tolist() == [0.8, 0.4] and cvode["value"].tolist() == [1e-4, 1e-7]
    order = math.log2(tvd["error"][0] / tvd["error"][1])
    assert 2.5 < order < 3.6, order
    assert cvode["error"][1] < cvode["error"][0] / 100  # at least rtol^(2/3)
    assert (cvode["value"] < cvode["error"]).all() and (cvode["error"] < 100 * cvode["value"]).all()
    for rows in (tvd, cvode):
        assert rows["steps"][1] > rows["steps"][0] > 0 and rows["rhs_evals"][1] > rows["rhs_evals"][0]
    assert np.isfinite(t["wall_min"]).all() and (t["wall_min"] > 0).all()
    assert (tvd["jac_evals"].isna() | (tvd["jac_evals"] == 0)).all()


def test_pareto_front_and_cost_at_an_error(study):
    t = study.table
    # the front is exactly the points no other point beats in both error and wall time
    beaten = [any((o["error"] <= r["error"] and o["wall_min"] <= r["wall_min"]) and j != i
                  for j, o in t.iterrows()) for i, r in t.iterrows()]
    front = study.pareto
    assert sorted(front.index) == [i for i, b in zip(t.index, beaten, strict=True) if not b] and len(front) >= 1
    assert front["error"].is_monotonic_decreasing and front["wall_min"].is_monotonic_increasing
    cvode = t[t["method"] == "cvode"]
    middle = math.sqrt(cvode["error"].iloc[0] * cvode["error"].iloc[1])
    cost = study.cost_at(middle)
    assert cost.index.tolist() == ["tvd-ssprk3", "cvode"] and cost.loc["cvode", "bound"] == "interpolated"
    # log-log interpolation at the errors' geometric mean: the wall times' geometric mean
    w = cvode["wall_min"].to_numpy()
    assert cost.loc["cvode", "wall_min"] == pytest.approx(math.sqrt(w[0] * w[1]), rel=1e-12)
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
    # the error is that of the run against the exact steady state, at the last output, in the max norm
    direct = pm.exact.error(steady, pm.solve(scene, "tvd", cfl=0.4), times=[30.0]).max
    assert row["status"] == "ok" and row["error"] == pytest.approx(direct, rel=1e-12)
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
