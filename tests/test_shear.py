"""Shear-rate profiles (``physics.shear``): Bagnold's ``K sqrt(1 - z)/sbar`` and a uniform ``K``.

The closed forms are the paper's eq. 3.2 velocity ``C (gammadot/K)(s/sbar -
rho*/rhobar)`` evaluated by hand: for a bimixture of uniform composition the
face values are the cell values, so the small grains' flux is ``C Phi_a Phi_b
(s_a - s_b)/sbar`` under uniform shear and that times ``sqrt(1 - z)/sbar``
under Bagnold's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
import xarray as xr

import polyseg_mol as pm
from polyseg_mol import exact
from polyseg_mol.cli import main
from polyseg_mol.model._mixture import initial_phi
from polyseg_mol.model._shear import PROFILES, Bagnold, ShearProfile, Uniform, shear_profile

BIMIX = dict(sizes=[0.5, 1.0], mixture="fractions", fractions=[0.3, 0.7], C=1.0, D=0.0, nz=10, t_end=2.0)


@pytest.mark.parametrize("shear", ["uniform", "bagnold"])
def test_bimixture_flux_is_the_closed_form(shear):
    scene = pm.Scene(**BIMIX, shear=shear)
    model = pm.Model.from_scene(scene)
    flux = model.segregation.flux(initial_phi(scene), np)
    (sa, sb), (pa, pb) = scene.sizes, scene.fractions
    sbar = pa * sa + pb * sb
    expected = scene.C * pa * pb * (sa - sb) / sbar * np.ones(scene.nz - 1)
    if shear == "bagnold":
        expected = expected * np.sqrt(1.0 - model.grid.faces[1:-1]) / sbar
    np.testing.assert_allclose(flux[:, 0], expected, rtol=1e-14)
    np.testing.assert_allclose(flux[:, 1], -expected, rtol=1e-14)  # the flux of volume sums to zero


def test_diagnostics_follow_the_profile():
    rheology = dict(theta=27.0, mu_c=0.32, k=0.7)
    uniform = pm.Model.from_scene(pm.Scene(**BIMIX, **rheology, shear="uniform"))
    phi = initial_phi(pm.Scene(**BIMIX))
    K = uniform.shear_prefactor
    assert K != 1.0
    np.testing.assert_allclose(uniform.shear_rate(phi), K, rtol=1e-15)
    np.testing.assert_allclose(uniform.velocity(phi), K * uniform.grid.centres, rtol=1e-14)
    bagnold = pm.Model.from_scene(pm.Scene(**BIMIX, **rheology))
    assert bagnold.shear == Bagnold() and bagnold.shear.name == "bagnold" and bagnold is not uniform
    assert uniform.shear == Uniform() and str(uniform.shear) == "uniform" and uniform.shear != bagnold.shear


def test_unknown_profile_names_the_field():
    with pytest.raises(pm.SceneError, match=r"physics.shear: unknown value 'linear'; choose one of bagnold, uniform"):
        pm.Scene(**BIMIX, shear="linear")


def test_implicit_and_explicit_methods_agree_under_uniform_shear():
    scene = pm.Scene(**BIMIX, shear="uniform", outputs=[0.0, 1.0, 2.0])
    explicit = pm.solve(scene, "tvd-ssprk3", cfl=0.2)
    implicit = pm.solve(scene, "cvode-gmres", rtol=1e-8, atol=1e-10)  # and its preconditioner
    assert np.max(np.abs(explicit.phi[-1] - explicit.phi[0])) > 0.1  # it segregates
    np.testing.assert_allclose(implicit.phi, explicit.phi, atol=2e-3)
    bagnold = pm.solve(scene.replace(shear="bagnold"), "tvd-ssprk3", cfl=0.2)
    assert np.max(np.abs(bagnold.phi[-1] - explicit.phi[-1])) > 1e-2  # the profile changes phi


def test_dae_form_follows_the_profile():
    """ida's DAE (face means as unknowns) has the ODE's tendency at its consistent state."""
    from polyseg_mol.linalg._dae import DAEForm

    scene = pm.Scene(**{**BIMIX, "mixture": "layered", "fractions": None}, shear="uniform",
                     layers=[{"top": 0.5, "fractions": [0.0, 1.0]}, {"top": 1.0, "fractions": [1.0, 0.0]}])
    model, phi = pm.Model.from_scene(scene), initial_phi(scene)
    dae = DAEForm(model)
    y0, yp0 = dae.initial_state(phi)
    ode = model.tendency(phi, np).reshape(-1)
    assert np.max(np.abs(ode)) > 0.1
    np.testing.assert_allclose(yp0[: model.n_unknowns], ode, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(dae.residual(y0, yp0, np), 0.0, atol=1e-13)


def test_command_line_and_netcdf_carry_the_profile(tmp_path, capsys):
    out = tmp_path / "r.nc"
    assert main(["run", "fig4a", "--set", "physics.shear=uniform", "--set", "time.t_end=0.5",
                 "--set", "time.outputs=[0.0, 0.5]", "--out", str(out), "-q"]) == 0
    with xr.open_dataset(out) as ds:
        assert ds.attrs["shear"] == "uniform"
        assert 'shear = "uniform"' in ds.attrs["scene_toml"]
        np.testing.assert_allclose(ds["shear_rate"].values, 1.0)


@dataclass(frozen=True)
class Tapered(ShearProfile):
    """A profile defined here alone: ``gammadot / K = 1 - z / 2``, whatever the mean size."""

    name = "test-tapered"

    def face_table(self, z):
        return 1.0 - 0.5 * z

    def scaled_factor(self, scale, table, sbar, xp):
        return (scale * table)[:, None]

    def largest_factor(self, table, s_min):
        return float(table.max(initial=0.0))

    def continuous_factor(self, z, sbar, xp):
        return 1.0 - 0.5 * z

    def factor_and_slope(self, z, sbar):
        return 1.0 - 0.5 * z, 0.0

    def shear_rate(self, z, sbar):
        return np.broadcast_to(1.0 - 0.5 * z, sbar.shape).copy()

    def downslope_velocity(self, faces, centres, sbar):
        return np.broadcast_to(centres - 0.25 * centres**2, sbar.shape).copy()


def test_profiles_are_a_registry_of_classes():
    assert PROFILES["bagnold"] is Bagnold and PROFILES["uniform"] is Uniform and PROFILES["test-tapered"] is Tapered
    assert shear_profile("uniform") == Uniform() and Uniform.constant and not Bagnold.constant
    with pytest.raises(ValueError, match=r"physics.shear: unknown shear profile 'linear'; choose one of bagnold, "
                                         r"uniform"):
        shear_profile("linear")
    with pytest.raises(ValueError, match="shear profile 'uniform' is registered already by "
                                         "polyseg_mol.model._shear.Uniform"):
        type("Other", (Uniform,), {"name": "uniform"})


def test_a_new_profile_is_one_class():
    """The scene accepts its name; the flux, the diagnostics and the exact steady state follow it."""
    scene = pm.Scene(**BIMIX, shear="test-tapered")
    model = pm.Model.from_scene(scene)
    phi = initial_phi(scene)
    (sa, sb), (pa, pb) = scene.sizes, scene.fractions
    sbar = pa * sa + pb * sb
    expected = scene.C * pa * pb * (sa - sb) / sbar * (1.0 - 0.5 * model.grid.faces[1:-1])
    np.testing.assert_allclose(model.segregation.flux(phi, np)[:, 0], expected, rtol=1e-14)
    np.testing.assert_allclose(model.shear_rate(phi), 1.0 - 0.5 * model.grid.centres, rtol=1e-15)
    # the fastest trace (s_b / s_a - 1 = 1) at the lowest interior face, where the factor is largest
    assert model.segregation.separated_rate() == pytest.approx(scene.C * (1.0 - 0.5 / scene.nz) * scene.nz)
    assert pm.Scene.from_dict(__import__("tomllib").loads(scene.to_toml())) == scene
    diffusive = scene.replace(C=0.3, D=0.05, nz=40, limiter="vanalbada")
    model = pm.Model.from_scene(diffusive)
    residual = lambda shear: np.mean(np.abs(model.tendency(  # noqa: E731
        exact.steady_state(diffusive.replace(shear=shear)).cell_averages(40), np)))
    assert residual("test-tapered") < 0.2 * min(residual("uniform"), residual("bagnold"))
