"""Finite-volume operators of eq. 3.2: reconstruct -> face flux -> divergence.

Every function is pure and written against an array namespace ``xp`` (numpy
or jax.numpy): no in-place writes and no Python loops over cells, so the one
right-hand side runs on both.  Arrays ``phi`` have shape ``(nz, ns)``; face
arrays have shape ``(nz - 1, ns)`` for the interior faces, the walls carrying
no flux (eq. 4.2).

Face flux
---------
The segregation velocity of class ``j`` at a face is (eqs. 2.21, 3.1)

    v_j = C sqrt(1 - z) / sbar (s_j / sbar - rho_j / rhobar).

Its sign picks the upwind limited reconstruction of ``phi_j``.  With the
``paper`` flux, ``sbar`` and ``rhobar`` are the means of the two adjacent
cells and each size is upwinded on its own; the sizes' fluxes then no longer
sum to zero and the partition of unity drifts.  The ``consistent`` flux
recomputes ``sbar`` and ``rhobar`` from the upwinded face composition itself,
``sbar_f = sum w s phi_f / sum w phi_f``, which makes
``sum_j w_j phi_f,j v_j = 0`` at every face to round-off.
"""

from __future__ import annotations

from dataclasses import dataclass

R_CLIP = 1e12  # |r| beyond which every limiter is on its plateau
TINY_FACE_MASS = 1e-300


def limited_increment(num, den, limiter, xp):
    """``psi(num / den) * den / 2``, zero where ``den == 0``, without dividing by zero."""
    safe = xp.where(den == 0, 1.0, den)
    bound = R_CLIP * xp.abs(safe)
    r = xp.clip(num, -bound, bound) / safe
    return 0.5 * limiter(r, xp) * den


def reconstruct(phi, limiter, xp):
    """Limited upwind face values at the interior faces.

    Returns ``(phi_minus, phi_plus)``: the value extrapolated from the cell
    below the face (upwind for rising grains) and from the cell above
    (upwind for sinking grains).  Beyond the walls the state is continued by
    its edge values, so reconstructions next to a wall are first order.
    """
    padded = xp.concatenate([phi[:1], phi, phi[-1:]], axis=0)
    d = padded[1:] - padded[:-1]
    minus = phi[:-1] + limited_increment(d[:-2], d[1:-1], limiter, xp)
    plus = phi[1:] - limited_increment(d[2:], d[1:-1], limiter, xp)
    return minus, plus


def face_velocity(model, sbar_f, rhobar_f, xp):
    """Segregation velocity of every class at the interior faces, (nz - 1, ns)."""
    s = model.sizes.s
    rel = s / sbar_f[:, None]
    if model.density is not None:
        rel = rel - model.density / rhobar_f[:, None]
    else:
        rel = rel - 1.0
    return (model.C * model.sqrt_depth_faces / sbar_f)[:, None] * rel


@dataclass(frozen=True)
class FaceFluxes:
    """Fluxes at the interior faces, each of shape (nz - 1, ns)."""

    advective: object
    diffusive: object
    velocity: object

    @property
    def total(self):
        return self.advective + self.diffusive


def _moments(phi, model):
    """Volume, size and density moments ``sum_j w_j phi_j (1, s_j, rho_j)``.

    Without a density term the density moment is returned as the volume
    moment, so that ``rhobar / rho*`` cancels to the exact 1 of eq. 3.2.
    """
    w = model.sizes.w
    m = phi @ w
    sm = phi @ (w * model.sizes.s)
    rm = phi @ (w * model.density) if model.density is not None else m
    return m, sm, rm


SCAN_BELOW = 128  # classes below which XLA gets a prefix scan instead of its cumsum


def _cumsum_last(a, xp):
    """Cumulative sum along the last axis.

    XLA on CPU lowers ``cumsum`` to a windowed reduction, which is slower than
    a parallel prefix scan on short axes: measured on (2, 199, n) arrays,
    90 vs 160 us at n = 40 and 375 vs 420 us at 120, but 490 vs 300 us at 160.
    """
    if xp.__name__.startswith("jax") and a.shape[-1] < SCAN_BELOW:
        from jax.lax import associative_scan

        return associative_scan(xp.add, a, axis=a.ndim - 1)
    return xp.cumsum(a, axis=-1)


def _rising_consistently(model, minus, plus, xp):
    """Which classes rise through each face, consistently with the face mean.

    Class ``j`` rises when ``kappa_j = s_j / rho_j`` exceeds the face's
    ``kappa_f = sbar_f / rhobar_f``, and ``kappa_f`` is the mean of ``kappa``
    over the face composition, which itself takes rising classes from below
    (``minus``) and sinking ones from above (``plus``).  With classes sorted
    by ``kappa``, a split ``J`` (classes ``< J`` sink) is consistent when
    ``kappa_f`` lies in ``[kappa_{J-1}, kappa_J]``; ``N(J) - kappa M(J)`` is
    continuous and decreasing along the splits, so the first ``J`` with
    ``N(J) <= kappa_J M(J)`` is consistent.  Every class is then upwinded in
    the direction of its own final velocity, which keeps ``phi >= 0``.
    """
    order, kappa, weights = model.kappa_order, model.kappa, model.kappa_weights
    sorted_already = model.kappa_sorted
    mi, pl = (minus, plus) if sorted_already else (minus[:, order], plus[:, order])
    # N(J), M(J): classes k < J taken from above (plus), k >= J from below (minus), as
    # sum_k minus_k + sum_{k<J} (plus_k - minus_k): one cumulative sum for both moments
    step = (pl - mi)[None] * weights[:, None, :]
    moments = (mi @ weights.T).T[:, :, None] + _cumsum_last(step, xp) - step
    consistent = moments[0] - kappa * moments[1] <= 0
    first = xp.where(xp.any(consistent, axis=1), xp.argmax(consistent, axis=1), model.ns)
    rising_sorted = xp.arange(model.ns)[None, :] >= first[:, None]
    return rising_sorted if sorted_already else rising_sorted[:, model.kappa_inverse]


