"""Positivity of the adaptive SUNDIALS methods, with and without ``nonnegative=True``.

Runs ``cvode``, ``cvode-sparse`` and ``cvode-gmres`` with SUNDIALS'
inequality constraints (``nonnegative=True``) on the layered-sharp scene of
issue 19 (three sizes in four sharp layers, no diffusion) and on the scenes
of ``polyseg_mol.studies.extreme_scenes()`` where the unconstrained runs dip
furthest or the constraints cost most (:data:`SCENES`; ``--all``: all 20),
and the same
methods plus ``ida`` at default settings on layered-sharp (the defaults on
the extreme set are in ``figures/stability_extremes.csv``). Each run goes to
one worker process with a timeout; the table gives each completed run's
mass error, partition error and smallest phi relative to the largest phi at
t = 0, and each failure's class.

    python comparisons/positivity.py [--all] [--timeout 120] [--workers 1] [--csv figures/positivity.csv]
"""

from __future__ import annotations

import argparse
import math

import polyseg_mol as pm
from polyseg_mol.studies import extreme_scenes
from polyseg_mol.studies._executors import executor
from polyseg_mol.studies._points import Point
from polyseg_mol.studies._stability import relative_min_phi

CONSTRAINED = ("cvode", "cvode-sparse", "cvode-gmres")
DEFAULTS = ("cvode", "cvode-sparse", "cvode-gmres", "ida")
#: the extreme scenes run by default: sharp fronts without diffusion, density contrasts, wide size ratios
SCENES = ("sharp layers", "spiky layers", "density contrast 100", "densities, five bins", "sizes 0.01 and 1",
          "uniform shear bimixture D=0")


def layered_sharp():
    """Issue 19's scene: sizes 0.3, 0.6, 1 in four sharp layers, C = 1, D = 0, nz = 40, t_end = 10."""
    return pm.Scene(name="layered-sharp", nz=40, sizes=(0.3, 0.6, 1.0), mixture="layered",
                    layers=[{"top": 0.25, "fractions": [0, 0, 1]}, {"top": 0.5, "fractions": [0, 1, 0]},
                            {"top": 0.75, "fractions": [1, 0, 0]}, {"top": 1.0, "fractions": [0, 0, 1]}],
                    C=1.0, D=0.0, t_end=10.0)


def cells(every=False):
    """(scene name, Scene, method, solve settings) of every run; ``every``: all the extreme scenes."""
    sharp = layered_sharp()
    out = [("layered-sharp", sharp, m, ()) for m in DEFAULTS]
    extreme = extreme_scenes()
    scenes = {"layered-sharp": sharp, **{k: v for k, v in extreme.items() if every or k in SCENES}}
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
        rows.append({"scene": name, "method": m, "nonnegative": bool(dict(solve).get("nonnegative", False)),
                     "status": rec["status"], "steps": rec["stats"].get("steps", math.nan),
                     **{q: float(v[q]) if q in v else math.nan for q in quantities}})
    header = f"{'scene':30s} {'method':13s} {'nonneg':6s} {'status':12s} {'steps':>7s} " \
             f"{'mass_error':>10s} {'partition':>10s} {'min_phi_rel':>11s}"
    print(header)
    for r in rows:
        print(f"{r['scene']:30s} {r['method']:13s} {r['nonnegative']!s:6s} {r['status']:12s} "
              f"{r['steps']:7.0f} {r['mass_error']:10.2e} {r['partition_error']:10.2e} "
              f"{r['min_phi_relative']:11.2e}")
    done_rows = [r for r in rows if r["status"] == "ok"]
    for flag in (False, True):
        sel = [r for r in done_rows if r["nonnegative"] == flag]
        if sel:
            print(f"nonnegative={flag}: {len(sel)} completed; worst mass {max(r['mass_error'] for r in sel):.2e}, "
                  f"partition {max(r['partition_error'] for r in sel):.2e}, "
                  f"min phi {min(r['min_phi_relative'] for r in sel):.2e}")
    if args.csv:
        import pandas as pd

        pd.DataFrame(rows).to_csv(args.csv, index=False)


if __name__ == "__main__":
    main()
