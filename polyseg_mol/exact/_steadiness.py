"""Is a run at its steady state?  The check before a run is compared with the exact steady state.

The paper's criterion ``int int |dphi/dt| dz ds`` of a run's compared
outputs must be below a threshold (:func:`steady_threshold`); otherwise the
difference from the steady state measures how far the run still has to go,
not its error.
"""

from __future__ import annotations

import numpy as np

#: the steady criterion a run not asked to stop at a steady state must be below where it is compared with one
STEADY_CHECK_TOL = 1e-8
#: how far above its own ``steady_tol`` a run's criterion may be at its last output (relative): that output
#: is the state at the interpolated crossing time, whose criterion equals the tolerance only to that interpolation
STEADY_MARGIN = 1e-2


def steady_threshold(steady_tol=None) -> tuple[float, str]:
    """The criterion below which a run counts as steady, and the threshold described for messages.

    A run that was asked to stop at a steady state (``steady_tol``) is held to
    its own tolerance, with :data:`STEADY_MARGIN` for the interpolation of its
    last output.  Any other run is held to :data:`STEADY_CHECK_TOL`.  The
    criterion is the L1 norm of ``dphi/dt``; near a steady state the distance
    left to it is about that rate times the slowest relaxation time, so a run
    below the default differs from its own steady state by far less than the
    discretisation errors such comparisons measure.  A run that must meet a
    stricter (or looser) standard states it with ``steady_tol``.
    """
    if steady_tol is not None:
        return (float(steady_tol) * (1.0 + STEADY_MARGIN),
                f"{steady_tol:.3g} (the run's steady_tol, with a {STEADY_MARGIN:.0%} margin)")
    return STEADY_CHECK_TOL, f"{STEADY_CHECK_TOL:.3g} (the default for a run not stopped at a steady state)"


def check_steady(model, phi, t, *, steady_tol=None, what="result", note="") -> None:
    """Refuse to compare a run with the exact steady state where the run is not steady.

    Parameters
    ----------
    model : Model
        The run's model (its right-hand side gives ``dphi/dt``).
    phi : array_like, shape (nt, nz, ns)
        The run's states at the compared outputs.
    t : array_like, shape (nt,)
        Their times.
    steady_tol : float, optional
        The run's ``steady_tol``, if it was asked to stop at a steady state
        (the threshold is then that, see :func:`steady_threshold`).
    what : str
        The run as the message names it (``"result"``, ``"refine.nz = 20"``).
    note : str
        Said after the criterion, e.g. how close the run came.

    Raises
    ------
    ValueError
        If the paper's criterion ``int int |dphi/dt| dz ds`` at one of the
        outputs is above the threshold, naming its value, its time and the threshold.
    """
    from ..model._diagnostics import steady_criterion

    threshold, described = steady_threshold(steady_tol)
    fix = ("solve it with steady_tol (e.g. 1e-10) and a t_end long enough to reach it" if steady_tol is None
           else "raise t_end until it reaches its steady_tol")
    for state, ti in zip(np.asarray(phi, dtype=float), np.atleast_1d(np.asarray(t, dtype=float)), strict=True):
        value = float(steady_criterion(model, model.tendency(state, np, t=float(ti))))
        if not value <= threshold:
            raise ValueError(f"{what}: not at a steady state, so the exact steady state is no reference for it: "
                             f"its steady criterion int int |dphi/dt| dz ds is {value:.3g} at t = {ti:.6g}, "
                             f"above {described}{note}; {fix}")
