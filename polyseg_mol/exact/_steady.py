"""Exact steady states of eq. 3.2: zero net flux in every class.

At a steady state with no-flux walls the flux of every class vanishes at
every height, ``D dphi_j/dz = phi_j v_j`` with ``v_j = C g (s_j / sbar -
rho_j / rhobar)`` and ``g = gammadot / K`` (the scene's shear profile,
:mod:`polyseg_mol.model._shear`).  So

    ln phi_j(z) = ln a_j + (C / D) (s_j P(z) - rho_j Q(z)),
    P' = g / sbar,  Q' = g / rhobar  (Q' = g without densities, as in the model),

an initial-value problem in ``z`` for ``(P, Q)`` given the base values
``a_j``.  The ``a_j`` are found by shooting: Newton's method on
``int_0^1 phi_j dz = M_j``, the class volumes of the initial state, with the
running volumes integrated alongside at ``rtol = 1e-13``.  Cell averages are
differences of the running volumes at the cell faces, exact to the ODE
tolerance (no quadrature of point values).  With ``D = 0`` the steady state
is the fully segregated one: pure layers ordered by ``s / rho*`` from the base.

Only segregation and diffusion are accounted for: a scene whose model has a
term that does not declare :attr:`~polyseg_mol.model._term.Term.steady_closed_form`
is refused.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import SceneError
from ..model._grid import Grid
from ..model._mixture import initial_phi
from ..model._physics import Physics
from ..model._terms import build_terms

ODE_RTOL = 1e-13
ODE_ATOL = 1e-16
VOLUME_TOL = 1e-11
NEWTON_STEPS = 30


def class_volumes(scene) -> np.ndarray:
    """``int_0^1 phi_j dz`` of the scene's initial state (cell averages, so exact), shape (ns,)."""
    return initial_phi(scene).mean(axis=0)


class SteadyState:
    """The exact steady state of a scene, for any grid.

    Built by :func:`steady_state`.  ``phi(z)`` gives point values,
    ``cell_averages(nz)`` the exact averages over ``nz`` equal cells.

    Attributes
    ----------
    physics : Physics
    volumes : ndarray, shape (ns,)
        ``int_0^1 phi_j dz``, fixed by the initial state.
    base : ndarray, shape (ns,)
        ``phi_j(0)`` (D > 0).
    volume_residual : float
        Largest ``|int phi_j dz - volume_j|`` of the solution, relative.
    """

    valid_until = math.inf
    steady = True

    def __init__(self, physics: Physics, volumes: np.ndarray):
        self.physics = physics
        self.volumes = np.asarray(volumes, dtype=float)
        self.name = "steady state"
        self._layers = self._profile = None
        if physics.D == 0 or physics.C == 0:
            self._layers = _segregated_layers(physics, self.volumes)
            self.volume_residual = 0.0
        else:
            self._profile, self._present, self.volume_residual = _shoot(physics, self.volumes)

    def incompatibility(self, scene) -> str | None:
        """Why a run of ``scene`` cannot be compared with this steady state, or None."""
        gap = np.max(np.abs(class_volumes(scene) - self.volumes) / np.maximum(self.volumes, 1e-300))
        if gap > 1e-12:
            return f"its initial class volumes differ from the steady state's (relative {gap:.3g})"
        return None

    # -- point values and cell averages --------------------------------------------
    def phi(self, z, t=None) -> np.ndarray:
        """Point values ``phi(z)``, shape (len(z), ns); ``t`` is ignored."""
        z = np.atleast_1d(np.asarray(z, dtype=float))
        if self._layers is not None:
            lo, hi, phi = self._layers
            inside = (z[:, None] >= lo) & ((z[:, None] < hi) | ((z[:, None] == 1.0) & (hi == 1.0)))
            return inside.astype(float) @ phi
        if np.any((z < 0) | (z > 1)):
            raise ValueError("z: heights must lie in [0, 1]")
        heights, where = np.unique(np.concatenate([[0.0], z]), return_inverse=True)
        sol = self._profile.integrate(heights)[where[1:]]
        out = np.zeros((z.size, self.physics.s.size))
        out[:, self._present] = self._profile.phi(sol[:, 0], sol[:, 1])
        return out

    def cell_averages(self, nz: int, t=None) -> np.ndarray:
        """Exact averages over ``nz`` equal cells, shape (nz, ns); ``t`` is ignored."""
        faces = np.linspace(0.0, 1.0, nz + 1)
        if self._layers is not None:
            lo, hi, phi = self._layers
            covered = np.clip(np.minimum(faces[1:, None], hi) - np.maximum(faces[:-1, None], lo), 0.0, None)
            return covered @ phi * nz
        running = self._profile.integrate(faces)[:, 2:]
        out = np.zeros((nz, self.physics.s.size))
        out[:, self._present] = np.diff(running, axis=0) * nz
        return out

    def sbar(self, z) -> np.ndarray:
        """Mean size at heights ``z``."""
        return self.phi(z) @ (self.physics.w * self.physics.s)


