"""The one right-hand side on two array backends: numpy and jitted jax.numpy.

``Model.tendency`` (its terms' fluxes) is written once against ``xp``; the implicit
integrators run it as a jitted JAX function (``_jax.compiled``) and the
explicit ones with numpy.  The two must agree to round-off on random valid
states (``phi > 0``, ``sum_j phi_j w_j = 1`` in every cell), for every limiter,
both face fluxes and every physics switch a scene can turn on.

Each distinct model compiles once (about half a second), so the grid is split:
every limiter x flux on one physics with all terms on, and every physics
combination on the paper's limiter (superbee), 34 compilations in all.

The methods that can use either (``backend`` option) must give the same
solution on both.
"""

from __future__ import annotations

import itertools
import zlib

import numpy as np
import pytest

from polyseg_mol import LIMITERS, Model, Scene
from polyseg_mol.model._jax import compiled

NZ = 8
# max |f_numpy - f_jax| <= TOL * max(1, max |f_numpy|)
TOL = 1e-13
N_STATES = 4  # random states per model; the last has exact zeros (empty classes)

SIZES = {
    "bins4": dict(s_min=0.4, s_max=1.0, ns=4),
    "two": dict(sizes=[0.5, 1.0]),
    "four": dict(sizes=[0.2, 0.45, 0.7, 1.0]),
}
DENSITY = {"bins4": [1.0, 2.2, 0.7, 1.6], "two": [2.5, 1.0], "four": [1.0, 3.0, 0.5, 2.0]}
RHEOLOGY = dict(theta=30.0, mu_c=0.3, k=0.6)


def _model(sizes, D, dense, rheology, limiter="superbee", flux="consistent"):
    kw = dict(SIZES[sizes])
    if dense:
        kw["density"] = DENSITY[sizes]
    if rheology:
        kw.update(RHEOLOGY)
    model = Model.from_scene(Scene(nz=NZ, C=0.7, D=D, limiter=limiter, flux=flux, **kw))
    # the parametrisation is what it claims to be
    assert model.has_segregation and model.has_diffusion == (D > 0)
    assert (model.density is not None) == dense
    assert (model.shear_prefactor != 1.0) == rheology
    assert model.sizes.discrete == (sizes != "bins4")
    return model


def _check_backends_agree(model, random_state, seed_text, normalised=True):
    rng = np.random.default_rng(zlib.crc32(seed_text.encode()))
    f_jax = compiled(model, "rhs")
    worst = 0.0
    for k in range(N_STATES):
        if normalised:
            phi = random_state(model, rng, sparse=0.3 if k == N_STATES - 1 else 0.0)
            np.testing.assert_allclose(phi @ model.sizes.w, 1.0, rtol=0, atol=1e-14)
        else:
            phi = 0.5 + rng.random((model.nz, model.ns))
        assert np.all(phi >= 0)
        ref = model.tendency(phi, np)
        got = np.asarray(f_jax(phi.reshape(-1))).reshape(phi.shape)
        assert got.dtype == np.float64
        scale = max(1.0, float(np.max(np.abs(ref))))
        assert np.max(np.abs(ref)) > 1e-3  # a non-trivial tendency was compared
        err = float(np.max(np.abs(got - ref))) / scale
        worst = max(worst, err)
        assert err <= TOL, f"state {k}: numpy and jax RHS differ by {err:.3g} (relative)"
    return worst


@pytest.mark.parametrize("flux", ["consistent", "paper"])
@pytest.mark.parametrize("limiter", sorted(LIMITERS))
def test_every_limiter_and_flux(limiter, flux, random_state):
    """All physics on (bins, D > 0, unequal densities, rheology): each limiter x flux."""
    model = _model("bins4", 0.01, True, True, limiter=limiter, flux=flux)
    _check_backends_agree(model, random_state, f"{limiter}-{flux}")


# Rheology (theta, mu_c, k) scales only the shear rate and velocity, not the RHS; it is
# switched on in half the physics cases, balanced over the other three switches.
PHYSICS = [
    (sizes, D, dense, (i + j + k) % 2 == 1)
    for (i, sizes), (j, D), (k, dense) in itertools.product(
        enumerate(SIZES), enumerate([0.0, 0.01]), enumerate([False, True]))
]


def _physics_id(case):
    sizes, D, dense, rheology = case
    return "-".join([sizes, "D0" if D == 0 else "D", "density" if dense else "equal",
                     "rheology" if rheology else "plain"])


# The paper flux differs from the consistent one only in the face means (cell averages,
# density included), not in the diffusion: it runs on the D > 0 half of the physics cases.
PHYSICS_FLUX = [(case, "consistent") for case in PHYSICS] + [(case, "paper") for case in PHYSICS if case[1] > 0]


