"""Flux limiters: textbook formulas, Sweby's TVD region, purity, registry errors.

The reference limiters below are written independently of the package, as
scalar piecewise definitions (Sweby 1984, SIAM J. Numer. Anal. 21; LeVeque
2002, *Finite Volume Methods for Hyperbolic Problems*, section 6.12; Koren
1993; van Albada, van Leer & Roberts 1982), with the ratio of consecutive
gradients ``r = (phi_i - phi_{i-1}) / (phi_{i+1} - phi_i)``.
"""

from __future__ import annotations

import numpy as np
import pytest

from polyseg_mol import LIMITERS, SceneError
from polyseg_mol.model._limiters import get_limiter


def ref_upwind(r):
    return 0.0


def ref_minmod(r):
    if r <= 0:
        return 0.0
    return r if r < 1 else 1.0


def ref_superbee(r):
    if r <= 0:
        return 0.0
    if r <= 0.5:
        return 2.0 * r
    if r <= 1:
        return 1.0
    if r <= 2:
        return r
    return 2.0


def ref_vanleer(r):
    return 0.0 if r <= 0 else 2.0 * r / (1.0 + r)


def ref_mc(r):
    # min(2r, (1+r)/2, 2): 2r up to r = 1/3, the central slope up to r = 3, then 2.
    if r <= 0:
        return 0.0
    if r <= 1.0 / 3.0:
        return 2.0 * r
    if r <= 3:
        return 0.5 * (1.0 + r)
    return 2.0


def ref_koren(r):
    # min(2r, (1+2r)/3, 2): 2r up to r = 1/4, the kappa = 1/3 slope up to r = 5/2, then 2.
    if r <= 0:
        return 0.0
    if r <= 0.25:
        return 2.0 * r
    if r <= 2.5:
        return (1.0 + 2.0 * r) / 3.0
    return 2.0


def ref_vanalbada(r):
    return 0.0 if r <= 0 else (r * r + r) / (r * r + 1.0)


REFERENCE = {
    "superbee": ref_superbee,
    "minmod": ref_minmod,
    "vanleer": ref_vanleer,
    "mc": ref_mc,
    "koren": ref_koren,
    "vanalbada": ref_vanalbada,
    "upwind": ref_upwind,
}
SYMMETRIC = ("superbee", "minmod", "vanleer", "mc", "vanalbada", "upwind")  # psi(r)/r = psi(1/r)

# Dense grid with negatives, the kinks of every limiter, tiny and large |r| up to
# the operators' clip R_CLIP = 1e12.
_KINKS = [0.0, 0.25, 1.0 / 3.0, 0.5, 1.0, 2.0, 2.5, 3.0, -1.0, -0.5]
_LOGS = np.logspace(-12, 12, 241)
R = np.unique(np.concatenate([np.linspace(-5.0, 10.0, 15001), _LOGS, -_LOGS, _KINKS]))


@pytest.fixture(scope="module", params=sorted(REFERENCE))
def name(request):
    return request.param


def test_registry_holds_the_textbook_limiters():
    assert set(REFERENCE) <= set(LIMITERS)
    for key in LIMITERS:
        assert get_limiter(key) is LIMITERS[key]


def test_matches_textbook_formula(name):
    psi = np.asarray(LIMITERS[name](R, np), dtype=float)
    ref = np.array([REFERENCE[name](float(r)) for r in R])
    assert psi.shape == R.shape
    np.testing.assert_allclose(psi, ref, rtol=1e-14, atol=1e-15, err_msg=name)


def test_lies_in_sweby_tvd_region(name):
    psi = np.asarray(LIMITERS[name](R, np), dtype=float)
    assert np.all(np.isfinite(psi))
    neg = R <= 0
    assert np.all(psi[neg] == 0.0), f"{name}: psi(r <= 0) must be 0"
    pos = ~neg
    slack = 4 * np.finfo(float).eps
    assert np.all(psi[pos] >= 0.0)
    assert np.all(psi[pos] <= np.minimum(2.0 * R[pos], 2.0) * (1 + slack)), name


def test_second_order_point(name):
    psi1 = float(LIMITERS[name](np.array([1.0]), np)[0])
    assert psi1 == (0.0 if name == "upwind" else 1.0)


@pytest.mark.parametrize("symmetric", sorted(SYMMETRIC))
def test_symmetry_of_symmetric_limiters(symmetric):
    """``psi(r) / r = psi(1 / r)`` for every limiter but Koren (third order, one-sided)."""
    name = symmetric
    r = _LOGS
    lhs = np.asarray(LIMITERS[name](r, np)) / r
    rhs = np.asarray(LIMITERS[name](1.0 / r, np))
    np.testing.assert_allclose(lhs, rhs, rtol=1e-12, atol=1e-300, err_msg=name)


def test_limiter_is_pure_and_elementwise(name):
    rng = np.random.default_rng(7)
    r = rng.normal(scale=3.0, size=(6, 5))
    keep = r.copy()
    psi = np.asarray(LIMITERS[name](r, np))
    assert np.array_equal(r, keep), "limiter wrote into its input"
    assert psi.shape == r.shape
    flat = np.asarray(LIMITERS[name](r.ravel(), np))
    assert np.array_equal(psi.ravel(), flat)


def test_unknown_limiter_names_field_and_choices():
    with pytest.raises(SceneError, match=r"^numerics\.limiter: .*'nope'") as info:
        get_limiter("nope")
    for key in LIMITERS:
        assert key in str(info.value)
