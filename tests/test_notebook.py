"""The notebook face: short text and HTML summaries of scenes and results.

``repr`` of a scene or a result is a few lines naming what it is (scene, method, grid, times,
invariants, statistics), never its arrays; ``_repr_html_`` is the same as a small HTML table.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import polyseg_mol as pm


@pytest.fixture(scope="module")
def run():
    """A tvd run of paper-fig2 on a coarse grid, with 51 output times."""
    return pm.solve(pm.Scene.builtin("paper-fig2").replace(nz=10, t_end=1.0, outputs=None), "tvd")


# -- text and HTML summaries ------------------------------------------------------------------------------------------
def test_scene_repr_is_a_few_lines_naming_the_problem():
    scene = pm.Scene.builtin("paper-fig2")
    text = repr(scene)
    lines = text.splitlines()
    assert 3 <= len(lines) <= 7 and lines[0] == "<Scene 'paper-fig2'" and text.endswith(">")
    for part in ("nz 20 x ns 10", "10 bins on [0.5, 1]", "mixture: uniform", "C 0.2, D 0.007, shear bagnold",
                 "t_end 25, 4 outputs (0, 2, 5, 25)", "limiter superbee"):
        assert part in text, part
    layered = pm.Scene(name="three", sizes=(0.3, 0.6, 1.0), mixture="layered",
                       layers=[{"top": 0.5, "fractions": [0, 0, 1]}, {"top": 1.0, "fractions": [1, 0, 0]}])
    assert "sizes 0.3, 0.6, 1" in repr(layered) and "layered (2 layers)" in repr(layered)


def test_scene_equality_and_hash_are_the_fields_still():
    a, b = pm.Scene.builtin("fig4a"), pm.Scene.builtin("fig4a")
    assert a == b and hash(a) == hash(b)
    assert a != a.replace(C=0.5) and a != a.replace(name="other")
    assert [f.name for f in dataclasses.fields(a) if f.compare] == [f.name for f in dataclasses.fields(a)]


def test_result_repr_is_short_and_names_the_run(run):
    text = repr(run)
    assert len(text) < 1000 and len(text.splitlines()) <= 7
    assert text.startswith("<Result 'paper-fig2' by tvd (numpy)")
    assert "nz 10 x ns 10" in text and "51 outputs (0, 0.02, 0.04, ..., 0.98, 1)" in text
    inv = run.invariants
    assert f"mass error {inv['mass_error']:.4g}" in text and f"min phi {inv['min_phi']:.4g}" in text
    assert f"{run.stats['steps']} steps" in text and f"{run.stats['rhs_evals']} rhs evals" in text
    assert "wall time" in text


def test_result_repr_stays_short_for_a_big_run(run):
    """Many outputs of a fine grid, a long name and many options: still under 1,000 characters."""
    scene = run.scene.replace(name="a-very-long-scene-name-" * 20, nz=200)
    nt = 501
    phi = np.broadcast_to(run.phi[0, :1, :], (nt, 200, 10))  # the uniform mixture, every cell and time
    big = pm.Result(scene=scene, model=pm.Model.from_scene(scene), method="tvd", t=np.linspace(0.0, 1.0, nt),
                    phi=phi, stats=dict(run.stats), options={f"option_{k}": list(range(50)) for k in range(20)})
    text = repr(big)
    assert len(text) < 1000 and "nz 200 x ns 10" in text and "501 outputs" in text
    assert "..." in text.splitlines()[0]  # the name is shortened


def test_html_reprs_are_tables_with_the_name_escaped(run):
    scene = run.scene.replace(name="a<b & 'c'")
    for obj in (scene, dataclasses.replace(run, scene=scene)):
        page = obj._repr_html_()
        assert page.startswith("<table") and page.endswith("</table>")
        assert "a&lt;b &amp; &#x27;c&#x27;" in page and "a<b" not in page
        assert page.count("<tr>") == len(obj._summary())
    assert "nz 10 x ns 10" in run._repr_html_() and "mass error" in run._repr_html_()