@pytest.mark.parametrize(("case", "flux"), PHYSICS_FLUX,
                         ids=[f"{_physics_id(c)}-{f}" for c, f in PHYSICS_FLUX])
def test_every_physics_combination(case, flux, random_state):
    model = _model(*case, flux=flux)
    _check_backends_agree(model, random_state, f"{_physics_id(case)}-{flux}")


@pytest.mark.parametrize("kind", ["mono", "diffusion-only"])
def test_without_segregation_term(kind, random_state):
    """Models with no segregation term (one class; C = 0) reduce to diffusion on both backends.

    With one class the partition of unity leaves only ``phi = 1`` (a zero RHS), so the
    monodisperse model is compared on positive states that are not normalised.
    """
    if kind == "mono":
        scene = Scene(nz=NZ, sizes=[0.8], C=0.7, D=0.01)
    else:
        scene = Scene(nz=NZ, sizes=[0.5, 0.75, 1.0], C=0.0, D=0.01)
    model = Model.from_scene(scene)
    assert not model.has_segregation and model.has_diffusion
    _check_backends_agree(model, random_state, kind, normalised=kind != "mono")


def test_rheology_does_not_change_the_rhs(random_state):
    """Sanity of the split above: the RHS ignores theta, mu_c and k (numpy alone, no compile)."""
    rng = np.random.default_rng(7)
    plain = _model("two", 0.01, True, False)
    flowing = _model("two", 0.01, True, True)
    phi = random_state(plain, rng)
    np.testing.assert_array_equal(plain.tendency(phi, np), flowing.tendency(phi, np))


# -- the backend option of the methods that can run on either ------------------------


def test_auto_backend_switches_on_the_number_of_unknowns(monkeypatch):
    """numba from NUMBA_FROM_UNKNOWNS (STIFF_NUMBA_FROM_UNKNOWNS for an implicit solve) where its kernel
    computes the model; otherwise JAX from
    JAX_FROM_UNKNOWNS; numpy below either (thresholds moved to the model's size, nothing is compiled)."""
    from polyseg_mol.integrators import _backend

    model = _model("two", 0.01, False, False)
    n = model.n_unknowns
    for threshold, chosen in ((n, "numba"), (n + 1, "numpy")):
        monkeypatch.setattr(_backend, "NUMBA_FROM_UNKNOWNS", threshold)
        monkeypatch.setattr(_backend, "STIFF_NUMBA_FROM_UNKNOWNS", threshold + 1)  # an implicit solve's own switch
        assert _backend.resolve(model, "auto") == chosen
        assert _backend.resolve(model, "auto", implicit=True) == "numpy"
        monkeypatch.setattr(_backend, "STIFF_NUMBA_FROM_UNKNOWNS", threshold)
        assert _backend.resolve(model, "auto", implicit=True) == chosen
    monkeypatch.setattr(_backend, "numba_unsupported", lambda model: "a term of a test")
    for threshold, chosen in ((n, "jax"), (n + 1, "numpy")):
        monkeypatch.setattr(_backend, "JAX_FROM_UNKNOWNS", threshold)
        assert _backend.resolve(model, "auto") == chosen
    assert (_backend.resolve(model, "numpy"), _backend.resolve(model, "jax")) == ("numpy", "jax")
    with pytest.raises(ValueError, match="option 'backend': 'numba' cannot evaluate .*: a term of a test"):
        _backend.resolve(model, "numba")


def test_backend_option_is_checked():
    import polyseg_mol as pm

    scene = Scene.builtin("paper-fig2")
    with pytest.raises(ValueError, match="option 'backend' of method 'cvode'.*'auto', 'numpy', 'jax'"):
        pm.solve(scene, "cvode", backend="gpu")
    with pytest.raises(ValueError, match="option 'backend' is not understood by method 'cvode-sparse'"):
        pm.solve(scene, "cvode-sparse", backend="numpy")  # its exact Jacobian needs JAX


@pytest.mark.parametrize("method", ["cvode", "cvode-gmres", "scipy-bdf"])
def test_methods_agree_on_either_backend(method, fig2_scene):
    """The numpy and the compiled RHS (and, for cvode-gmres, DQ against AD Jacobian products and
    LAPACK against the scans) give the same solution to well within the tolerance."""
    import polyseg_mol as pm

    runs = {b: pm.solve(fig2_scene, method, backend=b, rtol=1e-7, atol=1e-9) for b in ("numpy", "jax")}
    assert {b: r.backend for b, r in runs.items()} == {"numpy": "numpy", "jax": "jax"}
    assert all(k.startswith("import ") for k in runs["numpy"].compile_times)  # nothing compiled
    np.testing.assert_allclose(runs["numpy"].phi, runs["jax"].phi, rtol=0, atol=2e-6)
    assert runs["numpy"].partition_error.max() <= 1e-9
