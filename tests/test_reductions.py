"""The paper's §4.3-4.4 reductions: B_ij against its closed forms, velocities against eq. 3.2's."""

import numpy as np
import pytest

import polyseg_mol as pm
from polyseg_mol import reductions

LAYERS = [{"top": 0.3, "fractions": [0.1, 0.2, 0.3, 0.4]}, {"top": 0.7, "fractions": [0.4, 0.3, 0.2, 0.1]},
          {"top": 1.0, "fractions": [0.25, 0.25, 0.25, 0.25]}]


def run(sizes, **changes):
    fields = dict(sizes=sizes, mixture="layered", layers=LAYERS, C=1.0, D=0.01, nz=10, t_end=0.5,
                  outputs=[0.0, 0.5])
    return pm.solve(pm.Scene(**{**fields, **changes}), "tvd")


def test_geometric_bins_match_the_paper_closed_form():
    result = run((0.125, 0.25, 0.5, 1.0))
    B = reductions.multicomponent_coefficients(result)
    expected = reductions.geometric_coefficients(result.phi[0])
    assert B.shape == (2, 10, 4, 4)
    assert np.max(np.abs(B[0] - expected)) < 1e-12
    assert np.max(np.abs(B[1] - reductions.geometric_coefficients(result.phi[1]))) < 1e-12
    # antisymmetric in sign, zero on the diagonal; not constant in height (the paper's point)
    assert np.all(np.diagonal(B, axis1=-2, axis2=-1) == 0)
    assert np.all(np.sign(B) == -np.sign(np.swapaxes(B, -1, -2)))
    assert np.ptp(B[0, :, 0, 3]) > 0.1


def test_linear_bins_match_the_paper_closed_form():
    result = run((0.4, 0.6, 0.8, 1.0))  # s_j = 0.4 + 0.2 j: s_0 / ds = 2
    B = reductions.multicomponent_coefficients(result)
    assert np.max(np.abs(B[0] - reductions.linear_coefficients(result.phi[0], 2.0))) < 1e-12


@pytest.mark.parametrize("shear", ["bagnold", "uniform"])
def test_coefficients_give_the_segregation_velocity(shear):
    result = run((0.125, 0.25, 0.5, 1.0), shear=shear)
    B = reductions.multicomponent_coefficients(result)
    Phi = result.phi
    g = result.shear_rate  # K = 1 without a rheology
    w = result.scene.C * g[..., None] * np.einsum("tzij,tzj->tzi", B, Phi)
    direct = result.scene.C * g[..., None] * (result.s / result.sbar[..., None] - 1.0)  # eq. 3.2
    np.testing.assert_allclose(w, direct, atol=1e-14)


def test_bidisperse_reduction_against_gray_thornton():
    result = pm.solve(pm.Scene(sizes=(0.5, 1.0), mixture="fractions", fractions=(0.3, 0.7), C=1.0, D=0.0,
                               nz=10, t_end=2.0, outputs=[0.0, 1.0, 2.0]), "tvd")
    v = reductions.bidisperse_velocities(result)
    Phi_a, Phi_b = result.phi[..., 0], result.phi[..., 1]
    g = np.sqrt(1.0 - result.z) / result.sbar
    np.testing.assert_allclose(v.w_b, g * (1.0 / result.sbar - 1.0), atol=1e-14)   # C (gammadot/K)(s_b/sbar - 1)
    np.testing.assert_allclose(v.w_a, g * (0.5 / result.sbar - 1.0), atol=1e-14)
    # volume fluxes of the two sizes cancel
    np.testing.assert_allclose(Phi_a * v.w_a + Phi_b * v.w_b, 0.0, atol=1e-14)
    # default q: Gray & Thornton's flux agrees with this model's on average at t = 0
    assert v.w_b_gray_thornton[0].mean() == pytest.approx(v.w_b[0].mean(), rel=1e-12)
    assert reductions.bidisperse_velocities(result, q=0.3).w_b_gray_thornton[0, 0] == pytest.approx(0.3 * 0.3)


def test_reductions_refuse_other_mixtures():
    bins = pm.solve(pm.Scene(s_min=0.5, s_max=1.0, ns=2, t_end=0.1), "tvd")
    with pytest.raises(ValueError, match="discrete sizes"):
        reductions.multicomponent_coefficients(bins)
    dense = run((0.125, 0.25, 0.5, 1.0), density=(1.0, 2.0, 1.0, 1.0))
    with pytest.raises(ValueError, match="equal densities"):
        reductions.multicomponent_coefficients(dense)
    with pytest.raises(ValueError, match="two sizes"):
        reductions.bidisperse_velocities(run((0.125, 0.25, 0.5, 1.0)))