def steady_state(scene) -> SteadyState:
    """The exact steady state of ``scene``'s problem (its grid does not matter).

    Each class keeps the volume of the scene's initial state; the mixture may
    be bins or discrete sizes, with or without densities, under any shear
    profile.  Solved to about 1e-12 (see :mod:`polyseg_mol.exact._steady`).

    Raises
    ------
    SceneError
        If the problem has no unique steady state (two classes with the same
        ``s / rho*`` and no diffusion), or the scene's model has a term the
        closed form does not cover (:attr:`~polyseg_mol.model._term.Term.steady_closed_form`).
    SolverError
        If the shooting does not converge.
    """
    physics = Physics.of(scene)
    uncovered = [t.name for t in build_terms(physics, Grid(scene.nz)) if not t.steady_closed_form]
    if uncovered:
        raise SceneError(f"physics.terms: the exact steady state covers segregation and diffusion only; "
                         f"the scene's model also has {', '.join(map(repr, uncovered))}")
    return SteadyState(physics, class_volumes(scene))


# -- D = 0: segregated layers -------------------------------------------------------
def _segregated_layers(physics: Physics, volumes):
    """``(bottoms, tops, phi)`` of the classes' pure layers; one uniform layer when ``C = 0``."""
    present = volumes > 0
    if physics.C == 0:
        if physics.D == 0:
            raise SceneError("physics.C, physics.D: with C = D = 0 every state is steady")
        return np.zeros(1), np.ones(1), volumes[None, :]
    kappa = physics.kappa
    if len(set(kappa[present].tolist())) < int(present.sum()):
        raise SceneError("physics.D: with D = 0 two classes with equal s/rho* have no unique steady state")
    order = np.argsort(kappa, kind="stable")
    thickness = (physics.w * volumes)[order]
    tops = np.cumsum(thickness)
    tops[-1] = 1.0 if abs(tops[-1] - 1.0) < 1e-12 else tops[-1]
    lo = np.empty_like(tops)
    hi = np.empty_like(tops)
    lo[order] = tops - thickness
    hi[order] = tops
    return lo, hi, np.diag(1.0 / physics.w) * present[:, None]


# -- D > 0: shooting on the base values -------------------------------------------
def _potentials(physics: Physics, z, sbar, rbar):
    """``d/dz (P, Q)`` for mean size ``sbar`` and density ``rbar`` at height ``z``, and ``dP'/dsbar``."""
    g, dg = physics.shear.factor_and_slope(z, sbar)
    return g / sbar, g / rbar, g, dg


class _Profile:
    """``phi(P, Q)``: the zero-flux profile with base values ``exp(b)``, normalised to the partition."""

    def __init__(self, physics: Physics, b):
        self.physics = physics
        self.b = np.asarray(b, dtype=float)
        self.lam = physics.C / physics.D
        self.ws = physics.w * physics.s
        self.wr = None if physics.rho is None else physics.w * physics.rho

    def phi(self, P, Q):
        ph = self.physics
        logit = self.b + self.lam * np.multiply.outer(P, ph.s)
        if ph.rho is not None:
            logit = logit - self.lam * np.multiply.outer(Q, ph.rho)
        logit = logit - np.max(logit, axis=-1, keepdims=True)
        raw = np.exp(logit)
        return raw / (raw @ ph.w)[..., None]

    def rhs(self, sensitivities=False):
        """``d/dz (P, Q, running volumes[, their derivatives by b])``."""
        ph, lam, ws, wr = self.physics, self.lam, self.ws, self.wr
        ns = ph.s.size
        n = 2 + ns
        eye = np.eye(ns)

        def f(z, y):
            phi = self.phi(y[0], y[1])
            sbar = phi @ ws
            rbar = 1.0 if wr is None else phi @ wr
            dP, dQ, g, dg_ds = _potentials(ph, z, sbar, rbar)
            if wr is None:
                dQ = 0.0
            head = [[dP, dQ], phi]
            if sensitivities:
                Pk, Qk = y[n: n + ns], y[n + ns: n + 2 * ns]
                dlog = eye - ph.w * phi + lam * np.outer(ph.s - sbar, Pk)
                if wr is not None:
                    dlog -= lam * np.outer(ph.rho - rbar, Qk)
                dphi = phi[:, None] * dlog
                dsbar = ws @ dphi
                dg = dg_ds * dsbar
                dPk = dg / sbar - g * dsbar / sbar**2
                dQk = np.zeros(ns) if wr is None else dg / rbar - g * (wr @ dphi) / rbar**2
                head += [dPk, dQk, dphi.reshape(-1)]
            return np.concatenate(head)

        return f

    def integrate(self, z, sensitivities=False, rtol=ODE_RTOL):
        """``(P, Q, running volumes[, derivatives])`` at increasing heights ``z`` from 0."""
        from scipy.integrate import solve_ivp

        ns = self.physics.s.size
        n = 2 + ns
        y0 = np.zeros(n + (n * ns if sensitivities else 0))
        if z[-1] == 0.0:
            return np.tile(y0, (len(z), 1))
        atol = np.full(y0.size, ODE_ATOL)
        atol[n:] = 1e-9  # Newton needs the derivatives only roughly
        sol = solve_ivp(self.rhs(sensitivities), (0.0, z[-1]), y0, method="DOP853", t_eval=z,
                        rtol=rtol, atol=atol)
        if sol.status != 0:
            raise RuntimeError(f"exact steady state: {sol.message}")
        return sol.y.T


