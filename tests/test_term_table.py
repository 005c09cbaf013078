"""Terms from a table: a term defined in this file alone, switched on by a scene, runs everywhere.

``Drift`` moves class ``j`` with ``v_j = a (s_j - sbar)``: the fluxes
``w_j phi_j v_j`` sum to zero over the sizes at the face mean ``sbar_f`` of the
upwinded composition, so the partition of unity holds.  It is upwinded with
the package's limited reconstruction, declares its continuous flux (so a
manufactured solution can be made exact for it) and its face mean (so the
DAE form of ``ida`` carries it).  No package file names it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import pytest

import polyseg_mol as pm
from polyseg_mol import exact
from polyseg_mol.model._grid import Grid, SizeClasses
from polyseg_mol.model._jax import compiled
from polyseg_mol.model._limiters import get_limiter
from polyseg_mol.model._mixture import initial_phi
from polyseg_mol.model._operators import reconstruct
from polyseg_mol.model._term import TERMS, Term

TINY = 1e-300


@dataclass(frozen=True)
class Drift(Term):
    """``v_j = a (s_j - sbar_f)``, each class upwinded by the sign of its velocity at the cells' mean."""

    grid: Grid
    sizes: SizeClasses
    a: float
    limiter: str

    name = "test-drift"
    parameter_names = ("a",)
    manufactured = True
    carries_means = True
    couples_sizes = True
    linear = False
    n_means = 1
    means_of_faces = True

    @classmethod
    def from_physics(cls, physics, grid):
        params = physics.term_parameters(cls.name)
        if params is None:
            return None
        return cls(grid=grid, sizes=physics.sizes, a=params["a"], limiter=physics.limiter)

    @property
    def radius(self) -> int:
        return 1 if self.limiter == "upwind" else 2

    @property
    def reconstruction(self) -> str:
        return self.limiter

    @property
    def mean_properties(self):
        return (self.sizes.s,)

    def split_composition(self, phi, xp):
        s, w = self.sizes.s, self.sizes.w
        cells = phi @ (w * s)
        sbar_c = 0.5 * (cells[:-1] + cells[1:])
        minus, plus = reconstruct(phi, get_limiter(self.limiter), xp)
        rising = self.a * (s - sbar_c[:, None]) > 0
        return xp.where(rising, minus, plus), (sbar_c,)

    def flux_given_means(self, phi_f, means, xp):
        return phi_f * (self.a * (self.sizes.s - means[0][:, None]))

    def face_means(self, phi, xp):
        phi_f, (sbar_c,) = self.split_composition(phi, xp)
        w = self.sizes.w
        mass = phi_f @ w
        ok = mass > TINY
        return phi_f, (xp.where(ok, (phi_f @ (w * self.sizes.s)) / xp.where(ok, mass, 1.0), sbar_c),)

    def flux_and_rate(self, phi, xp):
        phi_f, means = self.face_means(phi, xp)
        v = self.a * (self.sizes.s - means[0][:, None])
        return phi_f * v, xp.max(xp.abs(v)) / self.grid.dz

    def separated_rate(self) -> float:
        s = np.asarray(self.sizes.s)
        return abs(self.a) * float(s.max() - s.min()) / self.grid.dz

    def decoupled_flux(self, phi, at, xp):
        _, means = self.face_means(at, xp)
        return self.flux_given_means(self.split_composition(phi, xp)[0], means, xp)

    def continuous_flux(self, phi, dphi_dz, z, xp):
        s, w = self.sizes.s, self.sizes.w
        return phi * (self.a * (s - (phi @ (w * s))[:, None]))

    def structure(self):
        return (self.name, self.limiter)

    def parameters(self):
        return {"a": np.float64(self.a)}

    def bind(self, values, sizes, xp):
        return dataclasses.replace(self, sizes=sizes, a=values["a"])


@dataclass(frozen=True)
class Opaque(Drift):
    """The same drift, declaring no continuous flux."""

    name = "test-opaque"
    manufactured = False

    def continuous_flux(self, phi, dphi_dz, z, xp):
        return Term.continuous_flux(self, phi, dphi_dz, z, xp)


