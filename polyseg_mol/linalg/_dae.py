"""The DAE form of the model: face mean size (and density) as algebraic unknowns.

All coupling between sizes goes through the face means used by the
segregation velocity (``sbar_f``, and ``rhobar_f`` with a density term).
Carrying them as algebraic unknowns ``sigma_f`` (``tau_f``) makes the
residual

    F_phi = phi' - L(phi, sigma, tau)                 (N rows)
    g_f   = sigma_f A_f(phi) - sum_j w_j s_j a_fj(phi)  (one row per face)

where ``L`` with the means given is size-separable, and ``a_fj`` is the
face value of class ``j`` (``consistent`` flux, ``A_f = sum_j w_j a_fj``) or
the average of the two cells (``paper`` flux, ``A_f = 1``).  The Jacobian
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


class DAEForm:
    """Residual, consistent initial values and sparse exact Jacobian of the DAE.

    The face means are those of the model's size-coupling term (segregation);
    every other term is size-separable and enters ``L`` as it is.
    """

    def __init__(self, model):
        from ..model._jax import jax_modules

        self.jax, self.jnp = jax_modules()
        coupling = [t for t in model.terms if t.couples_sizes]
        if len(coupling) != 1:
            raise ValueError("the DAE form needs exactly one size-coupling term (segregation: "
                             f"C > 0 and several sizes or densities); this model has {len(coupling)}")
        self.model = model
        self.coupling = coupling[0]
        self.separable = tuple(t for t in model.terms if not t.couples_sizes)
        self.nz, self.ns = model.nz, model.ns
        self.nf = self.nz - 1
        self.n_phi = model.n_unknowns
        self.n_means = self.coupling.n_means
        self.n = self.n_phi + self.n_means * self.nf
        self.r = model.radius
        self.period = 2 * self.r + 1
        self._build_functions()
        self._build_pattern()
        self._lu_fill = None

    # -- the residual --------------------------------------------------------
    def split(self, y, xp):
        phi = xp.reshape(y[: self.n_phi], (self.nz, self.ns))
        sigma = y[self.n_phi: self.n_phi + self.nf]
        tau = y[self.n_phi + self.nf:] if self.n_means == 2 else None
        return phi, sigma, tau

    def tendency(self, phi, sigma, tau, xp, phi_f=None):
        """``L(phi, sigma, tau)``: the RHS with the face means given."""
        if phi_f is None:
            phi_f, _, _ = self.coupling.composition(phi, xp)
        flux = phi_f * self.coupling.velocity(sigma, tau, xp)
        for term in self.separable:
            flux = flux + term.flux(phi, xp)
        return divergence(flux, self.model.grid.dz, xp)

    def mean_residual(self, phi, sigma, tau, xp):
        seg = self.coupling
        phi_f, sbar_c, rhobar_c = seg.composition(phi, xp)
        w, s = self.model.sizes.w, self.model.sizes.s
        res = []
        if seg.flux_kind == "consistent":
            mass = phi_f @ w
            ok = mass > TINY_FACE_MASS
            res.append(xp.where(ok, sigma * mass - phi_f @ (w * s), sigma - sbar_c))
            if tau is not None:
                res.append(xp.where(ok, tau * mass - phi_f @ (w * seg.rho), tau - rhobar_c))
        else:
            res.append(sigma - sbar_c)
            if tau is not None:
                res.append(tau - rhobar_c)
        return res

    def residual(self, y, yp, xp):
        phi, sigma, tau = self.split(y, xp)
        dphi = yp[: self.n_phi] - self.tendency(phi, sigma, tau, xp).reshape(-1)
        return xp.concatenate([dphi, *self.mean_residual(phi, sigma, tau, xp)])

    def initial_state(self, phi0):
        """``(y0, yp0)`` consistent with ``phi0``: exact face means and ``phi' = L``."""
        phi_f, sbar_f, rhobar_f = self.coupling.face_state(phi0, np)
        parts = [phi0.reshape(-1), sbar_f] + ([rhobar_f] if self.n_means == 2 else [])
        y0 = np.concatenate(parts)
        tau = rhobar_f if self.n_means == 2 else None
        yp0 = np.zeros_like(y0)
        yp0[: self.n_phi] = self.tendency(phi0, sbar_f, tau, np, phi_f).reshape(-1)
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
        view.coupling = next(t for t in view.model.terms if t.couples_sizes)
        view.separable = tuple(t for t in view.model.terms if not t.couples_sizes)
        return view

    def _shared_functions(self):
        """Residual, batched JVP of the separable part and face mass, jitted for the model's
        skeleton with the parameters as first argument."""
        jax, jnp = self.jax, self.jnp

        def separable(dae, y):
            phi, sigma, tau = dae.split(y, jnp)
            phi_f, _, _ = dae.coupling.composition(phi, jnp)
            return jnp.concatenate([dae.tendency(phi, sigma, tau, jnp, phi_f).reshape(-1),
                                    phi_f.reshape(-1)])

        def batched(p, y, V):
            dae = self._bound(p)
            return jax.vmap(lambda v: jax.jvp(lambda u: separable(dae, u), (y,), (v,))[1],
                            in_axes=1, out_axes=1)(V)

        def face_mass(p, y):
            dae = self._bound(p)
            phi, _, _ = dae.split(y, jnp)
            phi_f, _, _ = dae.coupling.composition(phi, jnp)
            return phi_f @ dae.model.sizes.w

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
        m, seg = self.model, self.coupling
        nz, ns, nf, N, P = self.nz, self.ns, self.nf, self.n_phi, self.period
        comp = np.asarray(self._batched(self.jnp.asarray(y), self._seeds))
        dL, dA = comp[:N], comp[N:]  # dL/dseed (N, ncol); d phi_f/dseed (nf*ns, ncol)
        means = [y[N + q * nf: N + (q + 1) * nf] for q in range(self.n_means)]
        w, s = m.sizes.w, m.sizes.s
        props = [s] + ([seg.rho] if self.n_means == 2 else [])
        if seg.flux_kind == "consistent":
            mass = np.asarray(self._face_mass(self.jnp.asarray(y)))
            ok = mass > TINY_FACE_MASS
        else:
            mass, ok = np.ones(nf), np.zeros(nf, dtype=bool)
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
                exact = w[j] * (means[q][f] - props[q][j]) * dA[k, src[k] % P]
                averaged = np.where((d == 0) | (d == 1), -0.5 * w[j] * props[q][j], 0.0)
                vals.append(np.where(ok[f], exact, averaged))
            else:
                vals.append(np.where(ok, mass, 1.0))
        return np.concatenate(vals)[self._to_csc]
