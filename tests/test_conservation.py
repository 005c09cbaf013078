"""Conservation, partition of unity, positivity, stillness, direction and steady state of runs.

Masses are recomputed here from ``phi`` (``w_j dz sum_i phi_ij``) rather than
read from ``Result.mass``, and the partition of unity from ``phi @ w``.
"""

from __future__ import annotations

import numpy as np
import pytest

import polyseg_mol as pm
from polyseg_mol import LIMITERS, Scene
from polyseg_mol.model import _mixture

TVD_METHODS = ("tvd", "tvd-ssprk2", "tvd-ssprk3")
FIG2_T = np.linspace(0.0, 25.0, 26)


def class_volumes(result):
    return result.phi.sum(axis=1) * result.weights * (1.0 / result.phi.shape[1])


def partition_error(result):
    return np.abs(result.phi @ result.weights - 1.0).max()


@pytest.fixture(scope="module")
def long_run(solved, fig2_scene, bi_scene):
    """``long_run(which, method)``: paper-fig2 to t = 25 or the D = 0 bimixture fig4a to t = 30."""

    def run(which, method):
        if which == "fig2":
            return solved(fig2_scene, method, FIG2_T)
        return solved(bi_scene, method)

    return run


# -- per-size mass -----------------------------------------------------------


@pytest.mark.parametrize("method", TVD_METHODS)
@pytest.mark.parametrize("which", ["fig2", "bi"])
def test_per_size_mass_conserved(which, method, long_run):
    r = long_run(which, method)
    assert r.t[-1] == r.scene.t_end  # the long run really went to the end
    assert np.abs(r.phi[-1] - r.phi[0]).max() > 0.1  # and something segregated
    m = class_volumes(r)
    rel = np.abs(m - m[0]).max(axis=0) / m[0]
    assert np.all(m[0] > 0)
    assert rel.max() <= 1e-12, f"relative per-size mass change {rel.max():.3g}"
    assert r.mass_error.max() <= 1e-12
    np.testing.assert_allclose(r.mass, m, rtol=1e-14)


@pytest.mark.parametrize("method", TVD_METHODS)
@pytest.mark.parametrize("which", ["fig2", "bi"])
def test_partition_of_unity_consistent_flux(which, method, long_run):
    r = long_run(which, method)
    assert r.scene.flux == "consistent"
    err = partition_error(r)
    assert err <= 1e-12, f"partition of unity drifted by {err:.3g}"
    assert r.partition_error.max() == pytest.approx(err, abs=1e-16)


def test_paper_flux_partition_drift_is_real_and_reported(solved, fig2_scene):
    """Per-size upwinding drifts by 1.479e-2 on the paper case (dz = 0.05), as README.md reports.

    The README's table comes from ``comparisons/fig2_paper.py`` (outputs every 0.1); the
    maximum lies at t = 2.5, which these outputs (every 0.25) include too.
    """
    t = np.linspace(0.0, 25.0, 101)
    paper = solved(fig2_scene.replace(flux="paper"), "tvd", t)
    consistent = solved(fig2_scene, "tvd", t)
    drift = partition_error(paper)
    print(f"paper-flux partition drift on paper-fig2, max over t in [0, 25]: {drift:.6g} "
          f"(at t = {paper.t[np.argmax(paper.partition_error)]:g}); consistent: "
          f"{partition_error(consistent):.3g}")
    assert drift == pytest.approx(1.479e-2, abs=5e-6)
    assert paper.partition_error.max() == pytest.approx(drift, rel=1e-12)
    assert partition_error(consistent) < 1e-12
    # The paper flux still conserves every class: it is in flux form.
    assert paper.mass_error.max() <= 1e-12


# -- stillness -----------------------------------------------------------------


MONO = {
    "size-0.7": dict(sizes=[0.7]),
    "one-bin": dict(s_min=0.6, s_max=0.8, ns=1),
    "size-0.7-rheology": dict(sizes=[0.7], theta=30.0, mu_c=0.4, k=1.0, density=[2.0]),
}


@pytest.mark.parametrize("method", TVD_METHODS)
@pytest.mark.parametrize("D", [0.0, 0.007])
@pytest.mark.parametrize("kind", sorted(MONO))
def test_monodisperse_stays_exactly_still(kind, D, method):
    scene = Scene(**MONO[kind], C=1.0, D=D, t_end=5.0, nz=15)
    r = pm.solve(scene, method=method)
    assert len(r.t) == 51 and r.t[-1] == 5.0
    for k in range(len(r.t)):
        assert np.array_equal(r.phi[k], r.phi[0]), f"phi moved at t = {r.t[k]}"
    assert np.all(r.phi[0] * r.weights == 1.0)
    if D > 0:
        assert r.stats["steps"] > 0  # it did step, and every step left phi untouched
    assert np.all(r.steady_criterion == 0.0)


