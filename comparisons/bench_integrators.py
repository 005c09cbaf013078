"""Integrators side by side on the refined paper scene: configuration plus calls of ``polyseg_mol.studies``.

Every method integrates the *same* semi-discretisation, so the reference is
the exact solution of that ODE system and each method's error is its
time-integration error alone.

Studies (all by default; pick some with the flags):

``--main``        refined ``paper-fig2`` (nz = 200, ns = 40 bins on [0.5, 1], van
                  Albada, t in [0, 25], outputs 0, 2, 5, 25): :func:`~polyseg_mol.work_precision`
                  of eleven methods, rtol (atol = 1e-3 rtol) or cfl, ``--repeats``
                  interleaved rounds, the first in a fresh process per point (its
                  peak memory). Reference ``cvode-sparse`` at rtol 1e-11, checked
                  against ``cvode`` at the same tolerance. Prints the table, the
                  Pareto front and, per method, the cheapest measured setting with
                  max|phi - ref| <= ``--target`` and the log-log interpolated cost at
                  ``--target``; writes ``figures/bench_main.{csv,png}``.
``--scaling-ns``  nz = 200: :func:`~polyseg_mol.sweep` of ``cvode-gmres`` (rtol 1e-5) over
                  ns = 10 ... 160, one worker; the exponent p of wall ~ ns^p.
``--big``         nz = 1000, ns = 100, ``cvode-gmres`` at rtol 1e-5 in a fresh worker:
                  wall time and peak memory.
``--diffrax``     ``diffrax-kvaerno5`` against ``cvode`` on ``paper-fig2`` (van Albada)
                  at rtol 1e-8: a work-precision of the two.

Wall times are those the methods report: compilation (JAX) apart, shown in
its own column. The methods run with the package's default back ends (numpy
RHS below 100 000 unknowns for cvode, cvode-gmres and scipy-*).

Run from the repository root::

    python comparisons/bench_integrators.py            # everything (about 32 min on 2 cores)
    python comparisons/bench_integrators.py --main --repeats 1
    python comparisons/bench_integrators.py --quick    # smoke run on small grids, about 3.5 min
    python comparisons/bench_integrators.py --summary  # the --main summary again, from figures/bench_main.csv
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

import polyseg_mol as pm

FIGURES = Path(__file__).resolve().parent / "figures"
METHODS = ("cvode-gmres", "cvode-sparse", "cvode", "scipy-bdf", "scipy-lsoda", "ida", "diffrax-kencarp4",
           "diffrax-kvaerno5", "diffrax-tsit5", "tvd-ssprk3-jax", "tvd-jax")
RTOLS = (1e-4, 1e-5, 1e-6, 1e-7)
SETTINGS = {"diffrax-kvaerno5": (1e-5, 1e-6), "tvd-ssprk3-jax": (1.0, 0.5), "tvd-jax": (0.4, 0.2, 0.1)}
REFERENCE = {"rtol": 1e-11, "atol": 1e-14}
ATOL_RATIO = 1e-3


def main_scene(nz=200, ns=40):
    return pm.Scene.builtin("paper-fig2").replace(nz=nz, ns=ns, limiter="vanalbada", outputs=[0.0, 2.0, 5.0, 25.0])


def reference(scene):
    """``cvode-sparse`` at rtol 1e-11, and its largest gap to ``cvode`` at the same tolerance."""
    ref = pm.solve(scene, "cvode-sparse", **REFERENCE)
    check = pm.solve(scene, "cvode", **REFERENCE)
    return ref, float(np.max(np.abs(ref.phi - check.phi)))


def cheapest_within(table, target):
    """Per method, the measured row of least minimum wall time with error <= ``target``."""
    ok = table[(table["status"] == "ok") & (table["error"] <= target)]
    return ok.sort_values("wall_min").groupby("method", sort=False).head(1)


def cost_at(wp, method, target):
    """``(wall s, how)`` of ``method`` at error ``target``.

    ``how`` is ``"interpolated"`` (log-log between the method's points that
    bracket it), ``"at most"`` (every point is more accurate: the cheapest
    point's wall time bounds it) or ``"extrapolated"`` (no point reached it:
    along the line through its two most accurate points); NaN when neither applies.
    """
    rows = wp.table[(wp.table["method"] == method) & (wp.table["status"] == "ok")].sort_values("error")
    at = wp.cost_at(target).loc[method]
    if at["bound"] != "unreached":
        return float(at["wall_min"]), at["bound"]
    if len(rows) < 2:
        return math.nan, ""
    (e0, w0), (e1, w1) = np.log(rows[["error", "wall_min"]].to_numpy()[:2])
    return float(np.exp(w0 + (w1 - w0) / (e1 - e0) * (math.log(target) - e0))), "extrapolated"


def summarise(wp, methods, target):
    """The Pareto front, each method's cheapest setting within ``target`` and its cost at ``target``."""
    print("Pareto front: " + ", ".join(f"{r.method} {r.setting}={r.value:g}" for r in wp.pareto.itertuples()))
    best = cheapest_within(wp.table, target)
    print(f"\ncheapest measured setting with max|phi - ref| <= {target:g}; wall time at {target:g}:")
    print("| method | setting | error | wall s | steps | wall s at target |\n|---|---|---|---|---|---|")
    for m in methods:
        at, how = cost_at(wp, m, target)
        row = best[best["method"] == m]
        if row.empty:
            print(f"| {m} | none reached it | | | | {at:.3g} ({how}) |")
        else:
            r = row.iloc[0]
            print(f"| {m} | {r.setting} {r.value:g} | {r.error:.2g} | {r.wall_min:.3g} | {r.steps:.0f} | "
                  f"{at:.3g} ({how}) |")
    if best.empty:
        return
    fastest = best.iloc[0].method
    base, base_how = cost_at(wp, fastest, target)
    for other in ("scipy-bdf", "tvd-ssprk3-jax", "tvd-jax"):
        at, how = cost_at(wp, other, target) if other in methods and other != fastest else (math.nan, "")
        if math.isfinite(at):
            print(f"{fastest} ({base:.3g} s, {base_how}) is {at / base:.1f}x faster than {other} "
                  f"({at:.3g} s, {how}) at {target:g}")


