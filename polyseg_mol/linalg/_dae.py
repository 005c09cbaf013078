"""The DAE form of the model: the face means of its size-coupling terms as algebraic unknowns.

A size-coupling term that declares :attr:`~polyseg_mol.model._term.Term.carries_means`
couples the sizes only through face means ``m_qf = sum_j w_j p_qj a_fj / A_f``
of per-class properties ``p_q`` (its :meth:`mean_properties`: for segregation
``s``, and ``rho*`` with a density term, giving ``sbar_f`` and ``rhobar_f``).
Carrying each mean as an algebraic unknown ``sigma_qf`` makes the residual

    F_phi = phi' - L(phi, sigma)                        (N rows)
    g_qf  = sigma_qf A_f(phi) - sum_j w_j p_qj a_fj(phi)  (one row per face and mean)

where ``L`` with the means given is size-separable, and ``a_fj`` is the
face value of class ``j`` (means of the faces, ``A_f = sum_j w_j a_fj``) or
the average of the two cells (means of the cells, ``A_f = 1``).  The Jacobian
then has O(N) non-zeros: each ``F_phi`` row reads ``2r + 1`` values of its own
class and two faces; each ``g`` row reads the ``2r`` cells of its stencil.
Its values come from ``2r + 1`` coloured JVPs for the classes plus two per
mean, whatever the number of sizes.
"""

from __future__ import annotations

import copy
import functools

import numpy as np

from ..model._operators import divergence
from ..model._terms import TINY_FACE_MASS

LU_FILL_CJ = 10.0  # the cj of the Jacobian whose LU fill is measured (IDA's cj is about 1/h)


def dae_form(model) -> DAEForm:
    """The :class:`DAEForm` of ``model``, built once per model; its jitted functions are
    compiled once per skeleton (:attr:`~polyseg_mol.model._model.Model.shape_programs`)."""
    return model.programs.get("dae", lambda: DAEForm(model))


def unsupported(model) -> str | None:
    """Why ``model`` has no DAE form, or None: it needs a size-coupling term, and every one must carry
    its face means (:attr:`~polyseg_mol.model._term.Term.carries_means`)."""
    coupling = [t for t in model.terms if t.couples_sizes]
    if not coupling:
        return ("the DAE form carries the face means of the size-coupling terms, and this model has none "
                "(no segregation term: one size class of one density, or C = 0); use cvode")
    refused = [t.name for t in coupling if not t.carries_means]
    if refused:
        return (f"the DAE form carries the face means of the size-coupling terms, and "
                f"{', '.join(map(repr, refused))} declares none (Term.carries_means is false); use cvode")
    return None


