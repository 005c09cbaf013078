"""Finite-volume operators: partition-consistent face fluxes, upwinding, signs, walls.

The face flux of class j is ``F_j = phi_f,j v_j`` with the segregation
velocity of eq. 3.2, ``v_j = C sqrt(1 - z) / sbar (s_j / sbar - rho_j / rhobar)``.
Summed with the class weights it must vanish at every face for the
``consistent`` flux (the partition of unity is then kept to round-off), and the
face value must come from the upwind side of the velocity that multiplies it.
"""

from __future__ import annotations

import zlib
from types import SimpleNamespace

import numpy as np
import pytest

import polyseg_mol as pm
from polyseg_mol import LIMITERS, Model, Scene
from polyseg_mol.model import _mixture
from polyseg_mol.model._operators import reconstruct
from polyseg_mol.model._terms import Diffusion, Segregation

# |sum_j w_j F_j| at a face, relative to the largest sum_j w_j |F_j| (floored at 1);
# measured up to ~4e-16 on these states.
FLUX_TOL = 1e-15

BASES = {
    "bins": dict(s_min=0.5, s_max=1.0, ns=10, C=0.2, D=0.007),
    "bi": dict(sizes=[0.5, 1.0], C=1.0, D=0.0),
    "four": dict(sizes=[0.2, 0.45, 0.7, 1.0], C=1.0, D=0.01),
}
DENSITIES = {
    "bins": [1.0 + 0.2 * j for j in range(10)],
    "bi": [2.5, 1.0],
    "four": [1.0, 3.0, 0.5, 2.0],
}


def _model(base, limiter="superbee", flux="consistent", dense=False, **kw):
    density = DENSITIES[base] if dense else None
    return Model.from_scene(Scene(nz=16, **BASES[base], density=density, limiter=limiter, flux=flux, **kw))


def face_fluxes(model, phi, xp):
    """The model's face fluxes by term: advective, diffusive, their total, and the velocity."""
    seg, diff = model.term(Segregation), model.term(Diffusion)
    zeros = np.zeros((model.nz - 1, model.ns))
    advective = seg.flux(phi, xp) if seg else zeros
    diffusive = diff.flux(phi, xp) if diff else zeros
    velocity = seg.face_velocity(phi, xp) if seg else zeros
    return SimpleNamespace(advective=advective, diffusive=diffusive, velocity=velocity,
                           total=advective + diffusive)


def _sbar_rhobar(model, phi):
    w, s = model.sizes.w, model.sizes.s
    rho = model.density if model.density is not None else np.ones_like(s)
    m = phi @ w
    return (phi @ (w * s)) / m, (phi @ (w * rho)) / m


@pytest.mark.parametrize("dense", [False, True], ids=["equal-density", "density"])
@pytest.mark.parametrize("base", sorted(BASES))
@pytest.mark.parametrize("limiter", sorted(LIMITERS))
def test_consistent_face_flux_sums_to_zero(limiter, base, dense, random_state):
    model = _model(base, limiter=limiter, dense=dense)
    assert (model.density is not None) == dense
    rng = np.random.default_rng(zlib.crc32(f"{limiter}-{base}-{dense}".encode()))
    worst = 0.0
    for k in range(20):
        phi = random_state(model, rng, sparse=0.3 if k % 2 else 0.0)
        ff = face_fluxes(model, phi, np)
        assert ff.advective.shape == (model.nz - 1, model.ns)
        assert np.abs(ff.advective).max() > 1e-3  # a real flux, not zero by accident
        scale = max(1.0, (np.abs(ff.advective) @ model.sizes.w).max())
        worst = max(worst, np.abs(ff.advective @ model.sizes.w).max() / scale)
        # Diffusion of a state with the partition of unity also sums to zero.
        if model.has_diffusion:
            assert np.abs(ff.diffusive @ model.sizes.w).max() <= 1e-13
    assert worst <= FLUX_TOL, f"max |sum_j w_j F_j| / scale = {worst:.3g}"


@pytest.mark.parametrize("dense", [False, True], ids=["equal-density", "density"])
def test_paper_face_flux_does_not_sum_to_zero(dense, random_state):
    """The per-size upwinded flux is the source of the paper scheme's drift."""
    model = _model("bins", flux="paper", dense=dense)
    phi = random_state(model, np.random.default_rng(3))
    drift = np.abs(face_fluxes(model, phi, np).advective @ model.sizes.w).max()
    assert drift > 1e-4


