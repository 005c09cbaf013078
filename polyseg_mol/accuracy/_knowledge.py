"""What the package measured of each method, and the predictions ``solve(scene, error=...)`` makes from it.

:data:`MEASURED` is the output of ``comparisons/accuracy_knowledge.py``
(the command and commit are in it): on one scene, for each adaptive
method over a ladder of ``rtol`` (``atol = 1e-3 rtol``) and each explicit
scheme over ``cfl``, the global error (largest max-norm ``|phi|`` error
over the outputs against a tight same-grid reference), the steps, and the
wall time per step and unknown; the adaptive methods' ladder again on
other scenes (``curves``).  The global error per unit ``rtol`` is not
1 and not constant (it grows as ``rtol`` falls, by a factor that differs
between scenes), so the ``rtol`` for an error is read off a central curve
(:func:`central`, the geometric mean over the scenes) and aimed
:data:`AIM` below the request, from the curves' scatter about it.

The predictions transfer the measurements to another scene under stated
assumptions, which the run's error estimate then checks:

- an adaptive method's error at a given ``rtol`` and its step count on
  another scene are those of the central curve, within the measured
  scatter, and its cost per step follows the unknowns ``nz * ns`` as
  measured on four grids (log-log between them, the smallest's overhead
  below them), plus the compilation a
  fresh process makes for the method (imports apart) on the measured grid
  nearest in size;
- an explicit scheme's steps are the ones it predicts itself
  (:func:`~polyseg_mol.accuracy._auto.explicit_steps`), and its error
  depends on the step ``dt = cfl / rate``: the measured error at the same
  ``dt``, extrapolated with the scheme's order beyond the measured steps.

Outside the measured range a curve is extended along its end slope.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

#: Pasted from ``python comparisons/accuracy_knowledge.py`` (the command and commit are its first entries).
MEASURED = {'command': 'python comparisons/accuracy_knowledge.py',
 'commit': '060e6a1',
 'scene': 'paper-fig2, nz = 50, ns = 20, limiter vanalbada, t in [0, 25]',
 'unknowns': 1000,
 't_end': 25.0,
 'rate': 39.18,
 'separated_rate': 52.9,
 'adaptive': {'cvode-gmres': {'rtol': [0.001, 0.0001, 1e-05, 1e-06, 1e-07, 1e-08, 1e-09],
                              'error': [0.000465, 6.81e-05, 1.34e-05, 1.85e-06, 6.81e-07, 3.07e-07, 3.03e-08],
                              'steps': [62, 97, 143, 251, 413, 551, 989],
                              'wall_per_step_unknown': [1.87e-06, 1.11e-06, 1.08e-06, 8.76e-07, 1.49e-06, 1.56e-06,
                                                        1.63e-06]},
              'cvode-sparse': {'rtol': [0.001, 0.0001, 1e-05, 1e-06, 1e-07, 1e-08, 1e-09],
                               'error': [0.0011, 0.000211, 6.74e-06, 1.3e-06, 6.85e-07, 2.34e-07, 2.25e-08],
                               'steps': [104, 144, 164, 213, 325, 518, 1000],
                               'wall_per_step_unknown': [3.04e-06, 3.35e-06, 2.3e-06, 1.29e-06, 1.21e-06, 1.13e-06,
                                                         1.78e-06]},
              'cvode': {'rtol': [0.001, 0.0001, 1e-05, 1e-06, 1e-07, 1e-08, 1e-09],
                        'error': [0.00111, 0.000214, 6.75e-06, 1.42e-06, 4.76e-07, 2.07e-07, 3.3e-08],
                        'steps': [105, 144, 165, 212, 328, 584, 1018],
                        'wall_per_step_unknown': [1.35e-06, 1.17e-06, 1.2e-06, 1.1e-06, 1.14e-06, 9.92e-07,
                                                  9.47e-07]},
              'scipy-bdf': {'rtol': [0.001, 0.0001, 1e-05, 1e-06, 1e-07, 1e-08, 1e-09],
                            'error': [0.000827, 0.000112, 1.54e-05, 2.47e-06, 1.1e-06, 2.61e-07, 5.92e-08],
                            'steps': [52, 75, 110, 167, 275, 488, 936],
                            'wall_per_step_unknown': [4.26e-06, 3.37e-06, 4.45e-06, 5.61e-06, 9.14e-06, 2.52e-06,
                                                      7.05e-06]}},
 'explicit': {'tvd': {'cfl': [1.0, 0.5, 0.25],
                      'error': [0.00469, 0.00234, 0.00117],
                      'steps': [1175, 2349, 4697],
                      'wall_per_step_unknown': [3.33e-07, 4.23e-07, 3.46e-07]},
              'tvd-ssprk2': {'cfl': [1.0, 0.5, 0.25],
                             'error': [0.00051, 1.03e-05, 2.56e-06],
                             'steps': [1175, 2349, 4697],
                             'wall_per_step_unknown': [7.14e-07, 5.96e-07, 9.79e-07]},
              'tvd-ssprk3': {'cfl': [1.0, 0.5, 0.25],
                             'error': [1.43e-06, 1.75e-07, 2.23e-08],
                             'steps': [1175, 2349, 4697],
                             'wall_per_step_unknown': [1.18e-06, 9.55e-07, 8.22e-07]}},
 'curves': {'paper-fig2 nz=200 ns=40 vanalbada, t in [0, 25]': {'unknowns': 8000,
                                                                'cvode-gmres': {'rtol': [0.001, 0.0001, 1e-05, 1e-06,
                                                                                         1e-07, 1e-08, 1e-09],
                                                                                'error': [0.000664, 0.000163,
                                                                                          8.54e-06, 6.03e-07,
                                                                                          1.48e-07, 5.24e-08,
                                                                                          9.14e-09],
                                                                                'steps': [71, 100, 162, 229, 337, 754,
                                                                                          1280],
                                                                                'wall_per_step_unknown': [6.49e-07,
                                                                                                          6.13e-07,
                                                                                                          5.61e-07,
                                                                                                          5.26e-07,
                                                                                                          4.9e-07,
                                                                                                          4.32e-07,
                                                                                                          3.87e-07]},
                                                                'cvode-sparse': {'rtol': [0.001, 0.0001, 1e-05, 1e-06,
                                                                                          1e-07, 1e-08, 1e-09],
                                                                                 'error': [0.00114, 0.000345,
                                                                                           5.25e-06, 3.12e-06,
                                                                                           3.04e-07, 4.21e-08,
                                                                                           2.39e-08],
                                                                                 'steps': [91, 135, 185, 244, 322,
                                                                                           558, 1137],
                                                                                 'wall_per_step_unknown': [2.91e-06,
                                                                                                           3.92e-06,
                                                                                                           3.16e-06,
                                                                                                           2.63e-06,
                                                                                                           2.14e-06,
                                                                                                           1.5e-06,
                                                                                                           1.59e-06]},
                                                                'cvode': {'rtol': [0.001, 0.0001, 1e-05, 1e-06, 1e-07,
                                                                                   1e-08, 1e-09],
                                                                          'error': [0.00119, 0.00017, 5.52e-06,
                                                                                    4.2e-06, 3.04e-07, 3.41e-08,
                                                                                    2.29e-08],
                                                                          'steps': [89, 135, 208, 240, 320, 569,
                                                                                    1107],
                                                                          'wall_per_step_unknown': [2.93e-06,
                                                                                                    3.06e-06,
                                                                                                    2.94e-06,
                                                                                                    1.85e-06,
                                                                                                    1.65e-06,
                                                                                                    1.59e-06,
                                                                                                    1.51e-06]}},
            'fig4b nz=40, t in [0, 4]': {'unknowns': 80,
                                         'cvode-gmres': {'rtol': [0.001, 0.0001, 1e-05, 1e-06, 1e-07, 1e-08, 1e-09],
                                                         'error': [0.0026, 0.000285, 4.91e-05, 4.93e-06, 6.77e-07,
                                                                   1.36e-07, 1.58e-08],
                                                         'steps': [264, 384, 557, 912, 1503, 2572, 4260],
                                                         'wall_per_step_unknown': [1.14e-05, 1.07e-05, 9.89e-06,
                                                                                   8.82e-06, 9.25e-06, 8.78e-06,
                                                                                   8.78e-06]},
                                         'cvode-sparse': {'rtol': [0.001, 0.0001, 1e-05, 1e-06, 1e-07, 1e-08, 1e-09],
                                                          'error': [0.00158, 0.000333, 4.68e-05, 4.57e-06, 6.6e-07,
                                                                    1.1e-07, 1.88e-08],
                                                          'steps': [301, 394, 627, 956, 1526, 2564, 4195],
                                                          'wall_per_step_unknown': [3.71e-05, 3.2e-05, 2.45e-05,
                                                                                    2e-05, 2.26e-05, 2.74e-05,
                                                                                    3.07e-05]},
                                         'cvode': {'rtol': [0.001, 0.0001, 1e-05, 1e-06, 1e-07, 1e-08, 1e-09],
                                                   'error': [0.00134, 0.000277, 4.68e-05, 4.57e-06, 7.27e-07,
                                                             1.01e-07, 1.73e-08],
                                                   'steps': [286, 419, 633, 970, 1524, 2587, 4251],
                                                   'wall_per_step_unknown': [5.75e-06, 5.11e-06, 4.54e-06, 3.87e-06,
                                                                             4.08e-06, 4.39e-06, 3.59e-06]},
                                         'scipy-bdf': {'rtol': [0.001, 0.0001, 1e-05, 1e-06, 1e-07, 1e-08, 1e-09],
                                                       'error': [0.00123, 0.000201, 4.02e-05, 4.47e-06, 6.01e-07,
                                                                 5.57e-08, 6.43e-09],
                                                       'steps': [245, 356, 528, 864, 1465, 2495, 4106],
                                                       'wall_per_step_unknown': [1.98e-05, 1.74e-05, 1.52e-05,
                                                                                 1.54e-05, 1.21e-05, 1.11e-05,
                                                                                 1.12e-05]}}},
 'scaling': {'scene': 'paper-fig2, limiter vanalbada, t in [0, 1]',
             'grids': [[20, 2], [200, 40]],
             'unknowns': [40, 8000],
             'wall_per_step': {'cvode-gmres': [0.000796, 0.00258],
                               'cvode-sparse': [0.00294, 0.0235],
                               'cvode': [0.000316, 0.0189],
                               'scipy-bdf': [0.000683, 0.0269],
                               'tvd': [0.000196, 0.000175],
                               'tvd-ssprk2': [0.000341, 0.000302],
                               'tvd-ssprk3': [0.000478, 0.000254]}},
 'first_use': {'cvode-gmres': {1000: 0, 8000: 0},
               'cvode-sparse': {1000: 0.382, 8000: 0.708},
               'cvode': {1000: 0, 8000: 0},
               'scipy-bdf': {1000: 0, 8000: 0},
               'tvd': {1000: 0, 8000: 0.47},
               'tvd-ssprk2': {1000: 0, 8000: 0.466},
               'tvd-ssprk3': {1000: 0, 8000: 0.472}}}

#: The largest ``cfl`` an explicit scheme is given (its TVD bound under every limiter).
MAX_CFL = 1.0
#: The tightest ``rtol`` chosen; below it the methods' own floating-point noise dominates.
MIN_RTOL = 1e-11
#: ``atol`` over ``rtol``, as the work-precision study runs the methods.
ATOL_RATIO = 1e-3


class Prediction(NamedTuple):
    """A method's predicted setting for a requested error and what it is predicted to cost.

    Attributes
    ----------
    method : str
    setting : str
        ``"rtol"`` or ``"cfl"``.
    value : float
        The setting's value.
    error : float
        The predicted global error at that setting.
    steps : float
        The predicted steps.
    cost : float
        The predicted seconds: the steps times the predicted cost per step,
        plus the method's compilation in a fresh process.
    """

    method: str
    setting: str
    value: float
    error: float
    steps: float
    cost: float

    @property
    def options(self) -> dict:
        """The run's accuracy options."""
        if self.setting == "cfl":
            return {"cfl": self.value}
        return {"rtol": self.value, "atol": float(f"{ATOL_RATIO * self.value:.3g}")}


