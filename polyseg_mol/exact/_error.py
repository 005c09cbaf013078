"""The error of a :class:`~polyseg_mol.Result` against an exact reference.

Finite-volume states are cell averages, so the reference's exact cell
averages on the result's grid are compared with them, never point values.
With ``e_ij`` the error in cell ``i`` and class ``j`` (weight ``w_j``):

- ``L1 = sum_ij |e_ij| w_j dz`` (the integral of ``|e|`` over z and s),
- ``L2 = sqrt(sum_ij e_ij^2 w_j dz)``,
- ``max = max_ij |e_ij|``,

and for ``quantity="sbar"`` the same over ``z`` alone (``sbar`` is linear in
``phi``, so its cell averages are exact too).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model._norms import NORMS, check_norm, field_norms, largest_norm  # noqa: F401 -- re-exported
from ..model._physics import Physics
from ._steadiness import check_steady

QUANTITIES = ("phi", "sbar")
TIME_MATCH = 1e-12


@dataclass(frozen=True)
class ErrorNorms:
    """Errors of a result at its compared outputs.

    Attributes
    ----------
    t : ndarray, shape (nt,)
        The output times compared.
    l1_t, l2_t, max_t : ndarray, shape (nt,)
        The norms at each of them.
    quantity : str
    reference : str
        What the result was compared with.
    """

    t: np.ndarray
    l1_t: np.ndarray
    l2_t: np.ndarray
    max_t: np.ndarray
    quantity: str
    reference: str

    @property
    def l1(self) -> float:
        """Largest L1 error over the compared outputs."""
        return float(np.max(self.l1_t))

    @property
    def l2(self) -> float:
        """Largest L2 error over the compared outputs."""
        return float(np.max(self.l2_t))

    @property
    def max(self) -> float:
        """Largest pointwise (cell) error over the compared outputs."""
        return float(np.max(self.max_t))

    def as_dict(self) -> dict:
        return {norm: getattr(self, norm) for norm in NORMS}


def _compared_times(reference, result, times) -> np.ndarray:
    t = np.asarray(result.t, dtype=float)
    if times is None:
        if getattr(reference, "steady", False):
            return np.array([t[-1]])
        chosen = t[t <= reference.valid_until]
        if chosen.size == 0:
            raise ValueError(f"result: no output lies within the reference's validity "
                             f"(t <= {reference.valid_until:.6g})")
        return chosen
    chosen = np.atleast_1d(np.asarray(times, dtype=float))
    for ti in chosen:
        if not np.any(np.abs(t - ti) <= TIME_MATCH * max(1.0, abs(ti))):
            raise ValueError(f"times: {ti} is not an output time of the result (outputs: {t.tolist()})")
        if ti > reference.valid_until:
            raise ValueError(f"times: {ti} is past the reference's validity (t <= {reference.valid_until:.6g})")
    return chosen


def error(reference, result, *, quantity: str = "phi", times=None) -> ErrorNorms:
    """Error norms of ``result`` against an exact ``reference``.

    Parameters
    ----------
    reference : SteadyState, RiemannSolution or ManufacturedSolution
        From :func:`steady_state`, :func:`riemann` or :func:`manufactured`.
    result : Result
        A run of the same problem (physics, sizes and initial class volumes).
    quantity : {"phi", "sbar"}
        Compare the distribution or the mean size.
    times : sequence of float, optional
        Output times of ``result`` to compare; default the last output for
        a steady state, every output within the reference's validity otherwise.

    Returns
    -------
    ErrorNorms

    Raises
    ------
    ValueError
        If ``result`` does not solve the reference's problem, ``times`` are
        not its outputs, or, against a steady state, the run is not steady at
        the compared outputs: its steady criterion (``Result.steady_criterion``)
        must be at most its ``steady_tol`` where it was asked to stop at a
        steady state (1 % over it allowed), else at most 1e-8
        (:func:`~polyseg_mol.exact._steadiness.steady_threshold` says why).
    """
    if quantity not in QUANTITIES:
        raise ValueError(f"quantity: must be one of {', '.join(QUANTITIES)}, got {quantity!r}")
    if Physics.of(result.scene).problem != reference.physics.problem:
        raise ValueError("result: it solves a different problem from the reference (sizes, densities, "
                         "C, D, shear profile or extra terms differ)")
    problem = reference.incompatibility(result.scene)
    if problem:
        raise ValueError(f"result: {problem}")
    chosen = _compared_times(reference, result, times)
    nz = result.model.nz
    dz = result.model.grid.dz
    w = result.weights
    rows = [int(np.argmin(np.abs(result.t - ti))) for ti in chosen]
    if getattr(reference, "steady", False):
        _check_result_steady(result, rows)
    e = np.stack([result.phi[k] - reference.cell_averages(nz, ti) for k, ti in zip(rows, chosen, strict=True)])
    if quantity == "sbar":
        e = e @ (w * result.s)
        weights = np.ones(1)
        e = e[..., None]
    else:
        weights = w
    l1, l2, top = field_norms(e, weights, dz)
    return ErrorNorms(t=chosen, l1_t=l1, l2_t=l2, max_t=top, quantity=quantity, reference=reference.name)


def _check_result_steady(result, rows):
    steady_tol = result.options.get("steady_tol")
    note = ""
    if steady_tol is not None and result.t_steady is None:
        note = f"; it did not reach its steady_tol by t = {result.t[-1]:.6g}"
        if result.closest_steady is not None:
            low, when = result.closest_steady
            note += f" (its smallest criterion: {low:.3g} at t = {when:.6g})"
    check_steady(result.model, result.phi[rows], result.t[rows], steady_tol=steady_tol, note=note)
