"""Acceptance of ``solve(scene, error=...)``: the achieved time error and the cost against the cheapest setting.

For each scene and requested error (1e-3, 1e-5, 1e-7) the script runs
``pm.solve(scene, error=...)`` and measures

- the achieved time error: the largest max-norm ``|phi - ref|`` over the
  outputs against a converged reference on the same grid (``cvode-sparse``
  at rtol 1e-11, atol 1e-14);
- the chosen run's wall time (compilation excluded) and the total of the
  request (every attempt, the error estimates and the prediction, end to
  end in this process);
- the cheapest setting a work-precision study finds for that error:
  ``polyseg_mol.work_precision`` over the scene's candidate methods that
  have a measured error curve (those ``solve(error=...)`` chooses among)
  and a ladder of rtol 1e-3 ... 1e-9 (``atol = 1e-3 rtol``) or cfl 1, 0.5, one round, one worker
  process, the reference above, each method's wall time at the error
  interpolated in log-log between its points (``WorkPrecision.cost_at``).

The scenes: the refined paper scene (paper-fig2 with nz = 200, ns = 40, van
Albada) and fig4b with its t_end shortened from 30 to 8 (over the whole run the
reference itself fails at t = 9.76: without diffusion Newton stalls where
superbee switches branch at the sharp fronts).  The table goes to stdout and to
``comparisons/figures/error_requests.csv``::

    python comparisons/error_requests.py           # about 10 minutes on 2 cores
"""

from __future__ import annotations

import argparse
import math
import pathlib
import subprocess
import time
import warnings

import numpy as np

import polyseg_mol as pm
from polyseg_mol._run import run
from polyseg_mol.accuracy._auto import candidates
from polyseg_mol.accuracy._knowledge import known
from polyseg_mol.accuracy._request import ErrorRequestMissed
from polyseg_mol.integrators import get_integrator
from polyseg_mol.model._mixture import size_classes
from polyseg_mol.model._norms import largest_norm

ERRORS = (1e-3, 1e-5, 1e-7)
RTOLS = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9)
CFLS = (1.0, 0.5)
CSV = pathlib.Path(__file__).parent / "figures" / "error_requests.csv"


def scenes() -> dict:
    refined = pm.Scene.builtin("paper-fig2").override({"grid.nz": 200, "sizes.ns": 40,
                                                       "numerics.limiter": "vanalbada"})
    # fig4b to t = 8: over its built-in t_end = 30 the reference itself (cvode-sparse at rtol 1e-11) fails at
    # t = 9.76, Newton stalling where superbee switches branch at the sharp fronts (D = 0)
    return {"paper-fig2 nz=200 ns=40 vanalbada": refined, "fig4b t_end=8": pm.Scene.builtin("fig4b").replace(t_end=8.0)}


def achieved(result, reference) -> float:
    return largest_norm(result.phi - reference.phi, size_classes(result.scene).w, 1.0 / result.scene.nz, "max")


def request(scene, error, reference) -> dict:
    start = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ErrorRequestMissed)
        r = pm.solve(scene, error=error)
    total = time.perf_counter() - start
    setting = {k: v for k, v in r.choice.options.items() if k in ("rtol", "cfl")}
    return {"method": r.method, "setting": " ".join(f"{k} {v:.3g}" for k, v in setting.items()),
            "attempts": len(r.choice.attempts), "estimate": r.error_estimate.time.value,
            "achieved": achieved(r, reference), "wall": r.stats["wall_time"],
            "estimate_wall": r.stats.get("estimate_wall_time"), "total": total,
            "warned": any(issubclass(w.category, ErrorRequestMissed) for w in caught)}


def study(scene, reference, timeout):
    """The work-precision study over the candidates ``solve(error=...)`` chooses among (those with a
    measured error curve)."""
    methods = [c.method for c in candidates(scene) if known(c.method)]
    settings = {m: list(RTOLS if get_integrator(m).adaptive else CFLS) for m in methods}
    return pm.work_precision(scene, methods, settings=settings, reference=reference, repeats=1, workers=1,
                             timeout=timeout)


def cheapest(wp, error):
    """``(method and setting nearest below the error, wall time at the error)`` of the cheapest method."""
    costs = wp.cost_at(error)
    costs = costs[np.isfinite(costs["wall_min"])]
    if costs.empty:
        return "none reached it", math.nan
    method = costs["wall_min"].idxmin()
    rows = wp.table[(wp.table["method"] == method) & (wp.table["status"] == "ok") & (wp.table["error"] <= error)]
    near = rows.sort_values("wall_min").iloc[0] if len(rows) else None
    where = "" if near is None else f" ({near['setting']} {near['value']:.3g})"
    return f"{method}{where}, {costs.loc[method, 'bound']}", float(costs.loc[method, "wall_min"])


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--timeout", type=float, default=60.0, help="seconds a study point may run")
    args = parser.parse_args()
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    print(f"python comparisons/error_requests.py at {commit}")
    rows = []
    for name, scene in scenes().items():
        reference = run(scene, "cvode-sparse", None, 1e-11, 1e-14, None, None, {})
        for error in ERRORS:
            rows.append({"scene": name, "error": error, **request(scene, error, reference)})
        wp = study(scene, reference, args.timeout)
        for row in rows:
            if row["scene"] == name:
                row["cheapest"], row["cheapest_wall"] = cheapest(wp, row["error"])
                row["ratio"] = row["wall"] / row["cheapest_wall"]
    import pandas as pd

    table = pd.DataFrame(rows)
    CSV.parent.mkdir(exist_ok=True)
    table.to_csv(CSV, index=False)
    print("| scene | error | chosen | attempts | estimate | achieved | wall s | total s | cheapest (study) | "
          "its wall s | ratio |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        estimate = "none" if r["estimate"] is None else f"{r['estimate']:.2g}"
        print(f"| {r['scene']} | {r['error']:g} | {r['method']} {r['setting']} | {r['attempts']} | {estimate} | "
              f"{r['achieved']:.2g} | {r['wall']:.3g} | {r['total']:.3g} | {r['cheapest']} | "
              f"{r['cheapest_wall']:.3g} | {r['ratio']:.2f} |")
    met = sum(r["achieved"] <= r["error"] for r in rows)
    cheap = sum(r["ratio"] <= 2 for r in rows)
    print(f"achieved error at most the request: {met} of {len(rows)} ({100 * met / len(rows):.0f} %, target 90 %)")
    print(f"chosen run within 2x of the cheapest study setting: {cheap} of {len(rows)}")
    for r in rows:
        if r["achieved"] > r["error"]:
            print(f"not met: {r['scene']} error {r['error']:g}: achieved {r['achieved']:.3g}")
        if not r["ratio"] <= 2:
            print(f"not within 2x: {r['scene']} error {r['error']:g}: {r['ratio']:.2f}x")


if __name__ == "__main__":
    main()