def known(method: str) -> bool:
    """Whether :data:`MEASURED` has the method."""
    return method in MEASURED["adaptive"] or method in MEASURED["explicit"]


def _loglog(x, xs, ys):
    """``y(x)`` interpolated in log-log through the points (``xs`` increasing), extended along the end slopes."""
    lx, ly = np.log(np.asarray(xs, float)), np.log(np.asarray(ys, float))
    t = math.log(x)
    if t < lx[0]:
        slope = (ly[1] - ly[0]) / (lx[1] - lx[0])
        return float(math.exp(ly[0] + slope * (t - lx[0])))
    if t > lx[-1]:
        slope = (ly[-1] - ly[-2]) / (lx[-1] - lx[-2])
        return float(math.exp(ly[-1] + slope * (t - lx[-1])))
    return float(math.exp(np.interp(t, lx, ly)))


def _increasing(data, key):
    """``data[key]`` and ``data["error"]``, ``data["steps"]`` in the order of increasing ``key``."""
    order = np.argsort(data[key])
    return (np.asarray(data[key], float)[order], np.asarray(data["error"], float)[order],
            np.asarray(data["steps"], float)[order])


def exponent(method: str) -> float:
    """The method's proportionality exponent: the least-squares slope of log error against log rtol over its
    central curve (or log cfl over its measured points), what :func:`solve_to_error` tightens with after a miss."""
    if method in MEASURED["adaptive"]:
        x, e, _ = central(method)
    else:
        x, e, _ = _increasing(MEASURED["explicit"][method], "cfl")
    slope = float(np.polyfit(np.log(x), np.log(e), 1)[0])
    return max(slope, 0.3)  # a flat curve would ask for an absurd tightening