# -- direction of segregation ---------------------------------------------------


@pytest.mark.parametrize("which", ["fig2", "bi"])
def test_fines_sink_and_large_grains_rise(which, solved, fig2_scene, bi_scene):
    scene = fig2_scene if which == "fig2" else bi_scene
    r = solved(scene.replace(t_end=1.0, outputs=[0.0, 0.5, 1.0]), "tvd")
    sbar = r.sbar
    assert sbar[-1, 0] < sbar[0, 0], "mean size must fall in the bottom cell"
    assert sbar[-1, -1] > sbar[0, -1], "mean size must grow in the top cell"
    nz = r.phi.shape[1]
    half = nz // 2
    vol = r.phi * r.weights / nz  # volume of each class in each cell
    small = r.s < 0.75  # finer half of the sizes
    bottom_fines = vol[:, :half][:, :, small].sum(axis=(1, 2))
    top_coarse = vol[:, half:][:, :, ~small].sum(axis=(1, 2))
    assert np.all(np.diff(bottom_fines) > 0)
    assert np.all(np.diff(top_coarse) > 0)
    # The smallest class on its own, too.
    assert vol[-1, :half, 0].sum() > vol[0, :half, 0].sum()


# -- positivity -----------------------------------------------------------------

POS_T = np.linspace(0.0, 5.0, 101)


def _positivity_cases():
    for scene in ("bi-D0", "bi-D", "bins-D0", "bins-D"):
        for name in sorted(LIMITERS):
            yield pytest.param(scene, name, id=f"{scene}-{name}")


@pytest.fixture(scope="module")
def layered(inverse_bi_scene, inverse_bin_scene):
    return {
        "bi-D0": inverse_bi_scene,
        "bi-D": inverse_bi_scene.replace(D=0.007),
        "bins-D0": inverse_bin_scene,
        "bins-D": inverse_bin_scene.replace(D=0.007),
    }


def test_layered_initial_condition(layered):
    phi = _mixture.initial_phi(layered["bi-D0"])
    z = pm.Grid(layered["bi-D0"].nz).centres
    assert np.array_equal(phi[z < 0.5], np.tile([0.0, 1.0], ((z < 0.5).sum(), 1)))
    assert np.array_equal(phi[z > 0.5], np.tile([1.0, 0.0], ((z > 0.5).sum(), 1)))
    bins = _mixture.initial_phi(layered["bins-D0"])
    s = _mixture.size_classes(layered["bins-D0"]).s
    np.testing.assert_allclose(bins[0], np.where(s >= 0.75, 4.0, 0.0))
    np.testing.assert_allclose(bins[-1], np.where(s <= 0.75, 4.0, 0.0))


@pytest.mark.parametrize(("case", "limiter"), list(_positivity_cases()))
def test_positivity_on_sharp_layers(case, limiter, layered, solved):
    r = solved(layered[case].replace(limiter=limiter), "tvd", POS_T)
    assert np.abs(r.phi[-1] - r.phi[0]).max() > 0.1  # the layers did overturn
    worst = r.phi.min()
    assert worst >= -1e-14, f"min phi = {worst:.3g} at t = {r.t[np.argmin(r.phi.min(axis=(1, 2)))]:g}"
    assert partition_error(r) <= 1e-12


@pytest.mark.parametrize("m", TVD_METHODS)
def test_positivity_ssp_methods_on_inverse_bimixture(m, layered, solved):
    for case in ("bi-D0", "bi-D"):
        assert solved(layered[case], m, POS_T).phi.min() >= -1e-14


# -- steady state ---------------------------------------------------------------


@pytest.fixture(scope="module")
def steady_run(solved, bi_scene):
    scene = bi_scene.replace(D=0.01, t_end=15.0, outputs=list(np.linspace(0.0, 15.0, 16)))
    return solved(scene, "tvd-ssprk3")


def test_steady_state_has_zero_net_face_flux(steady_run):
    r = steady_run
    advective, diffusive = (term.flux(r.phi[-1], np) for term in r.model.terms)
    adv = np.abs(advective).max()
    assert adv > 1e-2  # segregation and diffusion balance; neither vanishes
    assert np.abs(diffusive).max() > 1e-2
    assert np.abs(advective + diffusive).max() < 1e-6 * adv
    # And the profile is no longer moving.
    assert np.abs(r.phi[-1] - r.phi[-2]).max() < 1e-6


def test_steady_criterion_falls(steady_run, long_run):
    crit = steady_run.steady_criterion
    assert np.all(np.diff(crit[1:]) < 0)
    assert crit[-1] < 1e-6 * crit[0]
    c2 = long_run("fig2", "tvd").steady_criterion
    assert c2[-1] < 0.05 * c2.max()
    assert np.all(np.diff(c2[5:]) < 0)
