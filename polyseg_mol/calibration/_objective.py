"""The objective of a fit: weighted residuals and their exact Jacobian at a parameter point.

One :func:`~polyseg_mol.calibration.sensitivity` run per scene gives both,
mapped to the table's rows by :mod:`._data`; they are cached by the point,
since the optimiser asks for the residuals and the Jacobian apart.  With
``phi`` read as a bin's volume fraction ``phi_j w_j`` the weights' tangents
enter too (``s_min``/``s_max`` move them).  :func:`refitter` gives the
profile likelihood its refits of the other parameters.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np

from ._data import Observations
from ._parameters import problem_of, with_values
from ._sensitivity import sensitivity

STEADY_TOL = 0.01  #: the paper's criterion for a segregation time


class Objective:
    """The weighted residuals and their exact Jacobian at a parameter point, one sensitivity run per scene."""

    def __init__(self, scenes, params, obs: Observations, method, rtol, atol, cfl):
        self.scenes, self.params, self.obs = scenes, params, obs
        self.options = {"method": method, "rtol": rtol, "atol": atol, "cfl": cfl}
        self.solves = self.jacobians = 0
        self._cache: OrderedDict = OrderedDict()

    def __call__(self, x):
        key = tuple(float(v) for v in x)
        if key not in self._cache:
            self._cache[key] = self._evaluate(np.asarray(key))
            while len(self._cache) > 16:
                self._cache.popitem(last=False)
        return self._cache[key]

    def residuals(self, x):
        return self(x)[0]

    def jacobian(self, x):
        self.jacobians += 1
        return self(x)[1]

    def _evaluate(self, x):
        obs = self.obs
        model = np.empty(obs.observed.shape)
        jac = np.empty((model.size, len(x)))
        for group in obs.groups:
            scene = with_values(self.scenes[group.scene], self.params[group.scene], x)
            if obs.quantity == "segregation_time":
                sens = sensitivity(scene, self.params[group.scene], quantity=obs.quantity, tol=STEADY_TOL,
                                   **self.options)
            else:
                sens = sensitivity(scene, self.params[group.scene], quantity=obs.quantity, t_eval=group.times,
                                   **self.options)
            self.solves += 1
            value, deriv = sens.value, sens.derivatives
            if obs.quantity == "phi" and obs.convention == "fraction" and scene.sizes is None:
                problem = problem_of(scene, self.params[group.scene])
                w = problem.p["w"]
                dw = np.stack([problem.sizes_tangent(k)[1] for k in range(len(x))])
                value, deriv = value * w, deriv * w + value[None] * dw[:, None, None, :]
            model[group.rows] = group.values(value)
            jac[group.rows] = group.jacobian(deriv)
        return (model - obs.observed) / obs.sigma, jac / obs.sigma[:, None], model


def refitter(objective, lower, upper):
    """``refit(k, value, start) -> (chi2, x)``: the other parameters refitted with ``x[k] = value``."""
    from scipy.optimize import least_squares

    def refit(k, value, start):
        x = np.array(start, dtype=float)
        x[k] = value
        others = np.flatnonzero(np.arange(len(x)) != k)
        if others.size:
            def full(xo):
                y = x.copy()
                y[others] = xo
                return y

            inner = np.clip(x[others], lower[others], upper[others])
            res = least_squares(lambda xo: objective.residuals(full(xo)), inner,
                                jac=lambda xo: objective.jacobian(full(xo))[:, others],
                                bounds=(lower[others], upper[others]), method="trf", x_scale="jac")
            x = full(res.x)
        r = objective.residuals(x)
        return float(r @ r), x

    return refit