def step_cost(method: str, unknowns: int) -> float:
    """Predicted seconds per step at ``unknowns``: interpolated in log-log between the measured grids (each
    ladder's median, on the ladder's scene and those of ``MEASURED["curves"]``, and the runs of
    ``MEASURED["scaling"]``; the geometric mean where several share a size), constant below the smallest (a
    step's overhead) and extended along the last slope above the largest."""
    table = MEASURED["adaptive"].get(method) or MEASURED["explicit"][method]
    points = {MEASURED["unknowns"]: [float(np.median(table["wall_per_step_unknown"])) * MEASURED["unknowns"]]}
    for curve in MEASURED.get("curves", {}).values():
        if method in curve:
            n = int(curve["unknowns"])
            points.setdefault(n, []).append(float(np.median(curve[method]["wall_per_step_unknown"])) * n)
    scaling = MEASURED.get("scaling", {})
    for n, c in zip(scaling.get("unknowns", ()), scaling.get("wall_per_step", {}).get(method, ()), strict=False):
        points.setdefault(int(n), []).append(float(c))
    points = {n: float(np.exp(np.mean(np.log(c)))) for n, c in points.items()}
    sizes = sorted(points)
    if unknowns <= sizes[0] or len(sizes) == 1:
        return points[sizes[0]] * (1.0 if unknowns <= sizes[0] else unknowns / sizes[0])
    return _loglog(unknowns, sizes, [points[n] for n in sizes])


