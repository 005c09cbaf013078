"""Profile-likelihood intervals: where the chi-square, the other parameters refitted, rises by a quantile.

For parameter ``k`` the profile is ``chi2_k(v) = min over the others of
chi2(x)`` with ``x_k = v``.  Its interval at ``level`` holds the ``v`` with
``chi2_k(v) - chi2_min <= q``, where ``q`` is the chi-square(1) quantile of
``level`` (two-sided), or of ``1 - 2 (1 - level)`` for a parameter at a bound,
whose interval runs from the bound to one crossing (the boundary case of the
likelihood-ratio test, where half the estimates sit on the bound).  Each side
is bracketed by steps out from the estimate that grow with the profile's
curvature, then the crossing is found by Brent's method; an end that reaches
the parameter's bound below ``q`` is the bound.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq
from scipy.stats import chi2 as chi2_dist

MAX_STEPS = 40


def rise_quantile(level: float, one_sided: bool = False) -> float:
    """The chi-square rise of a ``level`` interval: chi2_1's quantile of ``level``, or of
    ``1 - 2 (1 - level)`` one-sided (3.84 and 2.71 at 95 %)."""
    return float(chi2_dist.ppf(1.0 - 2.0 * (1.0 - level) if one_sided else level, 1))


def interval(refit, k: int, x_hat: np.ndarray, chi2_min: float, bounds: tuple[float, float], step: float,
             delta: float, sides=(-1, 1), xtol: float | None = None):
    """The ends of parameter ``k``'s profile interval.

    Parameters
    ----------
    refit : callable
        ``refit(k, value, start) -> (chi2, x)``: the least chi-square with ``x[k] = value``, the
        other parameters refitted from ``start``, and the point reached.
    k : int
    x_hat : ndarray
        The estimate.
    chi2_min : float
        Its chi-square.
    bounds : (float, float)
        The parameter's bounds.
    step : float
        The first step out from the estimate (about where the rise is expected to reach ``delta``).
    delta : float
        The rise that ends the interval.
    sides : sequence of {-1, 1}
        The sides to search; the others end at the estimate's bound (for a parameter at a bound).
    xtol : float, optional
        Brent's absolute tolerance on the end (default ``step * 1e-3``).

    Returns
    -------
    (lo, hi) : tuple of float
    stats : dict
        ``refits`` (profile points computed) and ``brackets`` (steps out).
    """
    lower, upper = bounds
    ends = {-1: lower, 1: upper}
    stats = {"refits": 0, "brackets": 0}
    starts = [(float(x_hat[k]), np.array(x_hat, dtype=float))]
    memo = {float(x_hat[k]): 0.0}

    def rise(v):
        v = float(v)
        if v not in memo:
            start = min(starts, key=lambda p: abs(p[0] - v))[1]
            value, x = refit(k, v, start)
            stats["refits"] += 1
            starts.append((v, x))
            memo[v] = value - chi2_min
        return memo[v]

    for side in sides:
        ends[side] = _side(rise, float(x_hat[k]), side, ends[side], step, delta,
                           step * 1e-3 if xtol is None else xtol, stats)
    if -1 not in sides:
        ends[-1] = lower
    if 1 not in sides:
        ends[1] = upper
    return (ends[-1], ends[1]), stats


def _side(rise, x0, side, bound, step, delta, xtol, stats):
    """The crossing of ``rise = delta`` on one side of ``x0``, or ``bound`` where the rise stays below."""
    inner, h = x0, step
    for _ in range(MAX_STEPS):
        stats["brackets"] += 1
        v = x0 + side * h
        at_bound = (side < 0 and v <= bound) or (side > 0 and v >= bound)
        if at_bound:
            v = bound
        r = rise(v)
        if r >= delta:
            return float(brentq(lambda u: rise(u) - delta, min(inner, v), max(inner, v), xtol=xtol))
        if at_bound:
            return float(bound)
        inner = v
        growth = 1.1 * math.sqrt(delta / r) if r > 0 else 4.0
        h *= min(4.0, max(1.5, growth))
    return float(side * math.inf)
