"""Scenes: validation messages that name the field, normalisation, TOML round trips."""

from __future__ import annotations

import re
import tomllib

import numpy as np
import pytest

import polyseg_mol as pm
from polyseg_mol import Layer, Scene, SceneError, builtin_scenes
from polyseg_mol.model._mixture import initial_phi

BI = {"sizes": [0.5, 1.0], "mixture": "fractions", "fractions": [0.5, 0.5], "D": 0.0}


def raises_naming(field, **kwargs):
    """Scene(**kwargs) must raise a one-line SceneError whose message starts with ``field``."""
    with pytest.raises(SceneError, match=rf"^{re.escape(field)}\b") as info:
        Scene(**kwargs)
    assert "\n" not in str(info.value)
    return str(info.value)


# -- bad input ---------------------------------------------------------------


def test_unknown_builtin_scene_lists_choices():
    with pytest.raises(SceneError, match="'no-such-scene'") as info:
        Scene.builtin("no-such-scene")
    for name in builtin_scenes():
        assert name in str(info.value)


@pytest.mark.parametrize("key", ["physics.X", "grid.nx", "colour"])
def test_unknown_override_key(key):
    with pytest.raises(SceneError, match=rf"^{re.escape(key)}: unknown"):
        Scene(**BI).override({key: 1})


def test_unknown_replace_field():
    with pytest.raises(SceneError, match=r"^gravity: unknown"):
        Scene(**BI).replace(gravity=9.81)


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ("[sizes]\nvalues = [0.5, 1.0]\n[physics]\nC = 1.0\nX = 2.0\n", "physics.X"),
        ("[sizes]\nvalues = [0.5, 1.0]\n[solver]\nmethod = 'tvd'\n", "solver.method"),
        ("colour = 'red'\n[sizes]\nvalues = [0.5, 1.0]\n", "colour"),
        ("[sizes]\nvalue = [0.5, 1.0]\n", "sizes.value"),
    ],
)
def test_unknown_key_in_toml(tmp_path, text, field):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(SceneError, match=rf"^{re.escape(field)}\b"):
        Scene.from_toml(path)


def test_override_dotted_and_plain_names():
    base = Scene(**BI)
    assert base.override({"physics.C": 0.5}).C == 0.5
    assert base.override({"nz": 12}).nz == 12
    assert base.override({"numerics.limiter": "minmod"}).limiter == "minmod"


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"limiter": "superbees"}, "numerics.limiter"),
        ({"flux": "upwinded"}, "numerics.flux"),
        ({"mixture": "gradient"}, "mixture.kind"),
        ({"nz": "ten"}, "grid.nz"),
        ({"nz": 2.5}, "grid.nz"),
        ({"nz": True}, "grid.nz"),
        ({"nz": 2}, "grid.nz"),
        ({"nz": -5}, "grid.nz"),
        ({"C": "x"}, "physics.C"),
        ({"C": -0.1}, "physics.C"),
        ({"C": float("nan")}, "physics.C"),
        ({"D": -1e-3}, "physics.D"),
        ({"D": float("inf")}, "physics.D"),
        ({"sizes": [0.5, 1.2]}, "sizes.values"),
        ({"sizes": [0.0, 0.5]}, "sizes.values"),
        ({"sizes": [-0.1, 0.5]}, "sizes.values"),
        ({"sizes": [1.0, 0.5]}, "sizes.values"),
        ({"sizes": [0.5, 0.5]}, "sizes.values"),
        ({"sizes": []}, "sizes.values"),
        ({"sizes": "0.5"}, "sizes.values"),
        ({"sizes": [0.5, "big"]}, "sizes.values"),
        ({"fractions": [0.3, 0.3]}, "mixture.fractions"),
        ({"fractions": [0.5, 0.3, 0.2]}, "mixture.fractions"),
        ({"fractions": [1.5, -0.5]}, "mixture.fractions"),
        ({"t_end": 0.0}, "time.t_end"),
        ({"t_end": -1.0}, "time.t_end"),
        ({"t_end": 2.0, "outputs": [0.0, 1.0, 3.0]}, "time.outputs"),
        ({"outputs": [0.0, 2.0, 1.0]}, "time.outputs"),
        ({"outputs": [-1.0, 2.0]}, "time.outputs"),
        ({"outputs": []}, "time.outputs"),
        ({"theta": 30.0}, "physics.mu_c"),
        ({"theta": 30.0, "mu_c": 0.3}, "physics.k"),
        ({"mu_c": 0.3, "k": 1.0}, "physics.theta"),
        ({"theta": 20.0, "mu_c": 0.5, "k": 1.0}, "physics.mu_c"),
        ({"theta": 95.0, "mu_c": 0.1, "k": 1.0}, "physics.theta"),
        ({"theta": 30.0, "mu_c": 0.1, "k": 0.0}, "physics.k"),
        ({"density": [1.0]}, "physics.density"),
        ({"density": [1.0, 2.0, 3.0]}, "physics.density"),
        ({"density": [1.0, 0.0]}, "physics.density"),
        ({"normalise": "yes"}, "mixture.normalise"),
        ({"name": 3}, "name"),
    ],
)
def test_bad_field_is_named(kwargs, field):
    raises_naming(field, **{**BI, **kwargs})


