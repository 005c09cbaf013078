"""The paper's reductions to bidisperse (§4.3) and multicomponent (§4.4) theories, as diagnostics.

For discrete sizes of equal density the segregation velocity of class ``i``
is (eq. 4.6, in the package's units)

    w_i = C (gammadot / K) (s_i / sbar - 1) = C (gammadot / K) sum_j B_ij Phi_j,
    B_ij = (s_i - s_j) / sbar,

since ``sum_j Phi_j = 1``.  For geometric sizes ``s_j = s_0 2^j`` this is the
paper's ``B_ij = (1 - 2^(j-i)) / sum_m Phi_m 2^(m-i)``, for linear sizes
``s_j = s_0 + ds j`` it is ``B_ij = (i - j) / sum_m Phi_m (s_0/ds + m)``
(eq. 4.7 and below): coefficients that change with height and time through
``Phi_m``, where Gray & Ancey (2011) take them constant.  For a bimixture
``w_b = C (gammadot/K) ((s_b - s_a) / sbar) (1 - Phi_b)`` (eq. 4.4), which
Gray & Thornton (2005, eq. 3.11) write ``w_b = q (1 - Phi_b)`` with ``q``
constant.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["BidisperseVelocities", "bidisperse_velocities", "geometric_coefficients", "linear_coefficients",
           "multicomponent_coefficients"]


def _discrete_fractions(result, what):
    scene = result.scene
    if scene.sizes is None:
        raise ValueError(f"result: {what} needs discrete sizes (sizes.values), not bins")
    if result.model.density is not None:
        raise ValueError(f"result: {what} holds for equal densities (paper eqs. 4.3-4.7)")
    return result.phi  # w_j = 1: phi_j is the volume fraction Phi_j


def _shear_factor(result):
    """``gammadot / K`` at the cell centres, (nt, nz)."""
    return result.shear_rate / result.model.shear_prefactor


def multicomponent_coefficients(result) -> np.ndarray:
    """``B_ij(z, t) = (s_i - s_j) / sbar`` of a discrete mixture, shape (nt, nz, n, n) (eq. 4.7).

    ``C (gammadot / K) B @ Phi`` is the segregation velocity of every class.
    """
    _discrete_fractions(result, "B_ij")
    s = result.s
    return (s[:, None] - s[None, :]) / result.sbar[..., None, None]


def geometric_coefficients(fractions) -> np.ndarray:
    """The paper's closed form for ``s_j = s_0 2^j``: ``(1 - 2^(j-i)) / sum_m Phi_m 2^(m-i)``, (..., n, n)."""
    Phi = np.asarray(fractions, dtype=float)
    n = Phi.shape[-1]
    i, j = np.arange(n)[:, None], np.arange(n)[None, :]
    denominator = Phi @ (2.0 ** (np.arange(n)[None, :] - np.arange(n)[:, None])).T  # (..., i)
    return (1.0 - 2.0 ** (j - i)) / denominator[..., :, None]


def linear_coefficients(fractions, s0_over_ds: float) -> np.ndarray:
    """The paper's closed form for ``s_j = s_0 + ds j``: ``(i - j) / sum_m Phi_m (s_0/ds + m)``, (..., n, n)."""
    Phi = np.asarray(fractions, dtype=float)
    n = Phi.shape[-1]
    i, j = np.arange(n)[:, None], np.arange(n)[None, :]
    denominator = Phi @ (s0_over_ds + np.arange(n))
    return (i - j) / np.asarray(denominator)[..., None, None]


@dataclass(frozen=True)
class BidisperseVelocities:
    """Segregation velocities of a bimixture beside Gray & Thornton's form.

    Attributes
    ----------
    t, z : ndarray
        Output times (nt,) and cell centres (nz,).
    w_a, w_b : ndarray, shape (nt, nz)
        Velocities of the small and large grains (eq. 4.4).
    coefficient : ndarray, shape (nt, nz)
        ``w_b / (1 - Phi_b) = C (gammadot/K) (s_b - s_a) / sbar``: the part
        Gray & Thornton take constant.
    q : float
        Their constant.
    w_b_gray_thornton : ndarray, shape (nt, nz)
        ``q (1 - Phi_b)`` (their eq. 3.11) on the same ``Phi_b``.
    """

    t: np.ndarray
    z: np.ndarray
    w_a: np.ndarray
    w_b: np.ndarray
    coefficient: np.ndarray
    q: float
    w_b_gray_thornton: np.ndarray


def bidisperse_velocities(result, q: float | None = None) -> BidisperseVelocities:
    """``w_a``, ``w_b`` of a bimixture run (eq. 4.4) next to Gray & Thornton's ``q (1 - Phi_b)``.

    Parameters
    ----------
    result : Result
        A run with two discrete sizes of equal density.
    q : float, optional
        Gray & Thornton's constant; default this model's coefficient averaged
        over the depth of the initial state, so that both agree on average at t = 0.
    """
    Phi = _discrete_fractions(result, "the bidisperse reduction")
    if Phi.shape[-1] != 2:
        raise ValueError(f"result: the bidisperse reduction needs two sizes, got {Phi.shape[-1]}")
    sa, sb = result.s
    scale = result.scene.C * _shear_factor(result) / result.sbar
    coefficient = scale * (sb - sa)
    if q is None:
        q = float(coefficient[0].mean())
    return BidisperseVelocities(t=result.t, z=result.z, w_a=scale * (sa - sb) * (1.0 - Phi[..., 0]),
                                w_b=coefficient * (1.0 - Phi[..., 1]), coefficient=coefficient, q=float(q),
                                w_b_gray_thornton=q * (1.0 - Phi[..., 1]))
