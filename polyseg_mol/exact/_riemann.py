"""Exact Riemann solutions of the bimixture under uniform shear without diffusion.

With discrete sizes ``s_a < s_b``, equal densities, ``gammadot = K`` and
``D = 0``, eq. 3.2 for ``Phi = Phi_a`` is the scalar conservation law

    Phi_t + f(Phi)_z = 0,   f(Phi) = C (s_a - s_b) Phi (1 - Phi) / sbar,   sbar = s_b + (s_a - s_b) Phi.

``f'(Phi) = C (s_a s_b / sbar^2 - 1)`` and ``f'' = 2 C (s_b - s_a) s_a s_b / sbar^3 > 0``:
the flux is convex.  For two states ``lower`` (below ``z0``) and ``upper``
(above), the self-similar solution ``Phi((z - z0) / t)`` is Osher's (1984)

    Phi(xi) = argmin  over [lower, upper] of f(u) - xi u   when lower <= upper,
              argmax  over [upper, lower] of f(u) - xi u   when lower >  upper,

which for a convex flux is a rarefaction fan ``Phi = (f')^{-1}(xi)``
(``sbar = sqrt(s_a s_b / (1 + xi / C))``) between the states' speeds, or a
shock at the Rankine-Hugoniot speed.  As ``s_a -> s_b`` the flux becomes
Gray & Thornton's (2005) ``-q Phi (1 - Phi)``, ``q = C (s_b - s_a) / s_b``.

The walls start waves too.  No grains cross the base or the free surface, so
the state against a wall must carry no flux (``Phi = 0`` or ``1``); the fines
sink (``f < 0``), so a layer of pure fines forms on the base and one of pure
coarse grains under the surface, each bounded by the shock of the Riemann
problem of the pure state against the adjacent one:

    base:     Phi = 1 below lower,  speed -f(lower) / (1 - lower) >= 0,
    surface:  upper below Phi = 0,  speed  f(upper) / upper       <= 0,

both zero (no layer) where the adjacent state is pure: it carries no flux
already.  The three solutions side by side are exact until two of their
waves meet, or a wave reaches a wall that sends none
(:attr:`RiemannSolution.valid_until`).
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from ..errors import SceneError
from ..model._mixture import initial_phi
from ..model._physics import Physics


class RiemannSolution:
    """The exact solution of a two-state bimixture problem, until two of its waves meet.

    Parameters
    ----------
    physics : Physics
    lower, upper : float
        ``Phi_a`` below and above ``z0``.
    z0 : float
        Height of the initial discontinuity.

    Attributes
    ----------
    valid_until : float
        Time at which two waves first meet, or a wave first reaches a wall
        that sends none (inf if none ever do).
    waves : tuple of float
        Speeds of the fan's edges, or of the shock, between the two states.
    wall_waves : tuple of float
        Speeds of the shocks that bound the pure fines on the base (``>= 0``)
        and the pure coarse grains under the surface (``<= 0``); 0 where the
        state against the wall is already pure.
    """

    def __init__(self, physics: Physics, lower: float, upper: float, z0: float):
        self.physics = physics
        self.lower, self.upper, self.z0 = float(lower), float(upper), float(z0)
        self.name = "Riemann problem"
        sa, sb = physics.s
        self.sa, self.sb, self.C = sa, sb, physics.C
        if self.lower == self.upper:
            self.waves = ()
        elif self.lower < self.upper:
            self.waves = (self.speed(self.lower), self.speed(self.upper))
        else:
            self.waves = (self._shock_speed(self.lower, self.upper),)
        self.wall_waves = (self._shock_speed(1.0, self.lower), self._shock_speed(self.upper, 0.0))
        self.valid_until = self._first_meeting()

    # -- the flux and its inverse speed ------------------------------------------------
    def flux(self, u):
        """``f(Phi_a)``."""
        u = np.asarray(u, dtype=float)
        return self.C * (self.sa - self.sb) * u * (1.0 - u) / (self.sb + (self.sa - self.sb) * u)

    def speed(self, u):
        """``f'(Phi_a)``."""
        sbar = self.sb + (self.sa - self.sb) * np.asarray(u, dtype=float)
        return self.C * (self.sa * self.sb / sbar**2 - 1.0)

    def _fan(self, xi):
        """``(f')^{-1}(xi)`` inside the fan."""
        sbar = np.sqrt(self.sa * self.sb / (1.0 + xi / self.C))
        return (sbar - self.sb) / (self.sa - self.sb)

    def _fan_integral(self, xi):
        """An antiderivative of :meth:`_fan` in ``xi``."""
        root = 2.0 * self.C * np.sqrt(self.sa * self.sb * (1.0 + xi / self.C))
        return (root - self.sb * xi) / (self.sa - self.sb)

    def _shock_speed(self, below, above) -> float:
        """Rankine-Hugoniot speed of the shock from ``below`` to ``above`` (0 between equal states)."""
        if below == above:
            return 0.0
        return float((self.flux(below) - self.flux(above)) / (below - above))

    def _first_meeting(self) -> float:
        """The first time two neighbouring waves meet; a wall that sends no wave is one of speed 0."""
        base, surface = self.wall_waves
        fronts = [(0.0, base), *((self.z0, w) for w in self.waves), (1.0, surface)]
        times = [(z2 - z1) / (w1 - w2) for (z1, w1), (z2, w2) in itertools.pairwise(fronts) if w1 > w2]
        return min(times, default=math.inf)

    def _walls(self, t):
        """Heights of the top of the base's pure layer and the bottom of the surface's at time ``t``."""
        base, surface = self.wall_waves
        return base * t, 1.0 + surface * t

    def incompatibility(self, scene) -> str | None:
        """Why a run of ``scene`` cannot be compared with this solution, or None."""
        return _initial_state_differs(self, scene)

    # -- the solution ------------------------------------------------------------------
    def similarity(self, xi) -> np.ndarray:
        """``Phi_a`` as a function of ``xi = (z - z0) / t`` (Osher's formula)."""
        xi = np.asarray(xi, dtype=float)
        if not self.waves:
            return np.full(xi.shape, self.lower)
        if len(self.waves) == 1:
            return np.where(xi < self.waves[0], self.lower, self.upper)
        lo, hi = self.waves
        return np.where(xi <= lo, self.lower, np.where(xi >= hi, self.upper, self._fan(np.clip(xi, lo, hi))))

    def _similarity_integral(self, xi):
        """``int^xi Phi_a(xi') dxi'`` (an antiderivative, continuous, exact)."""
        if not self.waves:
            return self.lower * xi
        if len(self.waves) == 1:
            w = self.waves[0]
            return self.lower * np.minimum(xi, w) + self.upper * np.maximum(xi - w, 0.0)
        lo, hi = self.waves
        inside = self._fan_integral(np.clip(xi, lo, hi)) - self._fan_integral(lo)
        return self.lower * np.minimum(xi, lo) + inside + self.upper * np.maximum(xi - hi, 0.0)

    def _check_time(self, t):
        if not 0.0 <= t <= self.valid_until:
            raise ValueError(f"t: the Riemann solution holds for 0 <= t <= {self.valid_until:.6g} "
                             f"(until two of its waves meet or one reaches a wall), got {t}")

    def phi(self, z, t) -> np.ndarray:
        """Point values ``(Phi_a, Phi_b)`` at heights ``z`` and time ``t``, shape (len(z), 2)."""
        self._check_time(t)
        z = np.atleast_1d(np.asarray(z, dtype=float))
        if t == 0:
            a = np.where(z < self.z0, self.lower, self.upper)
        else:
            bottom, top = self._walls(t)
            a = np.where(z < bottom, 1.0, np.where(z > top, 0.0, self.similarity((z - self.z0) / t)))
        return np.stack([a, 1.0 - a], axis=-1)

    def cell_averages(self, nz: int, t) -> np.ndarray:
        """Exact averages over ``nz`` equal cells at time ``t``, shape (nz, 2)."""
        self._check_time(t)
        faces = np.linspace(0.0, 1.0, nz + 1)
        if t == 0:
            covered = np.clip(np.minimum(faces[1:], self.z0) - faces[:-1], 0.0, None) * nz
            a = self.lower * covered + self.upper * (1.0 - covered)
        else:
            # the interior solution is `lower` under the base's layer and `upper` over the surface's
            bottom, top = self._walls(t)
            walls = (1.0 - self.lower) * np.minimum(faces, bottom) - self.upper * np.maximum(faces - top, 0.0)
            a = np.diff(self._similarity_integral((faces - self.z0) / t)) * t * nz + np.diff(walls) * nz
        return np.stack([a, 1.0 - a], axis=-1)


