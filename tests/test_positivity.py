"""Positivity: the bounds of docs/integrators.md#invariants, and the conservative correction behind
``nonnegative=True``.

Issue 19's layered-sharp scene (three sizes in four sharp layers, C = 1,
D = 0) on a coarse grid and a short time: at default settings the adaptive
methods dip below the "-250 atol" the docs once promised for every scene,
and ``nonnegative=True`` keeps ``phi >= -atol`` while each size's volume and
each cell's partition stay as the method keeps them without it.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import polyseg_mol as pm
from polyseg_mol.model._positivity import conservative_nonnegative
from polyseg_mol.studies import extreme_scenes

ATOL = 1e-12  # the default atol: docs/integrators.md, with nonnegative=True phi >= -atol


@pytest.fixture(scope="module")
def sharp():
    layers = [{"top": 0.25, "fractions": [0, 0, 1]}, {"top": 0.5, "fractions": [0, 1, 0]},
              {"top": 0.75, "fractions": [1, 0, 0]}, {"top": 1.0, "fractions": [0, 0, 1]}]
    return pm.Scene(name="small-sharp", nz=10, sizes=(0.3, 0.6, 1.0), mixture="layered", layers=layers,
                    C=1.0, D=0.0, t_end=0.25)


def test_default_cvode_gmres_dips_below_250_atol_on_sharp_layers(sharp):
    """The case the docs now name: the default bound is not kept at sharp fronts without diffusion."""
    worst = pm.solve(sharp, "cvode-gmres", backend="numpy").invariants
    assert worst["min_phi_relative"] < -250 * ATOL  # measured -5.0e-10
    assert worst["mass_error"] < 1e-13 and worst["partition_error"] < 1e-13  # exact w^T J v = 0


@pytest.mark.parametrize("method", ["cvode", "cvode-gmres"])
def test_nonnegative_keeps_phi_above_minus_atol(sharp, method):
    result = pm.solve(sharp, method, backend="numpy", nonnegative=True)
    assert result.stats["min_phi"] >= -ATOL  # measured 0 (cvode), -8.4e-13 (cvode-gmres)
    assert float(result.phi.min()) >= -ATOL


def test_nonnegative_keeps_mass_and_partition_to_round_off():
    """Sizes 0.01 and 1 without diffusion: SUNDIALS' inequality constraints, which ``nonnegative``
    used before, lost a mass error of 1.8e-6 and a partition error of 1.1e-5 here (cvode-gmres);
    the conservative correction keeps both to round-off, and phi above -atol."""
    scene = extreme_scenes()["sizes 0.01 and 1"]
    result = pm.solve(scene, "cvode-gmres", backend="numpy", nonnegative=True)
    worst = result.invariants
    assert worst["mass_error"] < 1e-13 and worst["partition_error"] < 1e-13  # measured 2.2e-15, 1.7e-14
    assert worst["min_phi"] >= -ATOL and result.stats["restarts"] >= 1  # measured -8.5e-13, 9 restarts


@settings(max_examples=60, deadline=None)
@given(phi=arrays(float, st.tuples(st.integers(2, 8), st.integers(2, 5)),
                  elements=st.floats(0.0, 1.0)),
       dents=st.lists(st.tuples(st.integers(0, 7), st.integers(0, 4), st.floats(1e-14, 1e-3)), max_size=6),
       w=st.sampled_from([None, "bins"]))
def test_correction_raises_negatives_and_keeps_both_invariants(phi, dents, w):
    """Random states with small negative dents: afterwards nothing is negative, each class's volume
    (column sum) and each cell's partition (weighted row sum) are unchanged to round-off, and no
    entry moved by more than the negative volume removed."""
    nz, ns = phi.shape
    weights = np.ones(ns) if w is None else np.linspace(0.5, 1.5, ns) / ns
    phi = phi + 0.05  # every class holds some volume in every cell
    for i, j, depth in dents:
        phi[i % (nz - 1), j % (ns - 1)] = -depth  # the last cell and class never: there is volume to pay with
    fixed, left = conservative_nonnegative(phi, weights)
    assert left == 0.0
    assert fixed.min() >= 0.0
    scale = np.abs(phi).sum()
    assert np.allclose(fixed.sum(axis=0), phi.sum(axis=0), rtol=0, atol=8 * np.finfo(float).eps * scale)
    assert np.allclose(fixed @ weights, phi @ weights, rtol=0, atol=8 * np.finfo(float).eps * scale)
    removed = -phi[phi < 0].sum()
    assert np.abs(fixed - phi).max() <= removed * (1 + 1e-12) * max(1.0, weights.max() / weights.min())


def test_correction_leaves_what_it_cannot_pay_for():
    """A cell holding nothing but the negative class cannot give volume back: that part is left and
    reported, and nothing else is made negative."""
    phi = np.array([[-1e-9, 0.0], [0.5, 0.5]])
    fixed, left = conservative_nonnegative(phi, np.ones(2))
    assert left == pytest.approx(1e-9) and fixed[0, 0] == -1e-9 and (fixed[1] == 0.5).all()