@dataclass(frozen=True)
class Tangled(Drift):
    """The same drift, declaring that it does not couple the sizes through face means alone."""

    name = "test-tangled"
    carries_means = False


METHODS = {"tvd": {}, "tvd-ssprk3": {}, "cvode": {"rtol": 1e-8, "atol": 1e-10},
           "cvode-gmres": {"rtol": 1e-8, "atol": 1e-10}, "ida": {"rtol": 1e-8, "atol": 1e-10},
           "scipy-bdf": {"rtol": 1e-7, "atol": 1e-10}, "diffrax-kvaerno5": {"rtol": 1e-7, "atol": 1e-10}}


def drift_scene(**changes):
    fields = dict(sizes=(0.5, 1.0), mixture="fractions", fractions=(0.4, 0.6), C=0.5, D=0.01, nz=10,
                  t_end=0.3, outputs=[0.0, 0.15, 0.3], limiter="vanalbada", terms={"test-drift": {"a": 2.0}})
    return pm.Scene(**{**fields, **changes})


def manufactured_scene(nz, **changes):
    fields = dict(s_min=0.5, s_max=1.0, ns=3, C=0.5, D=0.2, manufactured="drift", t_end=0.5, outputs=[0.0, 0.5],
                  nz=nz, limiter="vanalbada", terms={"test-drift": {"a": 1.5}})
    return pm.Scene(**{**fields, **changes})


def test_the_term_is_registered_and_switched_on_by_the_scene_alone():
    assert TERMS["test-drift"] is Drift
    scene = drift_scene()
    model = pm.Model.from_scene(scene)
    assert [t.name for t in model.terms] == ["segregation", "diffusion", "test-drift"]
    assert model.term("test-drift").a == 2.0 and model.radius == 2
    assert [t.name for t in pm.Model.from_scene(drift_scene(terms={})).terms] == ["segregation", "diffusion"]
    text = scene.to_toml()
    assert '[physics.terms.test-drift]\na = 2.0' in text
    assert pm.Scene.from_dict(__import__("tomllib").loads(text)) == scene
    assert drift_scene(terms={"test-drift": {"a": 1.0}}) != scene


def test_models_differing_in_the_term_parameters_share_one_compiled_program():
    a, b = (pm.Model.from_scene(drift_scene(terms={"test-drift": {"a": value}})) for value in (2.0, -1.0))
    assert a != b and a.skeleton == b.skeleton
    fa, fb = compiled(a, "rhs"), compiled(b, "rhs")
    assert fa.func is fb.func  # one trace, each model on its own a
    y = initial_phi(drift_scene()).reshape(-1)
    for model, f in ((a, fa), (b, fb)):
        np.testing.assert_allclose(np.asarray(f(y)), model.flat_tendency(y), rtol=1e-12, atol=1e-13)
    assert np.max(np.abs(a.flat_tendency(y) - b.flat_tendency(y))) > 1e-3


def test_a_class_defined_again_under_its_name_replaces_itself_and_another_is_refused():
    namespace = {}
    exec(compile("class Drift(Base):\n    name = 'test-drift'\n", __file__, "exec"),
         {"Base": Drift, "__name__": __name__}, namespace)
    assert TERMS["test-drift"] is namespace["Drift"]  # a module imported again: its class replaces itself
    TERMS.add(Drift)  # the module's own class back (same module and name)
    with pytest.raises(ValueError, match="term 'test-drift' is registered already by .*Drift"):
        type("Other", (Drift,), {"name": "test-drift", "__module__": "elsewhere"})
    assert TERMS["test-drift"] is Drift