def test_tan_theta_must_exceed_mu_c_even_at_equality():
    # tan(45 deg) rounds to 0.9999999999999999 <= 1: rejected as no flow.
    raises_naming("physics.mu_c", **BI, theta=45.0, mu_c=1.0, k=1.0)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"s_min": 0.5, "s_max": 0.4, "ns": 5}, "sizes.s_min"),
        ({"s_min": 0.0, "s_max": 1.0, "ns": 5}, "sizes.s_min"),
        ({"s_min": 0.5, "s_max": 1.1, "ns": 5}, "sizes.s_min"),
        ({"s_min": 0.5, "s_max": 1.0, "ns": 0}, "sizes.ns"),
        ({"s_min": 0.5, "s_max": 1.0}, "sizes.values"),
        ({"sizes": [0.5, 1.0], "s_min": 0.5, "s_max": 1.0, "ns": 5}, "sizes.values"),
    ],
)
def test_bad_size_bins(kwargs, field):
    raises_naming(field, **kwargs)


@pytest.mark.parametrize(
    "layers",
    [
        [{"top": 0.5, "fractions": [0, 1]}],  # does not reach the surface
        [{"top": 0.6, "fractions": [0, 1]}, {"top": 0.4, "fractions": [1, 0]},
         {"top": 1.0, "fractions": [1, 0]}],  # tops not increasing
        [{"top": 1.0, "fractions": [0, 1], "s_range": [0.5, 1.0]}],  # both compositions
        [{"top": 1.0}],  # neither
        [{"top": 1.0, "fractions": [1.0]}],  # wrong length
        [{"top": 1.0, "fractions": [0.5, 0.5], "colour": "red"}],
        [{"top": 1.0, "s_range": [0.9, 0.6]}],
        [],
        "fines on top",
    ],
)
def test_bad_layers(layers):
    raises_naming("mixture.layers", sizes=[0.5, 1.0], mixture="layered", layers=layers)


def test_s_range_selecting_no_class():
    raises_naming("mixture.layers", s_min=0.5, s_max=1.0, ns=10, mixture="layered",
                  layers=[{"top": 1.0, "s_range": [0.1, 0.2]}])


def test_missing_composition_for_kind():
    raises_naming("mixture.fractions", sizes=[0.5, 1.0], mixture="fractions")
    raises_naming("mixture.layers", sizes=[0.5, 1.0], mixture="layered")
    raises_naming("mixture.phi", sizes=[0.5, 1.0], mixture="array")


def test_array_mixture_checks():
    nz = 4
    good = np.tile([0.25, 0.75], (nz, 1))
    assert np.array_equal(initial_phi(Scene(nz=nz, sizes=[0.5, 1.0], mixture="array", phi=good)), good)
    bad = good.copy()
    bad[2] = [-0.25, 1.25]  # sums to 1 but negative
    msg = raises_naming("mixture.phi", nz=nz, sizes=[0.5, 1.0], mixture="array", phi=bad)
    assert "non-negative" in msg
    raises_naming("mixture.phi", nz=nz, sizes=[0.5, 1.0], mixture="array", phi=good[:3])
    raises_naming("mixture.phi", nz=nz, sizes=[0.5, 1.0], mixture="array", phi=good * 2)
    nan = good.copy()
    nan[0, 0] = np.nan
    raises_naming("mixture.phi", nz=nz, sizes=[0.5, 1.0], mixture="array", phi=nan)
    raises_naming("mixture.phi", nz=nz, sizes=[0.5, 1.0], mixture="array", phi=np.zeros((nz, 2)),
                  normalise=True)


def test_normalise_accepts_and_normalises_fractions():
    raises_naming("mixture.fractions", sizes=[0.5, 1.0], mixture="fractions", fractions=[1.0, 3.0])
    scene = Scene(sizes=[0.5, 1.0], mixture="fractions", fractions=[1.0, 3.0], normalise=True, nz=5)
    phi = initial_phi(scene)
    np.testing.assert_allclose(phi, np.tile([0.25, 0.75], (5, 1)), rtol=0, atol=1e-15)
    # Bins: the fractions are volumes per class, phi is a density (phi * ds = fraction).
    bins = Scene(s_min=0.5, s_max=1.0, ns=4, mixture="fractions", fractions=[2, 2, 2, 2], normalise=True,
                 nz=3)
    np.testing.assert_allclose(initial_phi(bins) * 0.125, 0.25, rtol=1e-14)
    # Arrays too.
    arr = Scene(nz=3, sizes=[0.5, 1.0], mixture="array", phi=[[1, 1], [1, 3], [2, 0]], normalise=True)
    np.testing.assert_allclose(initial_phi(arr), [[0.5, 0.5], [0.25, 0.75], [1.0, 0.0]], atol=1e-15)


