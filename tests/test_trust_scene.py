"""Scene input that used to be read wrongly or refused unclearly: the mixture kind, file encodings, sizes, keywords."""

from __future__ import annotations

import inspect
import re

import numpy as np
import pytest

import polyseg_mol as pm
from polyseg_mol import Scene, SceneError, builtin_scenes
from polyseg_mol.cli import main
from polyseg_mol.model._mixture import initial_phi, size_classes

BI = {"sizes": (0.5, 1.0), "D": 0.0, "nz": 6, "t_end": 0.5}
TWO_LAYERS = [{"top": 0.5, "fractions": [0.0, 1.0]}, {"top": 1.0, "fractions": [1.0, 0.0]}]


def fractions_of(scene):
    """Volume fraction of each class in each cell of the scene's initial state."""
    return initial_phi(scene) * size_classes(scene).w


# -- the mixture kind follows the one composition field given ----------------------------------------


def test_fractions_without_kind_start_the_run():
    scene = Scene(**BI, fractions=(0.2, 0.8))
    assert scene.mixture == "fractions"
    np.testing.assert_allclose(fractions_of(scene), [[0.2, 0.8]] * 6, rtol=0, atol=1e-15)


def test_toml_mixture_without_kind_reads_its_fractions(tmp_path):
    path = tmp_path / "bi.toml"
    path.write_text("[grid]\nnz = 6\n[sizes]\nvalues = [0.5, 1.0]\n[mixture]\nfractions = [0.2, 0.8]\n")
    scene = Scene.from_toml(path)
    assert scene.mixture == "fractions"
    np.testing.assert_allclose(fractions_of(scene)[0], [0.2, 0.8], rtol=0, atol=1e-15)


@pytest.mark.parametrize(("given", "kind"), [({"layers": TWO_LAYERS}, "layered"),
                                             ({"phi": [[0.5, 0.5]] * 6}, "array"), ({}, "uniform")])
def test_other_kinds_are_inferred(given, kind):
    assert Scene(**BI, **given).mixture == kind


@pytest.mark.parametrize(
    ("given", "says"),
    [({"mixture": "uniform", "fractions": (0.2, 0.8)}, "'uniform' reads no composition field"),
     ({"mixture": "layered", "layers": TWO_LAYERS, "fractions": (0.2, 0.8)}, "got also mixture.fractions"),
     ({"fractions": (0.2, 0.8), "layers": TWO_LAYERS}, "more than one composition field")],
)
def test_composition_field_the_kind_does_not_read_is_refused(given, says):
    with pytest.raises(SceneError, match=r"^mixture\.kind: ") as info:
        Scene(**BI, **given)
    assert says in str(info.value)


@pytest.mark.parametrize("kwargs", [{"fractions": (0.2, 0.8)}, {"layers": TWO_LAYERS}, {}])
def test_inferred_scene_round_trips_through_toml(tmp_path, kwargs):
    scene = Scene(**BI, **kwargs)
    path = tmp_path / "s.toml"
    scene.to_toml(path)
    assert Scene.from_toml(path) == scene
    assert Scene.from_dict(scene.to_dict()) == scene


def test_builtin_scenes_keep_their_mixtures():
    kinds = {name: Scene.builtin(name).mixture for name in builtin_scenes()}
    assert kinds == {"fig4a": "fractions", "fig4b": "fractions", "paper-fig2": "uniform"}
    assert Scene.builtin("fig4b").fractions == (0.2, 0.8)


def test_replace_lets_the_kind_follow_the_composition():
    fig2 = Scene.builtin("paper-fig2")
    assert fig2.override({"mixture.fractions": [0.1] * 10}).mixture == "fractions"
    fig4b = Scene.builtin("fig4b")
    assert fig4b.replace(mixture="uniform").fractions is None
    layered = fig4b.replace(layers=TWO_LAYERS)
    assert (layered.mixture, layered.fractions) == ("layered", None)
    assert fig4b.replace(fractions=(0.3, 0.7)).mixture == "fractions"


# -- scene files: encodings ----------------------------------------------------------------------------


def test_non_utf8_scene_file_names_file_and_byte(tmp_path, capsys):
    path = tmp_path / "latin1.toml"
    path.write_bytes("name = 'Mélange'\n".encode("latin-1"))
    with pytest.raises(SceneError, match=re.escape(str(path))) as info:
        Scene.from_toml(path)
    assert "not UTF-8" in str(info.value) and "byte offset 9" in str(info.value)
    assert main(["run", str(path), "--out", str(tmp_path / "o.nc")]) == 2
    err = capsys.readouterr().err
    assert "latin1.toml" in err and "byte offset 9" in err and "Traceback" not in err


def test_utf8_bom_is_skipped(tmp_path):
    text = Scene(**BI, fractions=(0.2, 0.8)).to_toml()
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + text.encode())
    assert Scene.from_toml(path) == Scene(**BI, fractions=(0.2, 0.8))


# -- messages --------------------------------------------------------------------------------------------


def test_known_section_not_a_table():
    with pytest.raises(SceneError, match=r"^grid: must be a table$"):
        Scene.from_dict({"grid": 5})
    with pytest.raises(SceneError, match=r"^colour: unknown top-level key"):
        Scene.from_dict({"colour": 5})


def test_t_eval_not_finite_is_named():
    with pytest.raises(SceneError, match=r"^t_eval: times must be finite numbers, got nan at index 1"):
        pm.solve(Scene(**BI), "tvd", t_eval=[0.0, float("nan")])


@pytest.mark.parametrize(("sizes", "field"), [({"s_min": 0.1, "s_max": 1.0, "ns": 10**6}, "grid.nz x sizes.ns"),
                                              ({"s_min": 0.1, "s_max": 1.0, "ns": 101}, "grid.nz x sizes.ns")])
def test_too_many_unknowns_refused_before_allocation(sizes, field):
    nz = 10**6 if sizes["ns"] == 10**6 else 10**5  # 1e12 unknowns (7.28 TiB a state), and just above 1e7
    with pytest.raises(SceneError, match=rf"^{re.escape(field)}: grid.nz = {nz} cells") as info:
        Scene(nz=nz, **sizes)
    assert f"{nz * sizes['ns']:.3g} unknowns" in str(info.value) and "at most 1e+07" in str(info.value)
    if sizes["ns"] == 10**6:
        assert "7.28 TiB" in str(info.value)


def test_unknown_keyword_lists_the_fields():
    for call in (lambda: Scene(values=(0.5, 1.0)), lambda: Scene("scene")):
        with pytest.raises(TypeError) as info:
            call()
        assert isinstance(info.value, SceneError)
        assert "valid fields are name, description, nz" in str(info.value) and "manufactured" in str(info.value)
    with pytest.raises(SceneError, match=r"^values: unknown scene field \(sizes.values is the field sizes\)"):
        Scene(values=(0.5, 1.0))
    assert list(inspect.signature(Scene).parameters)[:3] == ["name", "description", "nz"]  # help() still shows them