def face_composition(model, phi, xp):
    """Upwinded limited face values and the cell-averaged face means.

    Returns ``(phi_f, sbar_c, rhobar_c)``.  ``phi_f`` (nz - 1, ns) takes each
    class from the side its velocity points away from: with the ``paper``
    flux that velocity uses the cell-averaged means ``sbar_c``, ``rhobar_c``
    of the two adjacent cells; with the ``consistent`` flux it uses the means
    of the face composition itself (:func:`_rising_consistently`).  Each
    ``phi_f[:, j]`` depends on class ``j`` alone (the choice of side is
    piecewise constant), which keeps the Jacobian's size coupling in the face
    means.
    """
    _, sm, rm = _moments(phi, model)
    sbar_c = 0.5 * (sm[:-1] + sm[1:])
    rhobar_c = 0.5 * (rm[:-1] + rm[1:])
    minus, plus = reconstruct(phi, model.limiter_fn, xp)
    if model.flux == "consistent":
        rising = _rising_consistently(model, minus, plus, xp)
    else:
        rising = face_velocity(model, sbar_c, rhobar_c, xp) > 0
    return xp.where(rising, minus, plus), sbar_c, rhobar_c


def face_means(model, phi_f, sbar_c, rhobar_c, xp):
    """Face mean size and density used by the velocity of the chosen flux.

    ``consistent``: the means of the face composition itself (falling back to
    the cell averages where the face carries no material); ``paper``: the cell
    averages.
    """
    if model.flux != "consistent":
        return sbar_c, rhobar_c
    mf, smf, rmf = _moments(phi_f, model)
    ok = mf > TINY_FACE_MASS
    safe = xp.where(ok, mf, 1.0)
    return xp.where(ok, smf / safe, sbar_c), xp.where(ok, rmf / safe, rhobar_c)


def advective_flux(model, phi, xp, freeze=None):
    """Limited upwind segregation flux and velocity at the interior faces.

    ``freeze``, when given, is applied to the face mean size and density
    (e.g. ``jax.lax.stop_gradient``): differentiating then gives the
    size-separable part of the Jacobian, the coupling between sizes removed.
    """
    phi_f, sbar_c, rhobar_c = face_composition(model, phi, xp)
    sbar_f, rhobar_f = face_means(model, phi_f, sbar_c, rhobar_c, xp)
    if freeze is not None:
        sbar_f, rhobar_f = freeze(sbar_f), freeze(rhobar_f)
    v = face_velocity(model, sbar_f, rhobar_f, xp)
    return phi_f * v, v


def face_fluxes(model, phi, xp):
    """All fluxes at the interior faces (advective, diffusive, velocity)."""
    zeros = xp.zeros((model.nz - 1, model.ns))
    if model.has_segregation:
        adv, v = advective_flux(model, phi, xp)
    else:
        adv, v = zeros, zeros
    diff = diffusive_flux(model, phi) if model.has_diffusion else zeros
    return FaceFluxes(advective=adv, diffusive=diff, velocity=v)


def divergence(model, interior_flux, xp):
    """``-(F_{i+1/2} - F_{i-1/2}) / dz`` with zero flux through both walls."""
    wall = xp.zeros((1, model.ns))
    full = xp.concatenate([wall, interior_flux, wall], axis=0)
    return -(full[1:] - full[:-1]) / model.grid.dz


def diffusive_flux(model, phi):
    """Central second-order diffusive flux ``-D dphi/dz`` at the interior faces."""
    return -model.D / model.grid.dz * (phi[1:] - phi[:-1])


def tendency_and_speed(model, phi, xp, freeze=None):
    """``dphi/dt`` of shape (nz, ns) and the largest face speed ``max |v|``.

    Only the terms the model has are evaluated; ``freeze`` as in
    :func:`advective_flux`.
    """
    terms, speed = [], 0.0
    if model.has_segregation:
        adv, v = advective_flux(model, phi, xp, freeze)
        terms.append(adv)
        speed = xp.max(xp.abs(v))
    if model.has_diffusion:
        terms.append(diffusive_flux(model, phi))
    if not terms:
        return xp.zeros_like(phi), speed
    return divergence(model, sum(terms[1:], terms[0]), xp), speed


def tendency(model, phi, xp, freeze=None):
    """``dphi/dt`` of shape (nz, ns): the one right-hand side of eq. 3.2."""
    return tendency_and_speed(model, phi, xp, freeze)[0]


def make_rhs(model, xp):
    """The flat right-hand side ``f(t, y)`` with ``y`` z-major (``k = i*ns + j``)."""
    shape = (model.nz, model.ns)

    def rhs(t, y):
        return tendency(model, xp.reshape(y, shape), xp).reshape(-1)

    return rhs
