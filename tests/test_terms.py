"""Physics terms as objects: the model is the sum of its terms, and everything reads them."""

from __future__ import annotations

import numpy as np
import pytest

import polyseg_mol as pm
from polyseg_mol.integrators._causes import limiter, sharp_fronts
from polyseg_mol.linalg._jacobian import half_bandwidth, structure
from polyseg_mol.model._diagnostics import steady_criterion
from polyseg_mol.model._jax import compiled, jax_modules
from polyseg_mol.model._model import Model
from polyseg_mol.model._physics import Physics
from polyseg_mol.model._shear import Uniform
from polyseg_mol.model._terms import TERMS, Diffusion, Segregation


def test_a_scene_builds_only_the_terms_it_needs():
    kinds = lambda scene: [type(t) for t in Model.from_scene(scene).terms]  # noqa: E731
    assert kinds(pm.Scene(sizes=[0.5, 1.0], C=1.0, D=0.01)) == [Segregation, Diffusion]
    assert kinds(pm.Scene(sizes=[0.5, 1.0], C=1.0, D=0.0)) == [Segregation]
    assert kinds(pm.Scene(sizes=[0.7], C=1.0, D=0.01)) == [Diffusion]
    assert kinds(pm.Scene(sizes=[0.5, 1.0], C=0.0, D=0.01)) == [Diffusion]
    assert kinds(pm.Scene(sizes=[0.7], C=1.0, D=0.0)) == []
    buoyant = Model.from_scene(pm.Scene(s_min=0.5, s_max=1.0, ns=2, density=[1.0, 3.0], D=0.0))
    assert buoyant.segregation.n_means == 2
    assert Model.from_scene(pm.Scene(sizes=[0.5, 1.0], density=[2.0, 2.0])).segregation.density is None


def test_the_package_terms_head_the_table_and_declare_what_their_readers_need():
    assert list(TERMS)[:2] == ["segregation", "diffusion"]
    assert TERMS["segregation"] is Segregation and TERMS["diffusion"] is Diffusion
    assert not Segregation.slot and not Diffusion.slot  # physics.C and physics.D switch them on
    assert Segregation.manufactured and Diffusion.manufactured
    assert Segregation.steady_closed_form and Diffusion.steady_closed_form
    assert Segregation.carries_means and not Diffusion.couples_sizes
    model = Model.from_scene(pm.Scene(sizes=[0.5, 1.0], C=1.0, D=0.01, limiter="minmod"))
    seg, diff = model.terms
    assert (seg.reconstruction, seg.diffusivity) == ("minmod", 0.0)
    assert (diff.reconstruction, diff.diffusivity) == (None, 0.01)
    assert model.term("diffusion") is diff and model.term(Segregation) is seg and model.term("nonesuch") is None
    assert limiter(model) == "minmod" and not sharp_fronts(model)
    assert sharp_fronts(Model.from_scene(pm.Scene(sizes=[0.5, 1.0], C=1.0, D=0.0, limiter="minmod")))
    assert not sharp_fronts(Model.from_scene(pm.Scene(sizes=[0.5, 1.0], C=1.0, D=0.0, limiter="upwind")))
    assert limiter(Model.from_scene(pm.Scene(sizes=[0.7], D=0.01))) is None


def test_physics_decides_once_and_is_value_equal():
    equal = Physics.of(pm.Scene(sizes=[0.5, 1.0], density=[2.0, 2.0]))
    assert equal.density is None and equal.rho is None and equal.segregates and equal.K == 1.0
    buoyant = Physics.of(pm.Scene(sizes=[0.7], density=[2.0], C=1.0))
    assert not buoyant.segregates  # one class of one density
    minmod = Physics.of(pm.Scene(sizes=[0.5, 1.0], density=[2.0, 2.0], limiter="minmod"))
    assert minmod != equal and minmod.problem == equal.problem and len({equal, minmod}) == 2
    sloped = Physics.of(pm.Scene(sizes=[0.5, 1.0], theta=27.0, mu_c=0.32, k=0.7, shear="uniform"))
    assert sloped.shear == Uniform() and sloped.K != 1.0 and sloped.problem != equal.problem
    assert not Physics.of(pm.Scene(sizes=[0.5, 1.0], C=0.0)).segregates


def test_models_are_value_equal_hashable_and_shared():
    scene = pm.Scene.builtin("paper-fig2")
    a = Model.from_scene(scene)
    b = Model.from_scene(scene.replace(t_end=3.0, outputs=[0.0, 3.0]))  # same discrete problem
    assert a == b and hash(a) == hash(b) and a is b
    c = Model.from_scene(scene.replace(D=0.008))
    assert c != a and len({a, b, c}) == 2
    rebuilt = Model(grid=a.grid, sizes=a.sizes, terms=a.terms)
    assert rebuilt == a and rebuilt.programs is not a.programs  # the cache is not part of the value


def test_program_cache_is_bounded():
    model = Model.from_scene(pm.Scene(sizes=[0.5, 1.0], nz=7))
    cache = model.programs
    for k in range(cache.maxsize + 5):
        cache.get(("probe", k), lambda k=k: k)
    assert len(cache) == cache.maxsize
    assert ("probe", 0) not in cache and ("probe", cache.maxsize + 4) in cache


