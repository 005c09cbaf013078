"""Shear-rate profiles ``gammadot(z) / K``: Bagnold's (paper eq. 2.20) and a uniform one.

The segregation velocity is ``C (gammadot / K) (s / sbar - rho* / rhobar)``
for either (paper eq. 3.2 has the Bagnold profile), so a profile fixes the
velocity's height factor and the diagnostics shear rate and downslope
velocity:

- ``"bagnold"``: ``gammadot = K sqrt(1 - z) / sbar``, the flowing layer of
  the paper (default);
- ``"uniform"``: ``gammadot = K``, an imposed constant shear rate as in
  simple shear cells and in the bidisperse theories of Gray & Thornton
  (2005) and Gray & Chugunov (2006).  For a bimixture the small grains'
  flux is then ``C Phi_a Phi_b (s_a - s_b) / sbar``.
"""

from __future__ import annotations

import numpy as np

PROFILES = ("bagnold", "uniform")


def shear_rate(profile: str, z: np.ndarray, sbar: np.ndarray) -> np.ndarray:
    """``gammadot / K`` at heights ``z`` (nz,) for mean sizes ``sbar`` (..., nz)."""
    if profile == "uniform":
        return np.ones_like(sbar)
    return np.sqrt(1.0 - z) / sbar


def downslope_velocity(profile: str, faces: np.ndarray, centres: np.ndarray, sbar: np.ndarray) -> np.ndarray:
    """``int_0^z gammadot / K dz'`` at the cell centres, exact for ``sbar`` constant in each cell."""
    if profile == "uniform":
        return np.broadcast_to(centres, sbar.shape).copy()
    depth = lambda z: (1.0 - z) ** 1.5  # noqa: E731
    full = (2.0 / 3.0) * (depth(faces[:-1]) - depth(faces[1:])) / sbar
    half = (2.0 / 3.0) * (depth(faces[:-1]) - depth(centres)) / sbar
    return np.cumsum(full, axis=-1) - full + half
