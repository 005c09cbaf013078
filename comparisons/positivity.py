"""Positivity and failures of every method at the extremes, and what ``nonnegative=True`` changes.

Runs the stability study's eight methods at default settings, and
``cvode``, ``cvode-sparse`` and ``cvode-gmres`` with ``nonnegative=True``
(the conservative positivity correction), on the layered-sharp scene (three
sizes in four sharp layers, no diffusion) and on the scenes of
``polyseg_mol.studies.extreme_scenes()`` where the unconstrained runs dip
furthest (:data:`SCENES`; ``--all``: all 20).  Each run goes to one worker
process with a timeout; the table gives each run's class (the stability
study's), the exception of a failed run, its number of RuntimeWarnings, and
for a completed run its mass error, partition error, smallest phi relative
to the largest phi at t = 0 and the solver's restarts.

    python comparisons/positivity.py [--all] [--timeout 120] [--workers 1] [--csv figures/positivity.csv]
"""

from __future__ import annotations

import argparse
import math
from collections import Counter

import polyseg_mol as pm
from polyseg_mol.studies import extreme_scenes
from polyseg_mol.studies._executors import executor
from polyseg_mol.studies._points import Point
from polyseg_mol.studies._stability import DEFAULT_METHODS, classify, relative_min_phi

CONSTRAINED = ("cvode", "cvode-sparse", "cvode-gmres")
#: the extreme scenes run by default: sharp fronts without diffusion, density contrasts, wide size ratios
SCENES = ("sharp layers", "spiky layers", "density contrast 100", "densities, five bins", "sizes 0.01 and 1",
          "uniform shear bimixture D=0")


def layered_sharp():
    """The sharpest positivity scene: sizes 0.3, 0.6, 1 in four sharp layers, C = 1, D = 0, nz = 40, t_end = 10."""
    return pm.Scene(name="layered-sharp", nz=40, sizes=(0.3, 0.6, 1.0), mixture="layered",
                    layers=[{"top": 0.25, "fractions": [0, 0, 1]}, {"top": 0.5, "fractions": [0, 1, 0]},
                            {"top": 0.75, "fractions": [1, 0, 0]}, {"top": 1.0, "fractions": [0, 0, 1]}],
                    C=1.0, D=0.0, t_end=10.0)


def cells(every=False):
    """(scene name, Scene, method, solve settings) of every run; ``every``: all the extreme scenes."""
    extreme = extreme_scenes()
    scenes = {"layered-sharp": layered_sharp(), **{k: v for k, v in extreme.items() if every or k in SCENES}}
    out = [(name, sc, m, ()) for name, sc in scenes.items() for m in DEFAULT_METHODS]
    out += [(name, sc, m, (("nonnegative", True),)) for name, sc in scenes.items() for m in CONSTRAINED]
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--all", action="store_true", help="all 20 extreme scenes")
    parser.add_argument("--timeout", type=float, default=120.0, help="seconds per run")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--csv", default=None, help="also write the table here")
    args = parser.parse_args(argv)
    runs = cells(args.all)
    points = [Point(index=(k,), values=(name, m), scene_toml=sc.to_toml(), method=m, solve=solve)
              for k, (name, sc, m, solve) in enumerate(runs)]
    quantities = {"mass_error": "mass_error", "partition_error": "partition_error",
                  "min_phi_relative": relative_min_phi}
    records = [None] * len(points)

    def done(k, record):
        records[k] = record

    executor(args.workers, None, args.timeout).run(points, quantities, done)
    rows = []
    for (name, _, m, solve), rec in zip(runs, records, strict=True):
        v = rec["values"]
        stats = rec["stats"]
        rows.append({"scene": name, "method": m, "nonnegative": bool(dict(solve).get("nonnegative", False)),
                     "class": classify(rec), "exception": _exception(rec),
                     "runtime_warnings": stats.get("runtime_warnings", math.nan),
                     "steps": stats.get("steps", math.nan), "restarts": stats.get("restarts", math.nan),
                     **{q: float(v[q]) if q in v else math.nan for q in quantities}})
    print(f"{'scene':28s} {'method':16s} {'nonneg':6s} {'class':12s} {'exception':12s} {'warns':>5s} "
          f"{'steps':>7s} {'restarts':>8s} {'mass_error':>10s} {'partition':>10s} {'min_phi_rel':>11s}")
    for r in rows:
        print(f"{r['scene']:28s} {r['method']:16s} {r['nonnegative']!s:6s} {r['class']:12s} {r['exception']:12s} "
              f"{r['runtime_warnings']:5.0f} {r['steps']:7.0f} {r['restarts']:8.0f} {r['mass_error']:10.2e} "
              f"{r['partition_error']:10.2e} {r['min_phi_relative']:11.2e}")
    print(f"runs: {len(rows)}; exceptions: {_counts(r['exception'] for r in rows)}; "
          f"most RuntimeWarnings in one run: {max(r['runtime_warnings'] for r in rows):.0f}")
    for m in sorted({r["method"] for r in rows}):
        for flag in (False, True):
            sel = [r for r in rows if r["method"] == m and r["nonnegative"] == flag
                   and not math.isnan(r["min_phi_relative"])]
            if sel:
                print(f"{m:16s} nonnegative={flag!s:5s}: {len(sel):2d} completed; "
                      f"worst mass {max(r['mass_error'] for r in sel):.2e}, "
                      f"partition {max(r['partition_error'] for r in sel):.2e}, "
                      f"min phi {min(r['min_phi_relative'] for r in sel):.2e}")
    if args.csv:
        import pandas as pd

        pd.DataFrame(rows).to_csv(args.csv, index=False)


def _exception(record) -> str:
    """``SolverError`` for a solver_error, the exception's name for an error, else the status."""
    if record["status"] == "solver_error":
        return "SolverError"
    if record["status"] == "error":
        return record["message"].split(":", 1)[0]
    return "" if record["status"] == "ok" else record["status"]


def _counts(values) -> str:
    return ", ".join(f"{k} {n}" for k, n in sorted(Counter(v or "none" for v in values).items()))


if __name__ == "__main__":
    main()