def _initial_state_differs(reference, scene) -> str | None:
    """A message when ``scene``'s initial cell averages are not the reference's at t = 0."""
    gap = np.max(np.abs(initial_phi(scene) - reference.cell_averages(scene.nz, 0.0)))
    if gap > 1e-12:
        return f"its initial state differs from the {reference.name}'s at t = 0 by {gap:.3g}"
    return None


def riemann(scene) -> RiemannSolution:
    """The exact Riemann solution of ``scene``: a uniform-shear bimixture with ``D = 0``.

    The two states and the height of their interface are read from the
    scene's initial state on its grid (e.g. ``mixture.kind = "layered"`` with
    one interface), so the reference starts exactly where the run starts.

    Raises
    ------
    SceneError
        If the scene is not a bimixture of equal densities under uniform
        shear without diffusion, or its initial state is not two constant
        states.
    """
    physics = Physics.of(scene)
    problems = []
    if scene.sizes is None or len(scene.sizes) != 2:
        problems.append("sizes.values must hold two discrete sizes")
    if physics.rho is not None:
        problems.append("physics.density must be equal for both sizes")
    if not physics.shear.constant:
        problems.append('physics.shear must be a constant profile ("uniform")')
    if physics.D != 0:
        problems.append("physics.D must be 0")
    if physics.C <= 0:
        problems.append("physics.C must be positive")
    if physics.terms:
        problems.append("physics.terms must be empty (the closed form has segregation only)")
    if problems:
        raise SceneError("Riemann solution: " + "; ".join(problems))
    a = initial_phi(scene)[:, 0]
    jumps = np.nonzero(np.diff(a))[0]
    if jumps.size > 1:
        raise SceneError("mixture: the Riemann solution needs two constant states, "
                         f"the initial state changes at {jumps.size} faces")
    z0 = 0.5 if jumps.size == 0 else (jumps[0] + 1) / scene.nz
    return RiemannSolution(physics, a[0], a[-1], z0)
