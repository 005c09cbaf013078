"""The notebook face: short text and HTML summaries of scenes and results, and figures drawn where asked.

``repr`` of a scene or a result is a few lines naming what it is (scene, method, grid, times,
invariants, statistics), never its arrays; ``_repr_html_`` is the same as a small HTML table.
``plot_fig2`` returns its Figure and draws into the axes or (sub)figure it is given, and
``polyseg_mol.plotting`` is an attribute of the package that loads matplotlib only when used.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import numpy as np
import pytest
from matplotlib.collections import QuadMesh
from matplotlib.figure import Figure

import polyseg_mol as pm
from polyseg_mol.io import plotting
from polyseg_mol.io.plotting import plot_fig2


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


# -- figures ------------------------------------------------------------------------------------------------------
def test_plot_fig2_returns_a_new_figure_of_four_panels_and_a_colour_bar(run):
    fig = plot_fig2(run)
    assert isinstance(fig, Figure) and len(fig.axes) == 5
    assert any(isinstance(c, QuadMesh) for c in fig.axes[0].collections)
    assert [len(ax.lines) for ax in fig.axes[1:4]] == [4, 4, 4]  # t nearest 0, 0.08, 0.2 and 1 of the run
    assert len(fig.legends) == 1


def test_plot_fig2_draws_into_the_axes_or_subfigure_given(run):
    fig = Figure(layout="constrained")
    axes = fig.subplots(2, 2)  # any shape of four axes, read in order
    assert plot_fig2(run.to_xarray(), axes) is fig
    flat = axes.ravel()
    assert any(isinstance(c, QuadMesh) for c in flat[0].collections) and not flat[0].lines
    assert [len(ax.lines) for ax in flat[1:]] == [4, 4, 4] and flat[1].get_legend() is not None
    assert len(fig.axes) == 5  # the four given and the colour bar

    outer = Figure(layout="constrained")
    left, right = outer.subfigures(1, 2)
    right.subplots().plot([0, 1])
    assert plot_fig2(run, left, times=[0.0, 1.0]) is outer
    assert len(left.axes) == 5 and len(right.axes) == 1 and len(left.legends) == 1
    assert [len(ax.lines) for ax in left.axes[1:4]] == [2, 2, 2]


@pytest.mark.parametrize("bad, got", [("fig2.png", "got the path 'fig2.png'; to write a file, save_figure"),
                                      (3, "got 3")])
def test_plot_fig2_refuses_what_it_cannot_draw_into(run, bad, got):
    with pytest.raises(ValueError, match=rf"^ax: a matplotlib Figure or SubFigure, or a sequence of 4 Axes .*{got}"):
        plot_fig2(run, bad)
    with pytest.raises(ValueError, match="got one Axes"):
        plot_fig2(run, Figure().subplots())


def test_plotting_is_an_attribute_of_the_package_loaded_on_first_use():
    assert pm.plotting is plotting and pm.plotting.plot_fig2 is plot_fig2
    assert "plotting" in dir(pm)
    with pytest.raises(AttributeError, match="has no attribute 'plottin'"):
        pm.plottin  # noqa: B018
    probe = ("import sys, polyseg_mol as pm\nbefore = 'matplotlib' in sys.modules\n"
             "fig = pm.plotting.plot_fig2\nprint(before, 'matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "True"]
