"""Stability maps: every method on a set of extreme scenes, each run classified.

Each (scene, method) runs in a worker process with a timeout and is put in
one class:

- ``ok``;
- ``mass`` / ``partition`` / ``negative``: an invariant violated beyond
  :data:`THRESHOLDS` (per-size volume change, ``max |sum_j phi_j w_j - 1|``,
  ``min phi`` relative to the initial maximum);
- ``nan``: the state became NaN or infinite;
- ``solver_error`` (with the solver's message), ``error`` (any other
  exception, e.g. a method that refuses the scene), ``timeout``, ``crashed``.

:func:`cfl_limits` measures the explicit schemes' stability limit in ``cfl``
per limiter, by bisection on blow-up or loss of positivity, against the TVD
bound ``cfl <= 1 / (1 + psi_max / 2)`` of forward Euler on a limited
reconstruction (``psi_max`` the limiter's largest value; 1 for upwind).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..problem._scene import Scene
from ._executors import executor as make_executor
from ._points import Point
from ._protocol import Study
from ._worker import check_quantities

THRESHOLDS = {"mass": 1e-8, "partition": 1e-6, "negative": 1e-10}
DEFAULT_METHODS = ("tvd", "tvd-ssprk3", "cvode", "cvode-sparse", "cvode-gmres", "ida", "scipy-bdf",
                   "diffrax-kvaerno5")
CLASSES = ("ok", "mass", "partition", "negative", "nan", "solver_error", "error", "timeout", "crashed")


def extreme_scenes() -> dict:
    """The built-in extreme set: name -> Scene (20 scenes)."""
    fig2 = Scene.builtin("paper-fig2").replace(outputs=None, t_end=10.0)
    bi = Scene.builtin("fig4b").replace(outputs=None, t_end=10.0)
    sharp = [{"top": 0.25, "s_range": [0.9, 1.0]}, {"top": 0.5, "s_range": [0.5, 0.6]},
             {"top": 0.75, "s_range": [0.9, 1.0]}, {"top": 1.0, "s_range": [0.5, 0.6]}]
    spikes = [{"top": (k + 1) / 10, "s_range": [0.5, 0.55] if k % 2 else [0.95, 1.0]} for k in range(10)]
    return {
        "bins D=0": fig2.replace(D=0.0),
        "D=10": fig2.replace(D=10.0, t_end=1.0),
        "C=100": fig2.replace(C=100.0, t_end=1.0),
        "bins down to s=0.01": fig2.replace(s_min=0.01, s_max=1.0, ns=10),
        "sizes 0.01 and 1": bi.replace(sizes=(0.01, 1.0), fractions=(0.5, 0.5), t_end=2.0),
        "ns=200, nz=5": fig2.replace(ns=200, nz=5),
        "nz=1000, ns=5": fig2.replace(nz=1000, ns=5, t_end=2.0),
        "nz=3": fig2.replace(nz=3),
        "nearly monodisperse 0.99-1": fig2.replace(s_min=0.99, s_max=1.0),
        "trace 1e-12": bi.replace(fractions=(1e-12, 1.0 - 1e-12)),
        "density contrast 100": bi.replace(sizes=(0.5, 1.0), density=(10.0, 0.1), fractions=(0.5, 0.5)),
        "sharp layers": fig2.replace(mixture="layered", layers=sharp),
        "t_end=1000": bi.replace(t_end=1000.0),
        "never steady (paper flux)": bi.replace(flux="paper", t_end=30.0),
        "uniform shear bimixture D=0": bi.replace(shear="uniform"),
        "densities, five bins": fig2.replace(ns=5, density=(100.0, 10.0, 1.0, 0.1, 0.01), D=0.0, t_end=2.0),
        "C=10": fig2.replace(C=10.0, t_end=2.0),
        "D=1": fig2.replace(D=1.0, t_end=2.0),
        "sizes 1e-4 and 1": bi.replace(sizes=(1e-4, 1.0), fractions=(0.5, 0.5), t_end=2.0),
        "spiky layers": fig2.replace(mixture="layered", layers=spikes, D=0.0),
    }


def classify(record: dict) -> str:
    """The class of one run's record (see the module docstring)."""
    status = record["status"]
    if status == "solver_error" and "NaN or infinite" in record["message"]:
        return "nan"
    if status != "ok":
        return status
    v = record["values"]
    if float(v["mass_error"]) > THRESHOLDS["mass"]:
        return "mass"
    if float(v["partition_error"]) > THRESHOLDS["partition"]:
        return "partition"
    if float(v["min_phi_relative"]) < -THRESHOLDS["negative"]:
        return "negative"
    return "ok"


def relative_min_phi(result):
    """``min phi / max phi(t = 0)`` over the steps' ends and outputs: below zero where a method lost
    positivity (a module-level function, so that worker processes can unpickle it)."""
    return result.invariants["min_phi_relative"]