def test_unknown_method_is_a_value_error():
    with pytest.raises(ValueError, match=r"^method: unknown method 'rk4'") as info:
        pm.solve(Scene(**BI, t_end=0.1), method="rk4")
    for name in pm.METHODS:
        assert name in str(info.value)


@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        ({"cfl": 1.5}, "cfl"),
        ({"cfl": "big"}, "cfl"),
        ({"order": 2}, "order"),
        ({"rtol": 1e-6}, "rtol"),
        ({"steady_tol": -1.0}, "steady_tol"),
        ({"t_eval": [0.0, 0.2]}, "t_eval"),
        ({"t_eval": [0.05, 0.01]}, "t_eval"),
        ({"t_eval": []}, "t_eval"),
    ],
)
def test_bad_solve_arguments(kwargs, pattern):
    with pytest.raises(ValueError, match=pattern):
        pm.solve(Scene(**BI, t_end=0.1), **kwargs)


def test_scene_is_frozen():
    scene = Scene(**BI)
    with pytest.raises(AttributeError):
        scene.C = 3.0


# -- TOML round trip ---------------------------------------------------------


def _round_trip(scene, tmp_path):
    path = tmp_path / f"{scene.name}.toml"
    text = scene.to_toml(path)
    assert path.read_text() == text
    assert tomllib.loads(text) == scene.to_dict()
    back = Scene.from_toml(path)
    assert back == scene
    assert back.to_toml() == text
    return back


@pytest.mark.parametrize("name", builtin_scenes())
def test_builtin_round_trip(tmp_path, name):
    scene = Scene.builtin(name)
    assert scene.name == name
    _round_trip(scene, tmp_path)


def test_builtins_exist():
    assert {"paper-fig2", "fig4a", "fig4b"} <= set(builtin_scenes())


CUSTOM = [
    Scene(name="layered-dense-rheology", description='fines on top, "heavy" fines; ρ* = 2',
          sizes=[0.5, 1.0], mixture="layered",
          layers=[{"top": 0.5, "fractions": [0.0, 1.0]}, {"top": 1.0, "fractions": [1.0, 0.0]}],
          density=[2.0, 1.0], theta=28.0, mu_c=0.35, k=0.6, C=1, D=0.002, t_end=4,
          outputs=[0, 1, 2.5, 4], limiter="koren", flux="paper"),
    Scene(name="bins-s-range", s_min=0.4, s_max=1.0, ns=6, nz=7, mixture="layered",
          layers=[Layer(top=0.3, s_range=(0.4, 0.6)), Layer(top=1.0, s_range=(0.6, 1.0))],
          density=[1.0] * 6),
    Scene(name="array", nz=3, sizes=[0.3, 0.6, 0.9], mixture="array",
          phi=[[0.2, 0.3, 0.5], [1.0, 0.0, 0.0], [0.1, 0.1, 0.8]], D=0.0),
    Scene(name="normalised", sizes=[0.5, 1.0], mixture="fractions", fractions=[1.0, 1.0], normalise=True),
]


@pytest.mark.parametrize("scene", CUSTOM, ids=[s.name for s in CUSTOM])
def test_custom_round_trip(tmp_path, scene):
    back = _round_trip(scene, tmp_path)
    assert np.array_equal(initial_phi(back), initial_phi(scene))


def test_layers_are_normalised_to_layer_objects():
    scene = CUSTOM[0]
    assert all(isinstance(layer, Layer) for layer in scene.layers)
    assert scene.layers[0] == Layer(top=0.5, fractions=(0.0, 1.0))
    assert isinstance(scene.C, float) and isinstance(scene.outputs, tuple)


def test_replace_switches_between_bins_and_sizes():
    bins = Scene.builtin("paper-fig2")
    disc = bins.replace(sizes=[0.5, 1.0], outputs=None)
    assert (disc.s_min, disc.s_max, disc.ns) == (None, None, None)
    assert disc.n_sizes == 2
    again = disc.replace(ns=4, s_min=0.5, s_max=1.0)
    assert again.sizes is None and again.n_sizes == 4


def test_from_toml_missing_file(tmp_path):
    with pytest.raises(SceneError, match="does not exist"):
        Scene.from_toml(tmp_path / "nowhere.toml")


@pytest.mark.parametrize("text", ["[grid\nnz = 3\n", "nz = = 3\n", "[grid]\nnz = 3\nnz = 4\n"])
def test_from_toml_invalid(tmp_path, text):
    path = tmp_path / "broken.toml"
    path.write_text(text)
    with pytest.raises(SceneError, match="not valid TOML"):
        Scene.from_toml(path)


def test_from_toml_validates_values(tmp_path):
    path = tmp_path / "neg.toml"
    path.write_text("[sizes]\nvalues = [0.5, 1.0]\n[physics]\nD = -1.0\n")
    with pytest.raises(SceneError, match=r"^physics\.D\b"):
        Scene.from_toml(path)
