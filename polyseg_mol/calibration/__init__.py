"""Calibration: derivatives of runs with respect to scene parameters, and fits of them to data.

- :func:`sensitivity`: the derivatives of phi, sbar or the segregation time
  with respect to ``C``, ``D``, a size, a fraction or a density, by the
  forward sensitivity equations (``cvode``) or by automatic differentiation
  of the compiled TVD loop.
- :func:`fit`: weighted least squares of named parameters to a table of
  observations, with exact Jacobians, standard errors, correlations,
  identifiability and, on request, profile-likelihood intervals.

docs/calibration.md is the tutorial.
"""

from typing import TYPE_CHECKING

from .._lazy import lazy

__all__ = ["Fit", "Sensitivity", "fit", "sensitivity"]

__getattr__, __dir__ = lazy(__name__, {
    "Sensitivity": "._sensitivity", "sensitivity": "._sensitivity", "Fit": "._fit_record", "fit": "._fit",
})

if TYPE_CHECKING:
    from ._fit import fit
    from ._fit_record import Fit
    from ._sensitivity import Sensitivity, sensitivity
