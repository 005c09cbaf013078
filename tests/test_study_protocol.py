"""The protocol every study result follows: ``table``, ``to_dataset()``, ``plot(ax=None)``.

The studies are built here from small tables of the shape their functions
give, so that the protocol is checked without running them (test_convergence_study,
test_work_precision and test_stability run them).
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib
import numpy as np
import pandas as pd
import pytest
import xarray as xr
from matplotlib.figure import Figure

from polyseg_mol import io
from polyseg_mol.io.plotting import axes_for, save_figure
from polyseg_mol.studies import Convergence, StabilityMap, Study, WorkPrecision

matplotlib.use("Agg")


def convergence():
    table = pd.DataFrame({"nz": [10, 20, 40], "h": [0.1, 0.05, 0.025], "error": [4e-2, 1e-2, 2.5e-3],
                          "order": [math.nan, 2.0, 2.0], "gci": [math.nan] * 3, "asymptotic": [None, True, True]})
    return Convergence(table=table, refined="nz", quantity="phi", norm="l1", reference="rocking")


def work_precision():
    rows = [("tvd", "cfl", 0.4, "ok", 1e-3, 0.2), ("tvd", "cfl", 0.2, "ok", 5e-4, 0.4),
            ("cvode", "rtol", 1e-4, "ok", 1e-4, 0.1), ("cvode", "rtol", 1e-6, "solver_error", math.nan, math.nan)]
    table = pd.DataFrame(rows, columns=["method", "setting", "value", "status", "error", "wall_min"])
    return WorkPrecision(table=table, norm="max")


def stability_map():
    table = pd.DataFrame({"scene": ["a", "a", "b", "b"], "method": ["tvd", "cvode", "tvd", "cvode"],
                          "class": ["ok", "mass", "timeout", "ok"], "message": ["", "", "stopped", ""]})
    return StabilityMap(table=table)


STUDIES = {"convergence": convergence, "work_precision": work_precision, "stability": stability_map}


@pytest.mark.parametrize("name", STUDIES)
def test_a_study_has_a_table_a_dataset_and_a_figure(name):
    study = STUDIES[name]()
    assert isinstance(study, Study)
    assert isinstance(study.table, pd.DataFrame)
    ds = study.to_dataset()
    assert isinstance(ds, xr.Dataset) and set(ds.data_vars) == set(study.table.columns)
    assert ds.sizes["index"] == len(study.table)
    assert ds.attrs["source"] == f"polyseg_mol.studies.{type(study).__name__}"
    assert {k: ds.attrs[k] for k in study.attrs} == study.attrs
    fig = study.plot()
    assert isinstance(fig, Figure) and len(fig.axes) == 1


def test_the_figures_show_their_tables():
    ax = convergence().plot().axes[0]
    data, *slopes = ax.get_lines()
    np.testing.assert_array_equal(data.get_xdata(), [0.1, 0.05, 0.025])
    assert len(slopes) == 3 and ax.get_xlabel() == "nz" and ax.get_ylabel() == "error (rocking)"
    ax = work_precision().plot().axes[0]
    assert [line.get_label() for line in ax.get_lines()] == ["tvd", "cvode"]  # the failed point is left out
    np.testing.assert_array_equal(ax.get_lines()[1].get_ydata(), [1e-4])
    ax = stability_map().plot().axes[0]
    image = ax.get_images()[0].get_array()
    assert image.shape == (2, 2) and image[1, 0] == 7  # scene b, tvd: "timeout", the 8th class


@pytest.mark.parametrize("name", STUDIES)
def test_plot_draws_on_the_axes_given(name):
    fig, ax = axes_for()
    other = fig.add_subplot(2, 1, 2)
    assert STUDIES[name]().plot(ax=other) is fig
    assert other.has_data() and len(fig.axes) == 2
    with pytest.raises(ValueError, match=r"ax: a matplotlib Axes to draw on, got PosixPath\('f.png'\); to write "
                       r"a file, save_figure\(study.plot\(\), path\)"):
        STUDIES[name]().plot(Path("f.png"))


def test_a_study_goes_through_the_output_seam(tmp_path):
    study = convergence()
    io.save_together([(tmp_path / "c.nc", study.to_dataset(), "dataset"), (tmp_path / "c.csv", study.table, "table")])
    with xr.open_dataset(tmp_path / "c.nc") as ds:
        np.testing.assert_array_equal(ds["error"].values, study.table["error"].to_numpy())
        assert ds.attrs["refined"] == "nz"
    assert pd.read_csv(tmp_path / "c.csv")["nz"].tolist() == [10, 20, 40]
    assert save_figure(study.plot(), tmp_path / "c.png").read_bytes()[:4] == b"\x89PNG"
    with pytest.raises(ValueError, match="figure format 'xyz'"):
        save_figure(study.plot(), tmp_path / "c.xyz")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.csv", "c.nc", "c.png"]


@pytest.mark.parametrize("name", STUDIES)
def test_a_study_prints_its_settings_and_three_significant_figures(name):
    """pandas' display gave six decimals: an error of 4.2e-6 printed as 0.000004."""
    study = STUDIES[name]()
    study.table["measured"] = [4.2e-6, 0.1234567, 12.5, math.nan][: len(study.table)]
    shown = study.to_string()
    assert "4.2e-06" in shown and "0.123" in shown and "0.1234567" not in shown and "0.000004" not in shown
    title = "; ".join(f"{k}: {v}" for k, v in study.attrs.items())
    assert str(study) == repr(study) == f"{type(study).__name__} ({title})\n{shown}"
    page = study._repr_html_()
    assert page.startswith(f"<p>{type(study).__name__} (") and "<table" in page and "4.2e-06" in page


def test_a_number_prints_to_three_figures_and_a_count_in_full():
    from polyseg_mol.studies._protocol import format_number

    assert [format_number(v) for v in (4.2e-6, 0.123456, 1.98765, 12345.0, 3, math.nan)] == [
        "4.2e-06", "0.123", "1.99", "12345", "3", "nan"]


def test_study_outputs_name_their_methods_quantity_norm_and_reference(tmp_path):
    study = Convergence(table=convergence().table, refined="nz", quantity="phi", norm="l1", reference="rocking",
                        method="tvd")
    assert study.attrs == {"method": "tvd", "refined": "nz", "quantity": "phi", "norm": "l1", "reference": "rocking"}
    wp = WorkPrecision(table=work_precision().table, norm="max", reference="cvode at rtol 1e-11, atol 1e-14")
    assert wp.attrs == {"methods": "tvd, cvode", "quantity": "phi", "norm": "max",
                        "reference": "cvode at rtol 1e-11, atol 1e-14"}
    assert stability_map().attrs["methods"] == "tvd, cvode"
    io.save(tmp_path / "wp.nc", wp.to_dataset())  # what --out writes
    with xr.open_dataset(tmp_path / "wp.nc") as ds:
        assert {k: ds.attrs[k] for k in wp.attrs} == wp.attrs and ds.attrs["Conventions"] == "CF-1.10"


def test_a_study_without_a_figure_is_no_study():
    class Half(Study):
        table = pd.DataFrame()

    with pytest.raises(TypeError, match="abstract"):
        Half()