@dataclass(repr=False)
class StabilityMap(Study):
    """The classification of every (scene, method): ``table`` (pandas DataFrame) and a heat map.

    Follows the :class:`~polyseg_mol.studies.Study` protocol.
    """

    table: object

    def grid(self):
        """Scene x method table of classes."""
        return self.table.pivot(index="scene", columns="method", values="class").loc[
            list(dict.fromkeys(self.table["scene"])), list(dict.fromkeys(self.table["method"]))]

    @property
    def attrs(self) -> dict:
        """``methods`` (comma-separated), the ``quantities`` classified and their thresholds
        (:data:`THRESHOLDS`, as ``threshold_<class>``)."""
        return {"methods": ", ".join(dict.fromkeys(self.table["method"])),
                "quantities": "mass_error, partition_error, min_phi_relative",
                **{f"threshold_{k}": v for k, v in THRESHOLDS.items()}}

    def plot(self, ax=None):
        """The heat map of classes, one colour per class; returns the Figure."""
        from ..io.plotting import draw_stability

        return draw_stability(self.grid(), CLASSES, ax=ax)


def stability(methods=DEFAULT_METHODS, scenes=None, *, timeout=60.0, workers=None, scheduler=None,
              progress=False) -> StabilityMap:
    """Run every method on every scene (default :func:`extreme_scenes`) and classify each run.

    Runs go to worker processes (or dask), ``timeout`` seconds each, so a run
    that hangs or kills its process is classified and the map goes on.
    """
    import pandas as pd

    from ..integrators import get_integrator
    from ..io._progress import point_counter

    scenes = extreme_scenes() if scenes is None else dict(scenes)
    methods = list(methods)
    for m in methods:
        get_integrator(m)
    quantities = check_quantities({"mass_error": "mass_error", "partition_error": "partition_error",
                                   "min_phi_relative": relative_min_phi})
    cells = [(name, m) for name in scenes for m in methods]
    points = [Point(index=(k,), values=cell, scene_toml=scenes[cell[0]].to_toml(), method=cell[1], solve=())
              for k, cell in enumerate(cells)]
    records = [None] * len(points)
    bar = point_counter(len(points), progress)

    def done(k, record):
        records[k] = record
        bar.update(1)

    try:
        make_executor(workers, scheduler, timeout).run(points, quantities, done)
    finally:
        bar.close()
    rows = []
    for (name, m), record in zip(cells, records, strict=True):
        v = record["values"]
        rows.append({"scene": name, "method": m, "class": classify(record), "message": record["message"],
                     "wall_time": record["stats"].get("wall_time", math.nan),
                     "steps": record["stats"].get("steps", math.nan),
                     "runtime_warnings": record["stats"].get("runtime_warnings", math.nan),
                     **{q: float(v[q]) if q in v else math.nan for q in quantities}})
    return StabilityMap(table=pd.DataFrame(rows))


def theoretical_cfl(limiter: str) -> float:
    """``1 / (1 + psi_max / 2)``: the TVD bound of forward Euler with ``limiter`` (1 for upwind)."""
    from ..model._limiters import get_limiter

    r = np.concatenate([np.linspace(0.0, 10.0, 100_001), np.geomspace(10.0, 1e6, 1001)])
    psi_max = float(np.max(get_limiter(limiter)(r, np)))
    return 1.0 / (1.0 + psi_max / 2.0)


def _stable(scene, method, cfl, steps) -> bool:
    """Whether ``steps`` steps at ``cfl`` stay finite and non-negative (beyond round-off).

    The stepper is driven directly, towards an end that never comes: the
    probe is a number of steps, not a run to ``t_end`` (whose predicted cost
    the integration loop would judge).
    """
    from ..integrators import get_integrator
    from ..integrators._loop import Run
    from ..model._model import model_and_initial_state

    model, phi0 = model_and_initial_state(scene)
    stepper = get_integrator(method)(model)
    stepper.settings.update(cfl=cfl, max_steps=math.inf)  # cfl past the option's (0, 1] on purpose
    stepper.run = Run(stepper, None)
    stepper.t = stepper.t_old = 0.0
    stepper.t_end = math.inf
    y0 = np.asarray(phi0, dtype=float).reshape(-1)
    stepper.start(y0, np.array([0.0]), math.inf, None, stepper.run)
    taken = 0
    while taken < steps:
        taken += stepper.advance(math.inf, steps - taken)
        if not np.all(np.isfinite(stepper.y)):
            return False
    return bool(np.min(stepper.y) >= -1e-12 * np.max(phi0))


def cfl_limits(limiters=None, *, scene=None, method="tvd", steps=200, tol=0.01, high=2.0):
    """Measured stability limit in ``cfl`` per limiter against the TVD bound, as a pandas DataFrame.

    ``scene`` defaults to the extreme set's ``sharp layers`` without diffusion,
    run for ``steps`` steps; the limit is bisected in ``(0, high]`` to ``tol``.
    """
    import pandas as pd

    from ..model._limiters import LIMITERS

    base = extreme_scenes()["sharp layers"].replace(D=0.0, t_end=1e6) if scene is None else scene
    rows = []
    for name in (limiters or list(LIMITERS)):
        sc = base.replace(limiter=name)
        lo, hi = 0.0, high
        if _stable(sc, method, hi, steps):
            lo = hi
        while hi - lo > tol and lo < high:
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if _stable(sc, method, mid, steps) else (lo, mid)
        rows.append({"limiter": name, "measured_cfl": lo, "tvd_bound": theoretical_cfl(name)})
    return pd.DataFrame(rows)
