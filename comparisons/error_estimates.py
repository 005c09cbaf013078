"""Error estimates against true errors: the study behind the table in docs/verification.md.

(a) Exact references -- the uniform-shear bimixture steady state, the paper
scene's steady state (``exact.steady_state``), a Riemann problem (a fan
between pure coarse grains below and pure fines above) before its waves
reach a wall (``exact.riemann``), the manufactured ``drift`` and
``breathing`` solutions (``exact.manufactured``): the estimated TOTAL error
(time + space) of each run against its true error, ``exact.error``'s max
norm of phi (for a steady reference at the last output; a run whose steady
criterion is above ``exact.error``'s threshold there is compared directly
with the reference's cell averages and marked ``*``); the Riemann fan once
more in the L1 norm.

(b) Extreme scenes (``polyseg_mol.studies.extreme_scenes()``, :data:`EXTREMES`,
with ``t_end`` cut to :data:`EXTREME_T_END` and outputs at its half and end):
the TIME estimate against the true time error, the difference from a
converged run on the same grid (:data:`REFERENCE`).  True errors below
:data:`REFERENCE_FLOOR` are under the reference's own accuracy and are
counted apart.

Methods: tvd and tvd-ssprk3 at cfl 0.4 and 0.2; cvode, cvode-sparse,
cvode-gmres and scipy-bdf at rtol 1e-4, 1e-6, 1e-8 (atol = rtol * 1e-6).
One process, serially.

    python comparisons/error_estimates.py [--csv comparisons/figures/error_estimates.csv] [--only a|b]
"""

from __future__ import annotations

import argparse
import csv
import math
import time

import numpy as np

import polyseg_mol as pm
from polyseg_mol import exact
from polyseg_mol.model._norms import largest_norm
from polyseg_mol.studies import extreme_scenes

SETTINGS = ([("tvd", {"cfl": c}) for c in (0.4, 0.2)] + [("tvd-ssprk3", {"cfl": c}) for c in (0.4, 0.2)]
            + [(m, {"rtol": r, "atol": r * 1e-6}) for m in ("cvode", "cvode-sparse", "cvode-gmres", "scipy-bdf")
               for r in (1e-4, 1e-6, 1e-8)])
REFERENCE = ("cvode-sparse", {"rtol": 1e-11, "atol": 1e-14})
REFERENCE_FLOOR = 1e-9
EXTREME_T_END = 1.0
EXTREMES = {  # name -> t_end where it must be shorter than EXTREME_T_END (an explicit step bound)
    "bins D=0": None, "D=10": 0.05, "D=1": 0.2, "bins down to s=0.01": None, "ns=200, nz=5": None,
    "nz=3": None, "nearly monodisperse 0.99-1": None, "trace 1e-12": None, "density contrast 100": None,
    "sharp layers": None, "uniform shear bimixture D=0": None, "spiky layers": None,
}
#: left out: "C=100" (its reference alone took 28 s to t = 0.01), "sizes 0.01 and 1" and "sizes 1e-4 and 1"
#: (the reference stagnates), "nz=1000, ns=5", "t_end=1000", "C=10", "never steady (paper flux)" (cost)


def exact_scenes():
    """name -> (scene, reference) of part (a)."""
    bimixture = pm.Scene(name="uniform-shear bimixture steady", sizes=(0.5, 1.0), mixture="fractions",
                         fractions=(0.4, 0.6), C=1.0, D=0.05, shear="uniform", limiter="vanalbada", nz=20,
                         t_end=12.0, outputs=[0.0, 12.0])
    paper = pm.Scene.builtin("paper-fig2").replace(name="paper steady", outputs=[0.0, 25.0])
    layers = [{"top": 0.5, "fractions": [0.0, 1.0]}, {"top": 1.0, "fractions": [1.0, 0.0]}]
    fan = pm.Scene(name="riemann fan", sizes=(0.5, 1.0), mixture="layered", layers=layers, C=1.0, D=0.0,
                   shear="uniform", nz=40, t_end=0.4, outputs=[0.0, 0.2, 0.4])
    made = {name: pm.Scene(name=f"manufactured {name}", s_min=0.5, s_max=1.0, ns=3, C=0.5, D=0.02,
                           manufactured=name, t_end=0.5, outputs=[0.0, 0.25, 0.5], nz=32, limiter="vanalbada")
            for name in ("drift", "breathing")}
    return {"bimixture steady": (bimixture, exact.steady_state(bimixture)),
            "paper steady": (paper, exact.steady_state(paper)),
            "riemann fan": (fan, exact.riemann(fan)),
            **{f"manufactured {k}": (s, exact.manufactured(s)) for k, s in made.items()}}


def solve(scene, method, options):
    options = dict(options)
    return pm.solve(scene, method, rtol=options.pop("rtol", None), atol=options.pop("atol", None), **options)


def true_error(reference, result, norm="max"):
    """``(error, mark)`` in ``norm``: exact.error's, or for a run not steady by its criterion the direct
    comparison."""
    try:
        return getattr(exact.error(reference, result), norm), ""
    except ValueError:
        e = result.phi[-1] - reference.cell_averages(result.model.nz, result.t[-1])
        return largest_norm(e[None], result.weights, result.model.grid.dz, norm), "*"


def setting(options):
    return " ".join(f"{k}={v:g}" for k, v in options.items() if k != "atol")