def _reference_paper_flux(model, phi):
    """Independent loop implementation of the paper flux with the SuperBee limiter.

    sbar, rhobar at a face = mean of the two adjacent cells; each size is
    upwinded on its own with a limited linear reconstruction; first order
    next to the walls (the state is continued by its edge value).
    """

    def superbee(r):
        return max(0.0, min(2 * r, 1.0), min(r, 2.0))

    def limited(num, den):
        return 0.0 if den == 0 else 0.5 * superbee(num / den) * den

    nz, ns = phi.shape
    s = model.sizes.s
    rho = model.density if model.density is not None else np.ones(ns)
    sb, rb = _sbar_rhobar(model, phi)
    ext = np.vstack([phi[:1], phi, phi[-1:]])  # ext[i + 1] = phi[i]
    F = np.zeros((nz - 1, ns))
    for i in range(nz - 1):  # face between cells i and i + 1
        z = (i + 1) / nz
        sbar, rhobar = 0.5 * (sb[i] + sb[i + 1]), 0.5 * (rb[i] + rb[i + 1])
        for j in range(ns):
            v = model.segregation.C * np.sqrt(1 - z) / sbar * (s[j] / sbar - rho[j] / rhobar)
            jump = ext[i + 2, j] - ext[i + 1, j]
            if v > 0:
                val = ext[i + 1, j] + limited(ext[i + 1, j] - ext[i, j], jump)
            else:
                val = ext[i + 2, j] - limited(ext[i + 3, j] - ext[i + 2, j], jump)
            F[i, j] = v * val
    return F