def study_main(args):
    scene = main_scene(args.nz, args.ns)
    ref, gap = reference(scene)
    print(f"reference cvode-sparse rtol {REFERENCE['rtol']:g}: max gap to cvode {gap:.2e}")
    methods = args.methods.split(",") if args.methods else list(METHODS)
    settings = {m: SETTINGS.get(m, RTOLS) for m in methods}
    start = time.perf_counter()
    wp = pm.work_precision(scene, methods, settings=settings, reference=ref, repeats=args.repeats,
                           atol_ratio=ATOL_RATIO, progress=True)
    print(f"work_precision: {len(wp.table)} points x {args.repeats} rounds in {time.perf_counter() - start:.0f} s")
    print(wp.table.drop(columns=["message"]).to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    summarise(wp, methods, args.target)
    if not args.quick:
        FIGURES.mkdir(exist_ok=True)
        wp.table.to_csv(FIGURES / "bench_main.csv", index=False)
        wp.plot().savefig(FIGURES / "bench_main.png")
        print(f"wrote {FIGURES / 'bench_main.csv'} and .png")


def study_scaling_ns(args):
    ns_values = [10, 20, 40, 80, 160] if not args.quick else [5, 10, 20]
    scene = main_scene(args.nz, args.ns)
    ds = pm.sweep(scene, {"sizes.ns": ns_values}, method="cvode-gmres", rtol=1e-5, atol=1e-8,
                  outputs=["t_final"], workers=1, progress=True)
    wall = ds.wall_time.values
    print("| ns | wall s | steps | status |\n|---|---|---|---|")
    for n, w, s, st in zip(ns_values, wall, ds.steps.values, ds.status.values, strict=True):
        print(f"| {n} | {w:.3g} | {s:.0f} | {st} |")
    p = np.polyfit(np.log(ns_values), np.log(wall), 1)[0]
    print(f"cvode-gmres wall ~ ns^{p:.2f} for ns = {ns_values[0]} ... {ns_values[-1]} at nz = {scene.nz}")


def study_big(args):
    nz, ns = (1000, 100) if not args.quick else (100, 20)
    scene = main_scene(nz, ns)
    ds = pm.sweep(scene, {"method": ["cvode-gmres"]}, rtol=1e-5, atol=1e-8, outputs=["t_final"],
                  workers=1, fresh=True, timeout=600)
    print(f"nz = {nz}, ns = {ns} (N = {nz * ns}), cvode-gmres rtol 1e-5: {ds.status.values[0]}, "
          f"t = {ds.t_final.values[0]:g}, wall {ds.wall_time.values[0]:.3g} s (+ {ds.compile_time.values[0]:.2g} s "
          f"compile), peak memory {ds.peak_rss_mb.values[0]:.0f} MB")


def study_diffrax(args):
    scene = pm.Scene.builtin("paper-fig2").replace(limiter="vanalbada")
    wp = pm.work_precision(scene, ["diffrax-kvaerno5", "cvode"], settings={"diffrax-kvaerno5": [1e-8],
                                                                         "cvode": [1e-8]},
                           repeats=args.repeats, atol_ratio=ATOL_RATIO)
    t = wp.table.set_index("method")
    print(t[["error", "wall_min", "wall_median", "compile_time", "steps"]].to_string(float_format=lambda v: f"{v:.3g}"))
    print(f"diffrax-kvaerno5 takes {t.wall_min['diffrax-kvaerno5'] / t.wall_min['cvode']:.1f}x cvode's time "
          f"(compilation, {t.compile_time['diffrax-kvaerno5']:.1f} s, apart)")


def machine():
    import importlib.metadata as md

    versions = ", ".join(f"{p} {md.version(p)}" for p in ("numpy", "scipy", "jax", "scikit-sundae", "diffrax"))
    return f"{os.cpu_count()} cores, {platform.python_implementation()} {platform.python_version()}; {versions}"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    for flag in ("main", "scaling-ns", "big", "diffrax"):
        parser.add_argument(f"--{flag}", action="store_true")
    parser.add_argument("--methods", help="comma-separated methods of --main (default all eleven)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--target", type=float, default=1e-5, help="max|phi - ref| the summary asks for")
    parser.add_argument("--quick", action="store_true", help="small grids, one round: a smoke run")
    parser.add_argument("--summary", action="store_true",
                        help="print the --main summary again from figures/bench_main.csv (no runs)")
    args = parser.parse_args(argv)
    if args.summary:
        import pandas as pd

        from polyseg_mol.studies import WorkPrecision

        table = pd.read_csv(FIGURES / "bench_main.csv")
        summarise(WorkPrecision(table=table, norm="max"), list(dict.fromkeys(table["method"])), args.target)
        return
    args.nz, args.ns = (40, 10) if args.quick else (200, 40)
    if args.quick:
        args.repeats = 1
    print(f"# bench_integrators  {time.strftime('%Y-%m-%d %H:%M')}\n\nmachine: {machine()}\n"
          f"command: python comparisons/bench_integrators.py {' '.join(argv if argv is not None else sys.argv[1:])}")
    chosen = [f for f in ("main", "scaling_ns", "big", "diffrax") if getattr(args, f)] or [
        "main", "scaling_ns", "big", "diffrax"]
    for name in chosen:
        print(f"\n## {name}\n", flush=True)
        globals()[f"study_{name}"](args)


if __name__ == "__main__":
    main()
