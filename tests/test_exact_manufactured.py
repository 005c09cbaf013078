"""Manufactured solutions: the source and wall fluxes derived by JAX, and the orders they reveal."""

import numpy as np
import pytest

import polyseg_mol as pm
from polyseg_mol import exact
from polyseg_mol.model import _forcing as _manufactured


def scene(name="rocking", **changes):
    fields = dict(s_min=0.5, s_max=1.0, ns=3, C=0.5, D=0.02, manufactured=name, t_end=0.5, outputs=[0.0, 0.5],
                  nz=16, limiter="vanalbada")
    return pm.Scene(**{**fields, **changes})


NEWTON_STEPS = 10  # from P = z / sb, converged to round-off (checked by the vanishing source)


def steady_bimixture_logit(b, C, D, sa, sb):
    """``h(z)`` of the zero-flux uniform-shear bimixture: ``Phi_a = expit(b + lam (sa - sb) P(z))``.

    ``P`` inverts ``z = sb P + (softplus(b + lam (sa - sb) P) - softplus(b)) / lam`` (``dz/dP = sbar``),
    by Newton's method; with centred sizes (-1/2, 1/2) the library's softmax gives ``Phi_a = expit(-h)``.
    """
    lam, delta = C / D, sa - sb

    def h(z, t, xp):
        softplus = lambda x: xp.logaddexp(0.0, x)  # noqa: E731
        expit = lambda x: 1.0 / (1.0 + xp.exp(-x))  # noqa: E731
        P = z / sb
        for _ in range(NEWTON_STEPS):
            P = P - (sb * P + (softplus(b + lam * delta * P) - softplus(b)) / lam - z) / (
                sb + delta * expit(b + lam * delta * P))
        return -(b + lam * delta * P) + 0.0 * t

    return h


def test_source_vanishes_for_an_exact_steady_state(monkeypatch):
    C, D, sa, sb = 1.0, 0.05, 0.5, 1.0
    monkeypatch.setitem(_manufactured.SOLUTIONS, "steady-test", steady_bimixture_logit(0.7, C, D, sa, sb))
    _manufactured.solution_function.cache_clear()
    steady = pm.Scene(sizes=(sa, sb), C=C, D=D, shear="uniform", manufactured="steady-test", nz=20)
    source, walls = exact.manufactured(steady).source_and_walls(20, 0.3)
    assert np.max(np.abs(source)) < 1e-10 and np.max(np.abs(walls)) < 1e-12
    # the same profile is no steady state with twice the diffusion: the check can fail
    source, walls = exact.manufactured(steady.replace(D=2 * D)).source_and_walls(20, 0.3)
    assert np.max(np.abs(source)) > 0.1
    _manufactured.solution_function.cache_clear()
    _manufactured._compiled.cache_clear()


@pytest.mark.parametrize("limiter", list(pm.LIMITERS))
@pytest.mark.parametrize("physics", [{"shear": "bagnold"}, {"shear": "uniform"},
                                     {"density": (1.0, 2.0, 3.0)}, {"sizes": (0.5, 1.0), "s_min": None,
                                                                     "s_max": None, "ns": None}])
def test_uniform_solution_is_reproduced_exactly_by_every_limiter(limiter, physics):
    """"breathing" is uniform in z: the discrete fluxes are exact, so flux + source + wall fluxes must
    give its exact rate ``dphi_j/dt = phi_j (sigma_j - sum_k w_k sigma_k phi_k) 4 cos 2t``."""
    sc = scene("breathing", limiter=limiter, **physics)
    model = pm.Model.from_scene(sc)
    M = exact.manufactured(sc)
    t = 0.4
    phi = M.cell_averages(sc.nz, t)
    s, w = model.sizes.s, model.sizes.w
    sigma = (s - s.mean()) / (s.max() - s.min())
    rate = phi * (sigma - ((phi * w) @ sigma)[:, None]) * 4 * np.cos(2 * t)
    np.testing.assert_allclose(model.tendency(phi, t=t), rate, atol=1e-11)


@pytest.mark.parametrize("method, order", [("tvd", 1), ("tvd-ssprk2", 2), ("tvd-ssprk3", 3)])
def test_time_orders_of_the_tvd_schemes(method, order):
    sc = scene("breathing", nz=8, t_end=1.0, outputs=[0.0, 1.0])
    M = exact.manufactured(sc)
    errors = [exact.error(M, pm.solve(sc, method, cfl=cfl)).max for cfl in (0.4, 0.2, 0.1)]
    observed = np.log2(np.array(errors[:-1]) / errors[1:])
    assert np.all(np.abs(observed - order) < 0.15), observed


def test_space_order_on_a_transient_solution():
    M = exact.manufactured(scene("drift"))
    errors = [exact.error(M, pm.solve(scene("drift", nz=nz), "cvode", rtol=1e-10, atol=1e-12)).l1
              for nz in (16, 32, 64)]
    observed = np.log2(np.array(errors[:-1]) / errors[1:])
    assert np.all(observed > 1.7), observed


def test_mass_balance_includes_sources_and_wall_fluxes():
    result = pm.solve(scene("drift", nz=16), "cvode", rtol=1e-10, atol=1e-12)
    m = result.mass
    assert np.max(np.abs(m[-1] - m[0]) / m[0]) > 1e-3  # the walls and sources do move volume
    assert result.mass_error[-1] < 1e-8
    assert result.partition_error[-1] < 1e-12


def test_manufactured_scenes_are_validated():
    with pytest.raises(pm.SceneError, match="verification.manufactured: unknown value 'wave'"):
        scene("wave")
    with pytest.raises(pm.SceneError, match="mixture.kind: a manufactured scene starts from its solution"):
        scene(mixture="fractions", fractions=(0.2, 0.3, 0.5))
    with pytest.raises(ValueError, match="steady_tol: a manufactured scene"):
        pm.solve(scene(), "tvd", steady_tol=0.01)
    for method, options in (("ida", {}), ("cvode", {"backend": "jax"}), ("tvd-jax", {})):
        with pytest.raises(ValueError, match="source depends on time"):
            pm.solve(scene(), method, **options)
    with pytest.raises(pm.SceneError, match="names no manufactured solution"):
        exact.manufactured(scene().replace(manufactured=None))
    text = scene().to_toml()
    assert '[verification]\nmanufactured = "rocking"' in text
    assert pm.Scene.from_dict(__import__("tomllib").loads(text)) == scene()