def first_use(method: str, unknowns: int) -> float:
    """Seconds a fresh process compiles for the method (imports apart), as measured on the grid nearest to
    ``unknowns`` (by their ratio): the back end, and so what is compiled, depends on the size."""
    measured = MEASURED.get("first_use", {}).get(method)
    if not measured:
        return 0.0
    sizes = sorted(int(n) for n in measured)
    nearest = min(sizes, key=lambda n: abs(math.log(unknowns / n)))
    return float(measured[nearest])


def curves(method: str) -> list[tuple]:
    """The method's measured ``(rtol, error, steps)`` on each scene (the ladder's and those of
    ``MEASURED["curves"]``), each in the order of increasing ``rtol``."""
    tables = [MEASURED["adaptive"][method]]
    tables += [c[method] for c in MEASURED.get("curves", {}).values() if method in c]
    return [_increasing(t, "rtol") for t in tables]


def central(method: str) -> tuple:
    """The method's central curve ``(rtol, error, steps)``: at each ``rtol`` of the ladder the geometric mean
    of the error and of the steps over the scenes measured there (each scene's curve interpolated in
    log-log at the ladder's ``rtol``)."""
    measured = curves(method)
    rtol = measured[0][0]
    error = np.exp(np.mean([[math.log(_loglog(r, x, e)) for r in rtol] for x, e, _ in measured], axis=0))
    steps = np.exp(np.mean([[math.log(_loglog(r, x, n)) for r in rtol] for x, _, n in measured], axis=0))
    return rtol, error, steps