@pytest.mark.parametrize("dense", [False, True], ids=["equal-density", "density"])
@pytest.mark.parametrize("base", ["bins", "four"])
def test_paper_flux_matches_reference_loops(base, dense, random_state):
    model = _model(base, flux="paper", dense=dense)
    phi = random_state(model, np.random.default_rng(11), sparse=0.2)
    np.testing.assert_allclose(face_fluxes(model, phi, np).advective, _reference_paper_flux(model, phi),
                               rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("flux", ["consistent", "paper"])
@pytest.mark.parametrize("base", sorted(BASES))
def test_face_velocity_positive_for_sizes_above_sbar(base, flux, random_state):
    """w > 0 for s > sbar: large grains rise, fines sink."""
    model = _model(base, flux=flux)
    rng = np.random.default_rng(5)
    s = model.sizes.s
    for _ in range(10):
        phi = random_state(model, rng, sparse=0.2)
        ff = face_fluxes(model, phi, np)
        v = ff.velocity
        assert np.all(np.diff(v, axis=1) > 0), "velocity must increase with grainsize"
        if flux == "paper":
            sb, _ = _sbar_rhobar(model, phi)
            sbar_f = 0.5 * (sb[:-1] + sb[1:])
        else:  # the mean size of the face composition the flux carries
            known = np.all(v != 0, axis=1)  # phi_f = F / v is recoverable there
            phi_f = ff.advective[known] / v[known]
            mass = phi_f @ model.sizes.w
            ok = mass > 0
            v = v[known][ok]
            sbar_f = (phi_f[ok] @ (model.sizes.w * s)) / mass[ok]
            assert v.shape[0] >= (model.nz - 1) // 2
        gap = s[None, :] - sbar_f[:, None]
        clear = np.abs(gap) > 1e-12
        assert np.array_equal(np.sign(v[clear]), np.sign(gap[clear]))


def test_velocity_sign_on_uniform_mixture(fig2_scene):
    model, phi0 = pm.Model.from_scene(fig2_scene), _mixture.initial_phi(fig2_scene)
    v = face_fluxes(model, phi0, np).velocity
    sbar = model.mean_size(phi0)[0]
    assert sbar == pytest.approx(0.75)
    s = model.sizes.s
    assert np.all(v[:, s > sbar] > 0) and np.all(v[:, s < sbar] < 0)
    # Magnitude: eq. 3.2 with sbar = 0.75 at every face.
    z = model.grid.faces[1:-1]
    expect = fig2_scene.C * np.sqrt(1 - z)[:, None] / sbar * (s / sbar - 1)[None, :]
    np.testing.assert_allclose(v, expect, rtol=1e-13)


def _upwind_mismatch(model, phi):
    ff = face_fluxes(model, phi, np)
    minus, plus = reconstruct(phi, model.segregation.limiter_fn, np)
    upwinded = ff.velocity * np.where(ff.velocity > 0, minus, plus)
    return np.abs(ff.advective - upwinded).max()


def test_paper_flux_is_upwind(random_state):
    model = _model("bins", flux="paper")
    rng = np.random.default_rng(2)
    for _ in range(10):
        assert _upwind_mismatch(model, random_state(model, rng, sparse=0.3)) <= 1e-14


def _absent_class_outflow(model, phi):
    """Largest flux of a class out of a cell that holds none of it.

    ``F_j > 0`` at face i+1/2 takes class j out of cell i, ``F_j < 0`` out of
    cell i+1; either is impossible (and drives phi negative) when that cell
    has ``phi_j = 0``.  This is necessary for positivity whatever the flux.
    """
    F = face_fluxes(model, phi, np).advective
    up = np.where(phi[:-1] == 0, np.maximum(F, 0.0), 0.0)
    down = np.where(phi[1:] == 0, np.maximum(-F, 0.0), 0.0)
    return max(up.max(), down.max())


@pytest.mark.parametrize("flux", [
    "paper",
    "consistent",
])
def test_no_outflow_of_an_absent_class(flux, random_state):
    model = _model("bins", flux=flux)
    rng = np.random.default_rng(2)
    worst = max(_absent_class_outflow(model, random_state(model, rng, sparse=0.4)) for _ in range(20))
    assert worst == 0.0, f"flux {worst:.3g} carries a class out of a cell holding none of it"


@pytest.mark.parametrize("limiter", sorted(LIMITERS))
def test_reconstruction_bounded_by_neighbours(limiter, random_state):
    model = _model("bins", limiter=limiter)
    phi = random_state(model, np.random.default_rng(4), sparse=0.3)
    minus, plus = reconstruct(phi, LIMITERS[limiter], np)
    lo = np.minimum(phi[:-1], phi[1:])
    hi = np.maximum(phi[:-1], phi[1:])
    for val in (minus, plus):
        assert np.all(val >= lo - 1e-15) and np.all(val <= hi + 1e-15)
    if limiter == "upwind":
        assert np.array_equal(minus, phi[:-1]) and np.array_equal(plus, phi[1:])


def test_reconstruction_exact_on_linear_data():
    """Every limiter with psi(1) = 1 reproduces a linear profile at the faces."""
    phi = np.linspace(1.0, 3.0, 12)[:, None] * np.ones((1, 2))
    mid = 0.5 * (phi[:-1] + phi[1:])
    for name, fn in LIMITERS.items():
        minus, plus = reconstruct(phi, fn, np)
        inner = slice(1, -1)  # next to the walls the reconstruction is first order
        if name == "upwind":
            continue
        np.testing.assert_allclose(minus[inner], mid[inner], rtol=1e-14, err_msg=name)
        np.testing.assert_allclose(plus[inner], mid[inner], rtol=1e-14, err_msg=name)


@pytest.mark.parametrize("flux", ["consistent", "paper"])
@pytest.mark.parametrize("base", sorted(BASES))
def test_walls_carry_no_flux(base, flux, random_state):
    """Per-class volume changes only through the walls, which carry none (eq. 4.2)."""
    model = _model(base, flux=flux, dense=True)
    phi = random_state(model, np.random.default_rng(8))
    rate = model.tendency(phi, np)
    assert np.abs(rate).max() > 1e-3
    np.testing.assert_allclose(rate.sum(axis=0) * model.grid.dz, 0.0, atol=1e-13)
    # Divergence form: the cell-0 rate is minus the first interior flux over dz.
    ff = face_fluxes(model, phi, np)
    np.testing.assert_allclose(rate[0], -ff.total[0] / model.grid.dz, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(rate[-1], ff.total[-1] / model.grid.dz, rtol=1e-12, atol=1e-13)


def test_diffusive_flux_is_central_difference(random_state):
    model = _model("four")
    phi = random_state(model, np.random.default_rng(9))
    diff = face_fluxes(model, phi, np).diffusive
    nz = model.nz
    for i in range(nz - 1):
        np.testing.assert_allclose(diff[i], -0.01 * (phi[i + 1] - phi[i]) * nz, rtol=1e-13)


def test_only_required_terms_are_built():
    mono = Model.from_scene(Scene(sizes=[0.7], C=1.0, D=0.0))
    assert not mono.has_segregation and not mono.has_diffusion
    same_density = Model.from_scene(Scene(sizes=[0.5, 1.0], density=[2.0, 2.0]))
    assert same_density.density is None and same_density.has_segregation
    buoyant_mono = Model.from_scene(Scene(s_min=0.5, s_max=1.0, ns=2, density=[1.0, 3.0], D=0.0))
    assert buoyant_mono.density is not None and not buoyant_mono.has_diffusion