@pytest.mark.parametrize("terms, message", [
    ({"nonesuch": {"a": 1.0}}, r"physics.terms: unknown term 'nonesuch'; registered terms a scene can switch on: "
                               r".*test-drift"),
    ({"segregation": {}}, r"physics.terms: unknown term 'segregation'"),
    ({"test-drift": {"b": 1.0}}, r"physics.terms.test-drift: takes the parameters a, got b"),
    ({"test-drift": {"a": "fast"}}, r"physics.terms.test-drift.a: must be a finite number, got 'fast'"),
    ({"test-drift": 2.0}, r"physics.terms.test-drift: must be a table"),
    ("drift", r"physics.terms: must be a table of tables"),
])
def test_the_scene_slot_is_validated(terms, message):
    with pytest.raises(pm.SceneError, match=message):
        drift_scene(terms=terms)


@pytest.mark.parametrize("method", list(METHODS))
def test_every_method_runs_the_term_and_keeps_each_class_volume(method):
    result = pm.solve(drift_scene(), method, **METHODS[method])
    invariants = result.invariants
    assert invariants["mass_error"] < 1e-12  # each class's volume to round-off
    assert invariants["partition_error"] < 1e-8  # the fluxes sum to zero (implicit methods: to their tolerance)
    assert np.max(np.abs(result.phi[-1] - result.phi[0])) > 1e-3  # it moves
    if method != "tvd":
        reference = pm.solve(drift_scene(), "tvd-ssprk3", cfl=0.1)
        np.testing.assert_allclose(result.phi[-1], reference.phi[-1], atol=2e-3)


def test_the_drift_changes_the_run():
    with_drift = pm.solve(drift_scene(), "tvd-ssprk3")
    without = pm.solve(drift_scene(terms={}), "tvd-ssprk3")
    assert np.max(np.abs(with_drift.phi[-1] - without.phi[-1])) > 1e-2


def test_spatial_order_two_on_a_manufactured_solution_with_van_albada():
    """The source balances the drift's declared continuous flux (a wrong one would leave the error stalled).

    ``D = 0.2`` puts these grids in the asymptotic range (at smaller ``D`` the
    limited drift's error is still mixing orders two and three there)."""
    reference = exact.manufactured(manufactured_scene(16))
    errors = [exact.error(reference, pm.solve(manufactured_scene(nz), "cvode", rtol=1e-10, atol=1e-12)).max
              for nz in (16, 32, 64)]
    observed = np.log2(np.array(errors[:-1]) / errors[1:])
    assert np.all(np.abs(observed - 2.0) < 0.15), observed


def test_the_reference_refuses_a_run_without_the_term_or_with_other_parameters():
    reference = exact.manufactured(manufactured_scene(8))
    for changed in ({"terms": {}}, {"terms": {"test-drift": {"a": 1.0}}}):
        run = pm.solve(manufactured_scene(8, t_end=0.1, outputs=[0.0, 0.1], **changed), "tvd")
        with pytest.raises(ValueError, match="different problem from the reference .*extra terms"):
            exact.error(reference, run)


def test_a_term_without_a_continuous_flux_is_refused_by_the_manufactured_path():
    scene = manufactured_scene(8, terms={"test-opaque": {"a": 1.5}})
    message = r"verification.manufactured: the term 'test-opaque' declares no continuous flux"
    with pytest.raises(pm.SceneError, match=message):
        exact.manufactured(scene)
    with pytest.raises(pm.SceneError, match=message):
        pm.solve(scene, "tvd")
    assert pm.Model.from_scene(scene.replace(manufactured=None, mixture="uniform")).term("test-opaque")


def test_the_steady_state_refuses_a_term_it_does_not_cover():
    with pytest.raises(pm.SceneError, match=r"physics.terms: the exact steady state covers segregation and "
                                            r"diffusion only; the scene's model also has 'test-drift'"):
        exact.steady_state(drift_scene())


def test_ida_refuses_a_coupling_term_that_carries_no_face_means():
    with pytest.raises(ValueError, match=r"the DAE form carries the face means of the size-coupling terms, and "
                                         r"'test-tangled' declares none"):
        pm.solve(drift_scene(terms={"test-tangled": {"a": 2.0}}), "ida")