def _two_diffusions(D1, D2, nz=12):
    base = Model.from_scene(pm.Scene(sizes=[0.5, 1.0], C=0.0, D=D1 + D2, nz=nz))
    split = Model(grid=base.grid, sizes=base.sizes,
                  terms=(Diffusion(grid=base.grid, D=D1), Diffusion(grid=base.grid, D=D2)))
    return base, split


def test_a_model_is_the_sum_of_its_terms(random_state):
    """Two diffusion terms act as one with the summed diffusivity, in every reader of terms."""
    base, split = _two_diffusions(0.003, 0.004)
    phi = random_state(base, np.random.default_rng(1))
    f1, rate1 = base.tendency_and_rate(phi, np)
    f2, rate2 = split.tendency_and_rate(phi, np)
    np.testing.assert_allclose(f2, f1, rtol=1e-13, atol=1e-15)
    assert rate2 == pytest.approx(rate1, rel=1e-14) and rate1 == pytest.approx(2 * 0.007 * 12**2)
    assert split.radius == 1 and not split.couples_sizes
    assert half_bandwidth(split) == half_bandwidth(base) == base.ns
    assert (structure(split).pattern != structure(base).pattern).nnz == 0
    np.testing.assert_allclose(split.decoupled_tendency(phi, phi, np), f1, rtol=1e-13, atol=1e-15)


def test_decoupled_tendency_agrees_with_the_full_one_at_its_freezing_point(random_state):
    model = Model.from_scene(pm.Scene.builtin("paper-fig2"))
    phi = random_state(model, np.random.default_rng(2))
    np.testing.assert_allclose(model.decoupled_tendency(phi, phi, np), model.tendency(phi, np),
                               rtol=1e-14, atol=1e-15)
    other = random_state(model, np.random.default_rng(3))
    assert np.max(np.abs(model.decoupled_tendency(phi, other, np) - model.tendency(phi, np))) > 1e-3


def test_one_steady_criterion_for_numpy_and_jax(random_state):
    _, jnp = jax_modules()
    model = Model.from_scene(pm.Scene.builtin("paper-fig2"))
    rates = np.stack([model.tendency(random_state(model, np.random.default_rng(k)), np) for k in range(3)])
    on_numpy = steady_criterion(model, rates)
    on_jax = np.asarray(steady_criterion(model, jnp.asarray(rates), jnp))
    assert on_numpy.shape == (3,) and np.all(on_numpy > 0)
    np.testing.assert_allclose(on_jax, on_numpy, rtol=1e-14)
    # the definition: int int |dphi/dt| dz ds with the class weights ds
    direct = np.abs(rates).sum(axis=(1, 2)) * model.sizes.w[0] * model.grid.dz
    np.testing.assert_allclose(on_numpy, direct, rtol=1e-13)


def test_compiled_functions_belong_to_the_model():
    model = Model.from_scene(pm.Scene(sizes=[0.5, 1.0], nz=9))
    builds = model.programs.builds
    f = compiled(model, "rhs")
    assert compiled(model, "rhs") is f and model.programs.builds > builds
    assert model.programs.builds == builds + 2  # the bound function and the model's parameters on JAX


def test_models_of_one_skeleton_share_one_compiled_function_on_their_own_values(random_state):
    """C, D, sizes and densities are arguments of the compiled RHS: one trace serves all such models."""
    density = lambda rho: pm.Scene(s_min=0.5, s_max=1.0, ns=3, density=rho, nz=9)  # noqa: E731
    pairs = [(pm.Scene(sizes=[0.5, 1.0], nz=9), pm.Scene(sizes=[0.3, 0.8], nz=9, C=2.5, D=0.03)),
             (density([1.0, 2.0, 3.0]), density([1.5, 2.0, 4.0]).replace(C=0.4))]
    for a_scene, b_scene in pairs:
        a, b = Model.from_scene(a_scene), Model.from_scene(b_scene)
        assert a != b and a.skeleton == b.skeleton and a.shape_programs is b.shape_programs
        fa = compiled(a, "rhs")
        builds = a.shape_programs.builds
        fb = compiled(b, "rhs")
        assert fb.func is fa.func and a.shape_programs.builds == builds  # nothing traced for b
        for model, f in ((a, fa), (b, fb)):
            y = random_state(model, np.random.default_rng(4)).reshape(-1)
            np.testing.assert_allclose(np.asarray(f(y)), model.flat_tendency(y), rtol=1e-12, atol=1e-13)
    base = Model.from_scene(pm.Scene(sizes=[0.5, 1.0], nz=9))
    others = [pm.Scene(sizes=[0.5, 1.0], nz=10), pm.Scene(sizes=[0.5, 1.0], nz=9, limiter="minmod"),
              pm.Scene(sizes=[0.5, 1.0], nz=9, D=0.0), pm.Scene(sizes=[0.5, 0.7, 1.0], nz=9)]
    assert all(Model.from_scene(s).skeleton != base.skeleton for s in others)
    # the densities reorder s / rho: another branch structure, another skeleton
    rising, falling = (Model.from_scene(density(rho)) for rho in ([1.0, 2.0, 3.0], [3.0, 2.0, 1.0]))
    assert rising.skeleton != falling.skeleton
