"""The positivity bounds of docs/integrators.md#invariants on a small sharp scene without diffusion.

Issue 19's layered-sharp scene (three sizes in four sharp layers, C = 1,
D = 0) on a coarse grid and a short time: at default settings the adaptive
methods dip below the "-250 atol" the docs once promised for every scene,
and ``nonnegative=True`` keeps phi within the bound the docs state for it.
"""

from __future__ import annotations

import pytest

import polyseg_mol as pm

#: docs/integrators.md: with nonnegative=True, phi >= -NONNEGATIVE_BOUND * max phi(0)
NONNEGATIVE_BOUND = 1e-11
#: and the mass and partition errors stay at most rtol (default 1e-6)
RTOL = 1e-6


@pytest.fixture(scope="module")
def sharp():
    layers = [{"top": 0.25, "fractions": [0, 0, 1]}, {"top": 0.5, "fractions": [0, 1, 0]},
              {"top": 0.75, "fractions": [1, 0, 0]}, {"top": 1.0, "fractions": [0, 0, 1]}]
    return pm.Scene(name="small-sharp", nz=10, sizes=(0.3, 0.6, 1.0), mixture="layered", layers=layers,
                    C=1.0, D=0.0, t_end=0.25)


def test_default_cvode_gmres_dips_below_250_atol_on_sharp_layers(sharp):
    """The case the docs now name: the default bound is not kept at sharp fronts without diffusion."""
    worst = pm.solve(sharp, "cvode-gmres", backend="numpy").invariants
    assert worst["min_phi_relative"] < -250 * 1e-12  # measured -5.0e-10
    assert worst["mass_error"] < 1e-13 and worst["partition_error"] < 1e-13  # exact w^T J v = 0


@pytest.mark.parametrize("method", ["cvode", "cvode-gmres"])
def test_nonnegative_keeps_phi_within_the_documented_bound(sharp, method):
    result = pm.solve(sharp, method, backend="numpy", nonnegative=True)
    worst = result.invariants
    assert worst["min_phi_relative"] >= -NONNEGATIVE_BOUND  # measured 0 (cvode), -8.4e-13 (cvode-gmres)
    assert float(result.phi.min()) >= -NONNEGATIVE_BOUND * float(result.phi[0].max())
    # the constraints' projection is not conservative: mass and partition to rtol, not round-off
    assert worst["mass_error"] <= RTOL and worst["partition_error"] <= RTOL