def case(rows, part, scene_name, result, options, true, estimate, mark=""):
    ratio = None if estimate is None or true == 0 else estimate / true
    part_runs = result.error_estimate.time.runs
    steps = sum(x["steps"] or 0 for x in part_runs) / result.stats["steps"] if result.stats.get("steps") else None
    cost = result.stats["estimate_time_cost"]
    rows.append({"part": part, "scene": scene_name, "method": result.method, "setting": setting(options),
                 "true": true, "estimated": estimate, "ratio": ratio, "time_cost": cost, "steps_ratio": steps,
                 "mark": mark})
    show = lambda v: "none" if v is None else f"{v:.3g}"  # noqa: E731
    print(f"{part} {scene_name:30s} {result.method:13s} {setting(options):10s} true {show(true)}{mark:1s} "
          f"estimated {show(estimate)} ratio {show(ratio)} cost {show(cost)} steps {show(steps)}", flush=True)


def failed(rows, part, scene_name, method, options, exc):
    rows.append({"part": part, "scene": scene_name, "method": method, "setting": setting(options),
                 "true": None, "estimated": None, "ratio": None, "time_cost": None, "steps_ratio": None,
                 "mark": f"run failed: {type(exc).__name__}"})
    print(f"{part} {scene_name:30s} {method:13s} {setting(options):10s} run failed: {type(exc).__name__}: "
          f"{str(exc).splitlines()[0][:100]}", flush=True)


def attempt(rows, part, scene_name, scene, method, options):
    """The run, or None with the failure recorded."""
    try:
        return solve(scene, method, options)
    except (pm.SolverError, ValueError) as exc:
        failed(rows, part, scene_name, method, options, exc)
        return None


def part_a(rows):
    """Every exact reference in the max norm; the Riemann fan also in L1 (its max-norm error at the fan's
    kinks falls too slowly with the grid for an estimate from coarser grids, which then gives no number)."""
    references = exact_scenes()
    cases = [(name, scene, reference, "max") for name, (scene, reference) in references.items()]
    cases.append(("riemann fan (L1)", *references["riemann fan"], "l1"))
    for name, scene, reference, norm in cases:
        for method, options in SETTINGS:
            r = attempt(rows, "a", name, scene, method, options)
            if r is None:
                continue
            r = pm.estimate_error(r, norm=norm)
            true, mark = true_error(reference, r, norm)
            case(rows, "a", name, r, options, true, r.error_estimate.total, mark)


def part_b(rows):
    scenes = extreme_scenes()
    for name, t_end in EXTREMES.items():
        t_end = t_end or EXTREME_T_END
        scene = scenes[name].replace(t_end=t_end, outputs=[0.0, t_end / 2, t_end])
        begin = time.perf_counter()
        ref = attempt(rows, "b", name, scene, *REFERENCE)
        if ref is None:
            continue
        for method, options in SETTINGS:
            r = attempt(rows, "b", name, scene, method, options)
            if r is None:
                continue
            r = pm.estimate_error(r, parts=("time",))
            true = largest_norm(r.phi - ref.phi, r.weights, r.model.grid.dz, "max")
            mark = "<" if true < REFERENCE_FLOOR else ""
            case(rows, "b", name, r, options, true, r.error_estimate.time.value, mark)
        print(f"  ({name}: {time.perf_counter() - begin:.0f} s)", flush=True)


def summary(rows, part):
    done = [r for r in rows if r["part"] == part and r["true"] is not None]
    measurable = [r for r in done if r["mark"] != "<"]
    within = [r for r in measurable if r["ratio"] is not None and 1 / 3 <= r["ratio"] <= 3]
    ratios = [r["ratio"] for r in measurable if r["ratio"] is not None]
    costs = [r["time_cost"] for r in done if r["time_cost"] is not None]
    missing = sum(r["estimated"] is None for r in measurable)
    print(f"part {part}: {len(done)} cases ({len(done) - len(measurable)} with a true error under the reference's "
          f"accuracy, left out), {sum(r['true'] is None for r in rows if r['part'] == part)} runs failed")
    if measurable:
        print(f"  within 3x: {len(within)}/{len(measurable)} = {len(within) / len(measurable):.1%}; "
              f"no number: {missing}; smallest ratio {min(ratios, default=math.nan):.3g}; "
              f"largest ratio {max(ratios, default=math.nan):.3g}")
    if costs:
        steps = [r["steps_ratio"] for r in done if r["steps_ratio"] is not None]
        print(f"  time-part cost (wall time over the run's): median {np.median(costs):.2f}, largest "
              f"{max(costs):.2f}; above 1.5: {sum(c > 1.5 for c in costs)}/{len(costs)}; in steps: median "
              f"{np.median(steps):.2f}, largest {max(steps):.2f}")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--csv", help="write the cases to this file")
    parser.add_argument("--only", choices=("a", "b"))
    args = parser.parse_args(argv)
    start = time.perf_counter()
    rows = []
    if args.only in (None, "a"):
        part_a(rows)
    if args.only in (None, "b"):
        part_b(rows)
    for part in ("a", "b"):
        summary(rows, part)
    print(f"wall time {time.perf_counter() - start:.0f} s")
    if args.csv:
        with open(args.csv, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)


if __name__ == "__main__":
    import warnings

    warnings.simplefilter("ignore", RuntimeWarning)
    main()
