"""Exact steady states against independent closed forms and against the discrete model.

For a bimixture the zero-flux condition ``D dPhi/dz = Phi v_a`` separates:
with ``Phi = Phi_a``, ``sbar = s_b + (s_a - s_b) Phi`` and
``rhobar = rho_b + (rho_a - rho_b) Phi``, the small grains' velocity is
``v_a = C g K (1 - Phi) / (sbar rhobar)`` with ``K = s_a rho_b - rho_a s_b``
and ``g = 1`` (uniform) or ``sqrt(1 - z) / sbar`` (Bagnold).  Hence

    int p(Phi) / (Phi (1 - Phi)) dPhi = (C K / D) h(z) + c,

``p = sbar rhobar`` with ``h = z`` (uniform) or ``p = sbar^2 rhobar`` with
``h = 2/3 (1 - (1 - z)^{3/2})`` (Bagnold); the left side is
``p(0) ln Phi - p(1) ln(1 - Phi) + int r`` with ``r`` the polynomial part.
Solving that implicit equation pointwise (Newton on the log-odds), with
cell averages by 40-point Gauss-Legendre quadrature and ``c`` fixed by the
volume, is independent of the package's shooting.  As ``s_a -> s_b`` it
becomes Gray & Chugunov's (2006) logistic profile.
"""

import numpy as np
import pytest
from numpy.polynomial import polynomial as P
from scipy.optimize import brentq
from scipy.special import expit, log_expit

import polyseg_mol as pm
from polyseg_mol.exact import steady_state


def closed_form_bimixture(s, rho, C, D, shear, volume_a):
    """``Phi_a(z)`` of the zero-flux bimixture, by the separated closed form."""
    (sa, sb), (ra, rb) = s, rho
    sbar, rbar = (sb, sa - sb), (rb, ra - rb)
    p = P.polymul(sbar, rbar) if shear == "uniform" else P.polymul(P.polymul(sbar, sbar), rbar)
    p0, p1 = P.polyval(0.0, p), P.polyval(1.0, p)
    # p(x) - p0 (1 - x) - p1 x vanishes at 0 and 1, so it is x (1 - x) r(x)
    r, remainder = P.polydiv(P.polysub(p, [p0, p1 - p0]), [0.0, 1.0, -1.0])
    assert np.allclose(remainder, 0.0, atol=1e-14)
    R = P.polyint(r)
    # in the log-odds y of Phi = expit(y), so that Phi near 0 and 1 keeps its precision
    G = lambda y: p0 * log_expit(y) - p1 * log_expit(-y) + P.polyval(expit(y), R)  # noqa: E731
    h = (lambda z: z) if shear == "uniform" else (lambda z: 2.0 / 3.0 * (1.0 - (1.0 - z) ** 1.5))
    slope = C * (sa * rb - ra * sb) / D

    def phi_at(z, c):
        """Newton on the log-odds, vectorised: G' = p(Phi) > 0 and G is asymptotically linear."""
        target = slope * h(np.asarray(z, dtype=float)) + c
        y = np.zeros_like(target)
        for _ in range(200):
            step = (G(y) - target) / P.polyval(expit(y), p)
            y = y - np.clip(step, -5.0, 5.0)
            if np.max(np.abs(step)) < 1e-15 * max(1.0, np.max(np.abs(y))):
                break
        return expit(y)

    nodes, weights = np.polynomial.legendre.leggauss(40)

    def cell_averages(c, n):
        z = (np.arange(n)[:, None] + 0.5 * (nodes + 1.0)) / n
        return phi_at(z, c) @ (0.5 * weights)

    c = brentq(lambda c: cell_averages(c, 100).mean() - volume_a, G(-30.0) - abs(slope) - 1,
               G(30.0) + abs(slope) + 1, xtol=1e-14, rtol=1e-15)
    return lambda z: phi_at(z, c), lambda n: cell_averages(c, n)


BIMIXTURES = [
    dict(sizes=(0.5, 1.0), fractions=(0.4, 0.6), C=1.0, D=0.05, shear="uniform"),
    dict(sizes=(0.3, 1.0), fractions=(0.7, 0.3), C=0.2, D=0.007, shear="bagnold"),
    dict(sizes=(0.5, 1.0), fractions=(0.5, 0.5), C=1.0, D=0.03, shear="uniform", density=(2.0, 1.0)),
    dict(sizes=(0.5, 1.0), fractions=(0.5, 0.5), C=1.0, D=0.03, shear="bagnold", density=(0.4, 1.0)),
]