def scatter() -> float:
    """The geometric standard deviation of the measured errors about the central curves: ``exp`` of the root
    mean square of ``log(error / central)`` over the adaptive methods, the ladder's ``rtol`` and the scenes,
    each (method, ``rtol``) group of ``k`` scenes counting ``k - 1`` degrees of freedom (its mean is fitted)."""
    squares, dof = 0.0, 0
    for method in MEASURED["adaptive"]:
        measured = curves(method)
        rtol, mid, _ = central(method)
        for x, e, _ in measured:
            squares += sum(math.log(_loglog(r, x, e) / m) ** 2 for r, m in zip(rtol, mid, strict=True))
        dof += (len(measured) - 1) * len(rtol)
    return math.exp(math.sqrt(squares / dof)) if dof else 2.0


#: The predicted error an adaptive method aims at, as a fraction of the request: one geometric standard
#: deviation (:func:`scatter`) below it, so that a scene like the measured ones meets it about five times in
#: six on the first run; the run's own estimate and one tightening catch the rest.
AIM = 1.0 / scatter()


def predict_adaptive(method: str, error: float, unknowns: int) -> Prediction | None:
    """The ``rtol`` whose central error curve (:func:`central`) gives ``error``, its steps and cost; None where
    it would need an ``rtol`` below :data:`MIN_RTOL`.

    The curve is made non-decreasing in ``rtol`` (the error at an ``rtol`` taken as the largest at or below
    it), so that a bump left in the mean errs on the accurate side.
    """
    rtol, e, steps = central(method)
    envelope = np.maximum.accumulate(e)
    keep = np.concatenate([[True], np.diff(envelope) > 0])
    value = min(_loglog(error, envelope[keep], rtol[keep]), float(rtol[-1]))
    if value < MIN_RTOL:
        return None
    value = float(f"{value:.3g}")
    n = _loglog(value, rtol, steps)
    cost = n * step_cost(method, unknowns) + first_use(method, unknowns)
    return Prediction(method, "rtol", value, _loglog(value, rtol[keep], envelope[keep]), n, cost)


def predict_explicit(method: str, error: float, unknowns: int, steps_at_cfl1: float, rate: float,
                     max_steps: int) -> Prediction | None:
    """The ``cfl`` (at most :data:`MAX_CFL`) whose step gives ``error``, its steps and cost.

    ``steps_at_cfl1`` is the scheme's own step prediction at ``cfl = 1`` on the scene, ``rate`` the scene's
    explicit step rate (the larger of the initial and the separated mixture's).  None where the steps would
    exceed ``max_steps``.
    """
    table = MEASURED["explicit"][method]
    cfl, e, _ = _increasing(table, "cfl")
    measured_rate = max(MEASURED["rate"], MEASURED["separated_rate"])
    dt_measured = cfl / measured_rate
    # the step this scene takes at cfl = 1, in the measured scene's cfl: same dt, same error
    equivalent = (MAX_CFL / rate) * measured_rate
    at_max = _loglog(equivalent, cfl, e)
    if at_max <= error:
        value = MAX_CFL
        predicted = at_max
    else:
        order = _order(dt_measured, e)
        value = MAX_CFL * (error / at_max) ** (1.0 / order)
        predicted = error
    steps = steps_at_cfl1 / value
    if steps > max_steps:
        return None
    cost = steps * step_cost(method, unknowns) + first_use(method, unknowns)
    return Prediction(method, "cfl", float(f"{value:.3g}"), predicted, steps, cost)


def _order(dt, e) -> float:
    """The observed order between the two smallest measured steps (at least 1)."""
    return max(float(math.log(e[1] / e[0]) / math.log(dt[1] / dt[0])), 1.0)
