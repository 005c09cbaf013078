"""Jacobian structure of the one RHS: stencil sparsity, bandwidth, colouring, exact values.

``_jacobian.structure`` derives the sparsity pattern from the stencil without
probing; here it is checked against the exact dense Jacobian (``jax.jacfwd``
of the compiled RHS) on random states.  ``ColouredJacobian`` (one batched JVP
per colour group) must reproduce that Jacobian and central finite differences
of the numpy RHS.  The separable Jacobian (face mean size frozen) used by the
``cvode-gmres`` preconditioner must decouple the sizes, the rest being a
low-rank correction per face.

The paper's Fig. 2 and Fig. 4(a) models are among the cases so that their
compiled functions are shared with the integrator tests.
"""

from __future__ import annotations

import zlib

import numpy as np
import pytest
import scipy.sparse as sp

from polyseg_mol import Model, Scene
from polyseg_mol.linalg._jacobian import ColouredJacobian, is_valid_colouring, structure
from polyseg_mol.model._jax import compiled, jax_modules

# name -> (scene, expected stencil radius, sizes coupled)
CASES = {
    "fig2-bins-D-superbee": (Scene.builtin("paper-fig2"), 2, True),
    "fig4a-two-D0-superbee": (Scene.builtin("fig4a"), 2, True),
    "four-D-upwind-paper-density": (
        Scene(nz=8, sizes=[0.2, 0.45, 0.7, 1.0], C=1.0, D=0.01, density=[1.0, 3.0, 0.5, 2.0],
              limiter="upwind", flux="paper"), 1, True),
    "bins3-D-vanalbada-density": (
        Scene(nz=10, s_min=0.4, s_max=1.0, ns=3, C=0.8, D=0.01, density=[1.0, 2.0, 0.8],
              limiter="vanalbada"), 2, True),
    "three-D-minmod-uniform-shear": (
        Scene(nz=8, sizes=[0.4, 0.7, 1.0], C=1.0, D=0.01, limiter="minmod", shear="uniform"), 2, True),
    "mono-D": (Scene(nz=8, sizes=[0.8], C=1.0, D=0.02), 1, False),
    "diffusion-only-three": (Scene(nz=8, sizes=[0.5, 0.75, 1.0], C=0.0, D=0.02), 1, False),
}
SMOOTH = "bins3-D-vanalbada-density"
SEPARABLE = ("fig2-bins-D-superbee", SMOOTH, "four-D-upwind-paper-density")
N_STATES = 3  # random states per model; the last has exact zeros (empty classes)
AD_TOL = 1e-12  # ColouredJacobian vs jax.jacfwd, relative to max |J| (floored at 1)
FD_TOL = 1e-6  # ColouredJacobian vs central differences, relative to max |J|
FD_STEP = 1e-6


@pytest.fixture(scope="module")
def case():
    """``case(name)`` -> (model, radius, coupled, dense_jacobian_fn), built once per module."""
    jax, _ = jax_modules()
    cache = {}

    def get(name):
        if name not in cache:
            scene, radius, coupled = CASES[name]
            model = Model.from_scene(scene)
            cache[name] = (model, radius, coupled, jax.jit(jax.jacfwd(compiled(model, "rhs"))))
        return cache[name]

    return get


def _states(model, random_state, name, n=N_STATES):
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    if model.ns == 1:  # one class: only phi = 1 is normalised; any positive state will do
        return [0.5 + rng.random((model.nz, 1)) for _ in range(n)]
    return [random_state(model, rng, sparse=0.3 if k == n - 1 else 0.0) for k in range(n)]


def _dense(jac_fn, phi):
    return np.asarray(jac_fn(phi.reshape(-1)))


def _cell_and_size(model, k):
    return k // model.ns, k % model.ns


