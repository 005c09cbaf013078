"""Stability maps: the extreme set, classification of every run, the measured cfl limits."""

import numpy as np
import pytest

import polyseg_mol as pm
from polyseg_mol.io.plotting import save_figure
from polyseg_mol.studies import _stability, cfl_limits, extreme_scenes


def test_extreme_set_has_the_required_scenes():
    scenes = extreme_scenes()
    assert len(scenes) >= 14
    assert scenes["bins D=0"].D == 0 and scenes["D=10"].D == 10 and scenes["C=100"].C == 100
    assert scenes["sizes 0.01 and 1"].sizes == (0.01, 1.0) and scenes["nz=3"].nz == 3
    assert (scenes["ns=200, nz=5"].ns, scenes["ns=200, nz=5"].nz) == (200, 5)
    assert scenes["t_end=1000"].t_end == 1000


@pytest.mark.parametrize("record, expected", [
    ({"status": "ok", "message": "", "values": {"mass_error": 0.0, "partition_error": 0.0,
                                                "min_phi_relative": 0.0}}, "ok"),
    ({"status": "ok", "message": "", "values": {"mass_error": 1e-6, "partition_error": 0.0,
                                                "min_phi_relative": 0.0}}, "mass"),
    ({"status": "ok", "message": "", "values": {"mass_error": 0.0, "partition_error": 1e-3,
                                                "min_phi_relative": 0.0}}, "partition"),
    ({"status": "ok", "message": "", "values": {"mass_error": 0.0, "partition_error": 0.0,
                                                "min_phi_relative": -1e-6}}, "negative"),
    ({"status": "solver_error", "message": "failed at t = 1: the state became NaN or infinite", "values": {}},
     "nan"),
    ({"status": "timeout", "message": "stopped", "values": {}}, "timeout"),
])
def test_classification(record, expected):
    assert _stability.classify(record) == expected


def test_every_cell_is_classified_without_a_hang(tmp_path):
    """Each cell finishes (or is refused) in a few steps' time; the timeout only guards against a hang,
    so no class depends on the machine's load (the timeout class itself: test_classification and
    test_sweep's executor test, with a run that cannot finish)."""
    scenes = {k: v for k, v in extreme_scenes().items() if k in ("nz=3", "never steady (paper flux)")}
    scenes["long"] = scenes["nz=3"].replace(nz=400, t_end=1000.0)
    smap = pm.stability(["tvd", "cvode"], scenes, timeout=300.0, workers=2)
    grid = smap.grid()
    assert grid.shape == (3, 2) and grid.notna().all().all()
    assert set(grid.to_numpy().ravel()) <= set(_stability.CLASSES)
    assert grid.loc["nz=3", "tvd"] == "ok"
    assert grid.loc["never steady (paper flux)", "tvd"] == "partition"  # the paper's flux drifts
    assert grid.loc["long", "cvode"] == "ok"
    # tvd predicts its cost from the stable step and says so at once, instead of running into the timeout
    assert grid.loc["long", "tvd"] == "solver_error"
    assert "steps to reach t_end = 1000" in smap.table.set_index(["scene", "method"]).loc[("long", "tvd"), "message"]
    fig = smap.plot()
    assert len(fig.axes) == 1 and len(fig.axes[0].get_yticklabels()) == 3
    assert save_figure(fig, tmp_path / "map.png").stat().st_size > 0


def test_cfl_limits_against_the_tvd_bound():
    limits = cfl_limits(["upwind", "minmod", "superbee"], steps=60, tol=0.02)
    bounds = dict(zip(limits["limiter"], limits["tvd_bound"], strict=True))
    assert bounds["upwind"] == 1.0 and bounds["superbee"] == pytest.approx(0.5, abs=1e-6)
    assert bounds["minmod"] == pytest.approx(2 / 3, abs=1e-6)
    measured = dict(zip(limits["limiter"], limits["measured_cfl"], strict=True))
    for name in measured:
        assert measured[name] >= bounds[name] - 0.02, (name, measured[name])  # the bound is sufficient
        # and the probe finds the instability: a probe that always said "stable" would give high = 2
        assert measured[name] < 1.6 * bounds[name] < 2.0, (name, measured[name])
    assert np.isfinite(list(measured.values())).all()


@pytest.mark.parametrize("limiter", ["upwind", "minmod", "superbee"])
def test_the_stability_probe_is_two_sided(limiter):
    """Below the TVD bound 60 steps stay finite and non-negative; at twice it they do not."""
    scene = extreme_scenes()["sharp layers"].replace(D=0.0, t_end=1e6, limiter=limiter)
    bound = _stability.theoretical_cfl(limiter)
    assert _stability._stable(scene, "tvd", 0.9 * bound, 60)
    assert not _stability._stable(scene, "tvd", 2.0 * bound, 60)