@pytest.mark.parametrize("case", BIMIXTURES, ids=lambda c: f"{c['shear']}-{c['sizes'][0]}-{c.get('density')}")
def test_bimixture_matches_closed_form(case):
    scene = pm.Scene(mixture="fractions", nz=10, **case)
    rho = case.get("density", (1.0, 1.0))
    exact, averages = closed_form_bimixture(case["sizes"], rho, case["C"], case["D"], case["shear"],
                                            case["fractions"][0])
    steady = steady_state(scene)
    z = np.array([0.0, 0.05, 0.3, 0.5, 0.77, 0.95, 1.0])
    assert np.max(np.abs(steady.phi(z)[:, 0] - exact(z))) < 1e-10
    got = steady.cell_averages(10)
    assert np.max(np.abs(got[:, 0] - averages(10))) < 1e-10
    assert np.max(np.abs(got.sum(axis=1) - 1.0)) < 1e-12


def test_logistic_limit_of_gray_chugunov():
    """Sizes 1 - eps and 1, uniform shear: Phi_a = 1 / (1 + exp(k (z - z0))), k = C eps / D."""
    eps, C, D, volume = 1e-4, 1.0, 2e-5, 0.3
    scene = pm.Scene(sizes=(1.0 - eps, 1.0), mixture="fractions", fractions=(volume, 1 - volume), C=C, D=D,
                     shear="uniform")
    k = C * eps / D
    e = np.exp(k * (1.0 - volume))
    z0 = np.log((e - np.exp(k)) / (1.0 - e)) / k
    z = np.linspace(0.0, 1.0, 41)
    logistic = 1.0 / (1.0 + np.exp(k * (z - z0)))
    # the exact profile differs from the logistic one by O(eps)
    assert np.max(np.abs(steady_state(scene).phi(z)[:, 0] - logistic)) < 5 * eps


def test_no_diffusion_gives_sorted_pure_layers():
    scene = pm.Scene(sizes=(0.25, 0.5, 1.0), mixture="fractions", fractions=(0.2, 0.3, 0.5), C=1.0, D=0.0,
                     density=(1.0, 3.0, 1.0))
    # s / rho* = 0.25, 0.1667, 1: the middle class sinks to the base, then the smallest, then the largest
    averages = steady_state(scene).cell_averages(10)
    expected = np.zeros((10, 3))
    expected[:3, 1] = 1.0
    expected[3:5, 0] = 1.0
    expected[5:, 2] = 1.0
    np.testing.assert_allclose(averages, expected, atol=1e-14)


def test_bins_with_densities_keep_volumes_and_partition():
    scene = pm.Scene(s_min=0.5, s_max=1.0, ns=5, density=(1.0, 2.0, 3.0, 4.0, 5.0), C=0.2, D=0.007, nz=16)
    steady = steady_state(scene)
    averages = steady.cell_averages(16)
    w = scene.s_max - scene.s_min
    assert np.max(np.abs(averages @ np.full(5, w / 5) - 1.0)) < 1e-12
    np.testing.assert_allclose(averages.mean(axis=0), steady.volumes, rtol=1e-11)
    # densest classes (kappa = s / rho smallest) gather at the base
    assert averages[0, 4] > 100 * averages[-1, 4]


def test_discrete_model_converges_to_it():
    """The discrete zero-flux residual of the exact cell averages falls at second order (van Albada)."""
    base = pm.Scene(sizes=(0.5, 1.0), mixture="fractions", fractions=(0.4, 0.6), C=1.0, D=0.05,
                    shear="uniform", limiter="vanalbada")
    steady = steady_state(base)
    residual = []
    for nz in (40, 80, 160):
        scene = base.replace(nz=nz)
        model = pm.Model.from_scene(scene)
        residual.append(np.abs(model.tendency(steady.cell_averages(nz))).mean())
    orders = np.log2(np.array(residual[:-1]) / residual[1:])
    assert np.all(orders > 1.7), orders


def test_error_against_the_steady_state_uses_the_last_output():
    scene = pm.Scene(sizes=(0.5, 1.0), mixture="fractions", fractions=(0.4, 0.6), C=1.0, D=0.05,
                     shear="uniform", limiter="vanalbada", nz=20, t_end=12.0, outputs=[0.0, 12.0])
    steady = steady_state(scene)
    result = pm.solve(scene, "cvode", rtol=1e-10, atol=1e-12)
    norms = pm.exact.error(steady, result)
    assert norms.t.tolist() == [12.0]
    finer = pm.exact.error(steady, pm.solve(scene.replace(nz=40), "cvode", rtol=1e-10, atol=1e-12))
    # steady to 3e-11 by t = 12, so what is left is the discretisation error: second order
    assert 3.0 < norms.max / finer.max < 5.5
    with pytest.raises(ValueError, match="class volumes differ"):
        pm.exact.error(steady, pm.solve(scene.replace(fractions=(0.5, 0.5)), "tvd"))