class DAEForm:
    """Residual, consistent initial values and sparse exact Jacobian of the DAE.

    The face means are those the model's size-coupling terms declare, in
    the order of the terms; every other term is size-separable and enters
    ``L`` as it is.
    """

    def __init__(self, model):
        from ..model._jax import jax_modules

        self.jax, self.jnp = jax_modules()
        problem = unsupported(model)
        if problem:
            raise ValueError(problem)
        self.model = model
        self._set_terms(model)
        self.nz, self.ns = model.nz, model.ns
        self.nf = self.nz - 1
        self.n_phi = model.n_unknowns
        self.n_means = sum(t.n_means for t in self.coupling)
        self.n = self.n_phi + self.n_means * self.nf
        self.r = model.radius
        self.period = 2 * self.r + 1
        self._build_functions()
        self._build_pattern()
        self._lu_fill = None

    def _set_terms(self, model):
        self.coupling = tuple(t for t in model.terms if t.couples_sizes)
        self.separable = tuple(t for t in model.terms if not t.couples_sizes)

    # -- the residual --------------------------------------------------------
    def split(self, y, xp):
        """``(phi, means)``: the state and, per coupling term, the tuple of its face means."""
        phi = xp.reshape(y[: self.n_phi], (self.nz, self.ns))
        means, start = [], self.n_phi
        for term in self.coupling:
            means.append(tuple(y[start + q * self.nf: start + (q + 1) * self.nf] for q in range(term.n_means)))
            start += term.n_means * self.nf
        return phi, means

    def compositions(self, phi, xp):
        """Per coupling term, ``(phi_f, cell_means)`` of :meth:`~Term.split_composition`."""
        return [term.split_composition(phi, xp) for term in self.coupling]

    def tendency(self, phi, means, xp, faces=None):
        """``L(phi, means)``: the RHS with the face means given."""
        if faces is None:
            faces = [phi_f for phi_f, _ in self.compositions(phi, xp)]
        fluxes = [term.flux_given_means(phi_f, m, xp) for term, phi_f, m in zip(self.coupling, faces, means,
                                                                                 strict=True)]
        flux = sum(fluxes[1:], fluxes[0])
        for term in self.separable:
            flux = flux + term.flux(phi, xp)
        return divergence(flux, self.model.grid.dz, xp)

    def mean_residual(self, phi, means, xp, compositions=None):
        w = self.model.sizes.w
        res = []
        for term, (phi_f, cell), given in zip(self.coupling, compositions or self.compositions(phi, xp), means,
                                              strict=True):
            if term.means_of_faces:
                mass = phi_f @ w
                ok = mass > TINY_FACE_MASS
                res += [xp.where(ok, m * mass - phi_f @ (w * p), m - c)
                        for m, p, c in zip(given, term.mean_properties, cell, strict=True)]
            else:
                res += [m - c for m, c in zip(given, cell, strict=True)]
        return res

    def residual(self, y, yp, xp):
        phi, means = self.split(y, xp)
        compositions = self.compositions(phi, xp)
        dphi = yp[: self.n_phi] - self.tendency(phi, means, xp, [f for f, _ in compositions]).reshape(-1)
        return xp.concatenate([dphi, *self.mean_residual(phi, means, xp, compositions)])

    def initial_state(self, phi0):
        """``(y0, yp0)`` consistent with ``phi0``: exact face means and ``phi' = L``."""
        states = [term.face_means(phi0, np) for term in self.coupling]
        means = [m for _, m in states]
        y0 = np.concatenate([phi0.reshape(-1), *(q for m in means for q in m)])
        yp0 = np.zeros_like(y0)
        yp0[: self.n_phi] = self.tendency(phi0, means, np, [f for f, _ in states]).reshape(-1)
        return y0, yp0

    # -- compiled pieces -----------------------------------------------------
    def _build_functions(self):
        from ..model._jax import device_parameters

        jnp = self.jnp
        shared = self.model.shape_programs.get("dae", self._shared_functions)
        p = device_parameters(self.model)
        self.residual_jit, self._batched, self._face_mass = (functools.partial(f, p) for f in shared)
        seeds = np.zeros((self.n, self.period + 2 * self.n_means))
        cell = np.repeat(np.arange(self.nz), self.ns)
        seeds[np.arange(self.n_phi), cell % self.period] = 1.0
        faces = np.arange(self.nf)
        for q in range(self.n_means):
            seeds[self.n_phi + q * self.nf + faces, self.period + 2 * q + faces % 2] = 1.0
        self._seeds = jnp.asarray(seeds)

    def _bound(self, p) -> DAEForm:
        """This form on the model bound to the (traced) parameters ``p``."""
        view = copy.copy(self)
        view.model = self.model.bind(p, self.jnp)
        view._set_terms(view.model)
        return view

    def _shared_functions(self):
        """Residual, batched JVP of the separable part and face masses, jitted for the model's
        skeleton with the parameters as first argument."""
        jax, jnp = self.jax, self.jnp

        def separable(dae, y):
            phi, means = dae.split(y, jnp)
            faces = [phi_f for phi_f, _ in dae.compositions(phi, jnp)]
            return jnp.concatenate([dae.tendency(phi, means, jnp, faces).reshape(-1),
                                    *(phi_f.reshape(-1) for phi_f in faces)])

        def batched(p, y, V):
            dae = self._bound(p)
            return jax.vmap(lambda v: jax.jvp(lambda u: separable(dae, u), (y,), (v,))[1],
                            in_axes=1, out_axes=1)(V)

        def face_mass(p, y):
            dae = self._bound(p)
            phi, _ = dae.split(y, jnp)
            return jnp.stack([phi_f @ dae.model.sizes.w for phi_f, _ in dae.compositions(phi, jnp)])

        return (jax.jit(lambda p, y, yp: self._bound(p).residual(y, yp, jnp)), jax.jit(batched),
                jax.jit(face_mass))

    # -- sparsity ------------------------------------------------------------
    def _build_pattern(self):
        nz, ns, nf, N, r = self.nz, self.ns, self.nf, self.n_phi, self.r
        cell = np.repeat(np.arange(nz), ns)
        size = np.tile(np.arange(ns), nz)
        rows, cols, blocks = [], [], []

        def add(rr, cc, tag):
            rows.append(rr)
            cols.append(cc)
            blocks.append(tag)

        for d in range(-r, r + 1):  # dL/dphi, own class
            k = np.nonzero((cell + d >= 0) & (cell + d < nz))[0]
            add(k, (cell[k] + d) * ns + size[k], ("A", d))
        for q in range(self.n_means):  # dL/dmean at the faces below and above
            for side in (-1, 0):
                k = np.nonzero((cell + side >= 0) & (cell + side < nf))[0]
                add(k, N + q * nf + cell[k] + side, ("B", q, side))
        face = np.repeat(np.arange(nf), ns)
        fsize = np.tile(np.arange(ns), nf)
        for q in range(self.n_means):  # dg/dphi over the stencil, and dg/dmean
            for d in range(-r + 1, r + 1):
                src = face + d
                k = np.nonzero((src >= 0) & (src < nz))[0]
                add(N + q * nf + face[k], src[k] * ns + fsize[k], ("C", q, d))
            add(N + q * nf + np.arange(nf), N + q * nf + np.arange(nf), ("D", q))
        self._rows = np.concatenate(rows)
        self._cols = np.concatenate(cols)
        self._blocks = blocks
        import scipy.sparse as sp

        pattern = sp.csc_matrix((np.arange(1, self._rows.size + 1), (self._rows, self._cols)),
                                shape=(self.n, self.n))
        pattern.sort_indices()
        if pattern.nnz != self._rows.size:
            raise AssertionError("duplicate entries in the DAE sparsity pattern")
        self._to_csc = pattern.data - 1  # CSC slot -> entry of the fixed enumeration
        self.pattern = sp.csc_matrix((np.ones(pattern.nnz, dtype=bool), pattern.indices, pattern.indptr),
                                     shape=(self.n, self.n))

    @property
    def nnz(self) -> int:
        return self._rows.size

    def lu_fill(self, y, cj: float = LU_FILL_CJ) -> float:
        """``nnz(L + U) / nnz(J)`` of a sparse LU of the Jacobian at ``y`` (scipy's SuperLU,
        COLAMD order, as SuperLU_MT orders it), computed once per form."""
        if self._lu_fill is None:
            import scipy.sparse as sp
            from scipy.sparse.linalg import splu

            p = self.pattern
            jac = sp.csc_matrix((self.jacobian_data(np.asarray(y, dtype=float), cj), p.indices, p.indptr),
                                shape=p.shape)
            lu = splu(jac, permc_spec="COLAMD")
            self._lu_fill = (lu.L.nnz + lu.U.nnz) / jac.nnz
        return self._lu_fill

    @property
    def n_jvps(self) -> int:
        """JVPs per Jacobian evaluation: ``2r + 1`` plus two per face mean."""
        return int(self._seeds.shape[1])

    def jacobian_data(self, y, cj) -> np.ndarray:
        """``dF/dy + cj dF/dy'`` at ``y`` in the CSC order of :attr:`pattern`."""
        m = self.model
        nz, ns, nf, N, P = self.nz, self.ns, self.nf, self.n_phi, self.period
        comp = np.asarray(self._batched(self.jnp.asarray(y), self._seeds))
        dL = comp[:N]  # dL/dseed (N, ncol); then d phi_f/dseed (nf*ns, ncol) of each coupling term
        means = [y[N + q * nf: N + (q + 1) * nf] for q in range(self.n_means)]
        w = m.sizes.w
        masses = None
        if any(term.means_of_faces for term in self.coupling):
            masses = np.asarray(self._face_mass(self.jnp.asarray(y)))
        props, dAs, oks, mass_of = [], [], [], []  # per mean
        for i, term in enumerate(self.coupling):
            if term.means_of_faces:
                mass = masses[i]
                ok = mass > TINY_FACE_MASS
            else:
                mass, ok = np.ones(nf), np.zeros(nf, dtype=bool)
            for prop in term.mean_properties:
                props.append(prop)
                dAs.append(comp[N + i * nf * ns: N + (i + 1) * nf * ns])
                oks.append(ok)
                mass_of.append(mass)
        cell = np.repeat(np.arange(nz), ns)
        face = np.repeat(np.arange(nf), ns)
        fsize = np.tile(np.arange(ns), nf)
        vals = []
        for tag in self._blocks:
            kind = tag[0]
            if kind == "A":
                d = tag[1]
                k = np.nonzero((cell + d >= 0) & (cell + d < nz))[0]
                v = -dL[k, (cell[k] + d) % P]
                vals.append(v + cj if d == 0 else v)
            elif kind == "B":
                q, side = tag[1], tag[2]
                k = np.nonzero((cell + side >= 0) & (cell + side < nf))[0]
                vals.append(-dL[k, P + 2 * q + (cell[k] + side) % 2])
            elif kind == "C":
                q, d = tag[1], tag[2]
                src = face + d
                k = np.nonzero((src >= 0) & (src < nz))[0]
                f, j = face[k], fsize[k]
                exact = w[j] * (means[q][f] - props[q][j]) * dAs[q][k, src[k] % P]
                averaged = np.where((d == 0) | (d == 1), -0.5 * w[j] * props[q][j], 0.0)
                vals.append(np.where(oks[q][f], exact, averaged))
            else:
                q = tag[1]
                vals.append(np.where(oks[q], mass_of[q], 1.0))
        return np.concatenate(vals)[self._to_csc]