@pytest.mark.parametrize("name", list(CASES))
def test_pattern_contains_every_nonzero_of_the_exact_jacobian(name, case, random_state):
    model, radius, coupled, jac_fn = case(name)
    st = structure(model)
    pattern = st.pattern.toarray()
    assert pattern.dtype == bool and pattern.shape == (model.n_unknowns,) * 2
    assert model.radius == radius and model.couples_sizes == coupled
    seen = np.zeros_like(pattern)
    for k, phi in enumerate(_states(model, random_state, name)):
        J = _dense(jac_fn, phi)
        nz = J != 0
        outside = nz & ~pattern
        assert not outside.any(), (
            f"state {k}: {outside.sum()} Jacobian entries outside the pattern, e.g. "
            f"(row, col) = {tuple(int(v) for v in np.argwhere(outside)[0])}")
        seen |= nz
    rows, cols = np.nonzero(seen)
    cr, sr = _cell_and_size(model, rows)
    cc, sc = _cell_and_size(model, cols)
    # The stencil radius is reached (not over-estimated) and sizes couple exactly when claimed.
    assert np.max(np.abs(cr - cc)) == radius
    assert np.any(sr != sc) == coupled
    assert seen.sum() > 0


@pytest.mark.parametrize("name", list(CASES))
def test_bandwidth_is_that_of_the_pattern(name, case):
    model, radius, coupled, _ = case(name)
    st = structure(model)
    coo = st.pattern.tocoo()
    assert st.lband == np.max(coo.row - coo.col)
    assert st.uband == np.max(coo.col - coo.row)
    ns = model.ns
    if coupled and radius == 2:  # limited segregating model
        assert st.lband == st.uband == 3 * ns - 1
    else:
        assert st.lband == st.uband == radius * ns + (ns - 1 if coupled else 0)
    # and the pattern is the full band of the stencil: all sizes of cells within the radius
    rows, cols = coo.row, coo.col
    assert np.all(np.abs(rows // ns - cols // ns) <= radius)
    expected_per_row_interior = (2 * radius + 1) * (ns if coupled else 1)
    counts = np.bincount(rows, minlength=model.n_unknowns).reshape(model.nz, ns)
    assert np.all(counts[radius:model.nz - radius] == expected_per_row_interior)


@pytest.mark.parametrize("name", list(CASES))
def test_colouring_is_valid(name, case):
    model, radius, coupled, _ = case(name)
    st = structure(model)
    assert is_valid_colouring(st.pattern, st.colours)
    expected = (2 * radius + 1) * (model.ns if coupled else 1)
    assert st.n_colours == expected
    assert st.colours.shape == (model.n_unknowns,)
    assert st.colours.min() == 0 and st.colours.max() == st.n_colours - 1
    assert np.unique(st.colours).size == st.n_colours  # every colour used (nz >= 2r + 1)
    # independent check: no two columns of one colour share a row of the pattern
    p = st.pattern.toarray().astype(int)
    for c in range(st.n_colours):
        assert p[:, st.colours == c].sum(axis=1).max() <= 1
    # and the check rejects a colouring that is not valid
    if model.n_unknowns > 1:
        assert not is_valid_colouring(st.pattern, np.zeros(model.n_unknowns, dtype=int))


def test_colouring_check_detects_a_clash():
    pattern = sp.csc_matrix(np.array([[1, 1, 0], [0, 1, 1], [0, 0, 1]], dtype=bool))
    assert is_valid_colouring(pattern, np.array([0, 1, 0]))  # columns 0 and 2 share no row
    assert not is_valid_colouring(pattern, np.array([0, 0, 1]))  # columns 0 and 1 share row 0


@pytest.mark.parametrize("name", list(CASES))
def test_coloured_jacobian_matches_jacfwd(name, case, random_state):
    model, _, _, jac_fn = case(name)
    cj = ColouredJacobian(model)
    assert cj.n_colours == structure(model).n_colours
    for k, phi in enumerate(_states(model, random_state, name)):
        y = phi.reshape(-1)
        J = _dense(jac_fn, phi)
        M = cj.csc(y)
        assert sp.issparse(M) and M.shape == J.shape
        assert M.nnz == structure(model).nnz
        data = cj.csc_data(y)
        np.testing.assert_array_equal(data, M.data)
        scale = max(1.0, float(np.max(np.abs(J))))
        err = float(np.max(np.abs(M.toarray() - J))) / scale
        assert err <= AD_TOL, f"state {k}: coloured Jacobian differs from jacfwd by {err:.3g}"
        assert np.max(np.abs(J)) > 0
    assert cj.n_evals == 2 * N_STATES


def _smooth_state(model, rng, random_state, min_gap=1e-3):
    """A random state whose consecutive differences stay away from 0 (the limiter's kink)."""
    for _ in range(1000):
        phi = random_state(model, rng)
        if np.min(np.abs(np.diff(phi, axis=0))) > min_gap:
            return phi
    raise AssertionError("no smooth random state found")


def test_coloured_jacobian_matches_finite_differences(case, random_state):
    """Van Albada is smooth for r > 0: central differences of the numpy RHS agree to ~1e-6."""
    model, _, _, _ = case(SMOOTH)
    assert model.segregation.limiter == "vanalbada" and model.density is not None
    rng = np.random.default_rng(11)
    cj = ColouredJacobian(model)
    shape = (model.nz, model.ns)
    f = lambda y: model.tendency(y.reshape(shape), np).reshape(-1)  # noqa: E731
    for _ in range(2):
        y = _smooth_state(model, rng, random_state).reshape(-1)
        n = y.size
        fd = np.empty((n, n))
        for k in range(n):
            e = np.zeros(n)
            e[k] = FD_STEP
            fd[:, k] = (f(y + e) - f(y - e)) / (2 * FD_STEP)
        J = cj.csc(y).toarray()
        scale = float(np.max(np.abs(J)))
        err = float(np.max(np.abs(J - fd))) / scale
        assert err <= FD_TOL, f"coloured Jacobian differs from central differences by {err:.3g}"
        # the differences themselves resolve the structure: nothing outside the pattern
        assert np.all(np.abs(fd[~structure(model).pattern.toarray()]) <= 1e-9 * scale)


@pytest.fixture(scope="module")
def separable(case):
    """``separable(name, phi)`` -> (J, J_sep) dense, from the compiled batched JVPs."""
    _, jnp = jax_modules()

    def get(name, phi):
        model, _, _, jac_fn = case(name)
        eye = jnp.eye(model.n_unknowns)
        J_sep = np.asarray(compiled(model, "jvp_batch_decoupled")(phi.reshape(-1), eye))
        return model, _dense(jac_fn, phi), J_sep

    return get


@pytest.mark.parametrize("name", SEPARABLE)
def test_separable_jacobian_is_block_diagonal_in_sizes(name, separable, random_state):
    for k, phi in enumerate(_states(_model_of(name), random_state, name, n=2)):
        model, J, J_sep = separable(name, phi)
        n = model.n_unknowns
        size = np.arange(n) % model.ns
        cross = size[:, None] != size[None, :]
        assert np.all(J_sep[cross] == 0), f"state {k}: the separable Jacobian couples sizes"
        assert np.any(J[cross] != 0)  # while the full one does
        # the separable part lies inside the same stencil and is not trivial
        assert not np.any((J_sep != 0) & ~structure(model).pattern.toarray())
        assert np.max(np.abs(J_sep)) > 0.1 * np.max(np.abs(J))


def _model_of(name):
    return Model.from_scene(CASES[name][0])


@pytest.mark.parametrize("name", SEPARABLE)
def test_coupling_is_low_rank_per_face(name, separable, random_state):
    """``J - J_sep`` is the face-mean coupling: rank <= 1 per face (2 with unequal densities).

    The RHS is ``-(F_{i+1/2} - F_{i-1/2}) / dz`` with no wall flux, so the face-flux
    Jacobians are ``-dz`` times the cumulative sums of RHS rows over the cells below.
    """
    model = _model_of(name)
    max_rank = 1 if model.density is None else 2
    for phi in _states(model, random_state, name, n=2)[:1]:
        _, J, J_sep = separable(name, phi)
        diff = (J - J_sep).reshape(model.nz, model.ns, -1)
        dF = -model.grid.dz * np.cumsum(diff, axis=0)[:-1]  # (nz - 1 faces, ns, N)
        # the top wall carries no flux: the full sum over cells vanishes
        assert np.max(np.abs(np.cumsum(diff, axis=0)[-1])) <= 1e-12 * max(1.0, np.max(np.abs(J)))
        ranks = []
        for face in dF:
            sv = np.linalg.svd(face, compute_uv=False)
            ranks.append(int(np.sum(sv > 1e-10 * max(sv[0], 1e-300))))
        assert max(ranks) <= max_rank, f"coupling ranks per face {ranks}"
        assert max(ranks) >= 1  # and there is a coupling