def _layered_guess(physics: Physics, volumes):
    """``b`` of the D -> 0 limit: adjacent layers' logits equal at their interface."""
    ns = physics.s.size
    order = np.argsort(physics.kappa, kind="stable")
    tops = np.cumsum((physics.w * volumes)[order])
    z = np.linspace(0.0, 1.0, 4001)
    layer = np.minimum(np.searchsorted(tops, z, side="right"), ns - 1)
    cls = order[layer]
    rho = np.ones(ns) if physics.rho is None else physics.rho
    sbar = physics.s[cls]
    g = physics.shear.continuous_factor(z, sbar, np)
    from scipy.integrate import cumulative_trapezoid

    P, Q = (cumulative_trapezoid(rate, z, initial=0.0) for rate in (g / sbar, g / rho[cls]))
    lam = physics.C / physics.D
    b = np.zeros(ns)
    for below, above, top in zip(order[:-1], order[1:], tops[:-1], strict=True):
        Pi, Qi = np.interp(top, z, P), np.interp(top, z, Q)
        b[above] = b[below] + lam * ((physics.s[below] - physics.s[above]) * Pi
                                     - (rho[below] - rho[above]) * Qi)
    return b - b[0]


def _solve_base(physics: Physics, volumes, guess):
    """``b`` (with ``b[0] = 0``) that gives every class its volume.

    Newton's method with backtracking and the exact Jacobian, first with the
    ODE at ``rtol = 1e-9`` down to a misfit of 1e-7, then at ``ODE_RTOL``;
    Powell's hybrid method (scipy's ``hybr``) where it stalls.  The class
    with the largest volume is left out of the equations: the partition of
    unity fixes its volume once the others are right.
    """
    from scipy.optimize import root

    ns = physics.s.size
    implied = int(np.argmax(physics.w * volumes))
    rows = np.arange(ns) != implied
    end_point = np.array([0.0, 1.0])

    def fun(x, rtol=ODE_RTOL):
        b = np.concatenate([[0.0], x])
        try:
            with np.errstate(over="raise", invalid="raise", divide="raise"):
                end = _Profile(physics, b).integrate(end_point, sensitivities=True, rtol=rtol)[-1]
        except (FloatingPointError, RuntimeError):
            return np.full(ns - 1, 1e3), np.eye(ns - 1)
        running = end[2: 2 + ns]
        if not np.all(running > 0):
            return np.full(ns - 1, 1e3), np.eye(ns - 1)
        jac = end[2 + 3 * ns:].reshape(ns, ns) / running[:, None]
        F = np.log(running) - np.log(volumes)
        return F[rows], jac[rows][:, 1:]

    x = guess[1:]
    for rtol, target in ((1e-9, 1e-7), (ODE_RTOL, VOLUME_TOL / 100)):
        F, J = fun(x, rtol)
        for _ in range(NEWTON_STEPS):
            if np.max(np.abs(F)) < target:
                break
            step = np.linalg.solve(J, -F) if np.all(np.isfinite(J)) else -F
            for alpha in 0.5 ** np.arange(12):
                trial = fun(x + alpha * step, rtol)
                if np.linalg.norm(trial[0]) < np.linalg.norm(F):
                    break
            else:
                break
            x, (F, J) = x + alpha * step, trial
    if not np.max(np.abs(F)) < VOLUME_TOL / 100:
        x = root(fun, x, jac=True, method="hybr", options={"xtol": 1e-15}).x
    return np.concatenate([[0.0], x])


def _volume_residual(profile: _Profile, volumes) -> float:
    try:
        running = profile.integrate(np.array([0.0, 1.0]))[-1, 2:]
    except RuntimeError:
        return math.inf
    return float(np.max(np.abs(running - volumes) / volumes))


def _shoot(physics: Physics, volumes):
    """The zero-flux profile and its relative volume residual.

    Solved from the D -> 0 layered guess and, failing that, from the uniform
    state (the C -> 0 limit).  Classes with no volume are left out.
    """
    present = volumes > 0
    sub = physics.restricted(present)
    v = volumes[present]
    best, residual = None, math.inf
    if sub.s.size == 1:
        best, residual = _Profile(sub, np.zeros(1)), 0.0
    for guess in (lambda: _layered_guess(sub, v), lambda: np.log(v) - np.log(v[0])):
        if residual < VOLUME_TOL:
            break
        profile = _Profile(sub, _solve_base(sub, v, guess()))
        r = _volume_residual(profile, v)
        if r < residual:
            best, residual = profile, r
    if not residual < VOLUME_TOL:
        raise RuntimeError(f"exact steady state: shooting left a relative volume residual of {residual:.3g} "
                           f"(C = {physics.C}, D = {physics.D})")
    return best, present, residual
