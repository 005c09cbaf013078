"""``pm.fit`` on synthetic profiles of the paper's scene: coverage of the intervals, D at its bound, a fresh process.

The scene is paper-fig2 (nz = 20, its 10 bins on [0.5, 1]); the truth has
``C = 0.3``, ``D = 0.004`` (the scene's are 0.2 and 0.007, where every fit
starts).  The data are the truth's volume fractions ``phi_j w_j`` (convention
``"fraction"``) at three times on the 20 cell centres, from a tight CVODE run
(rtol 1e-10, atol 1e-12), with Gaussian noise of sigma 1e-3.

1. Coverage: over ``--seeds`` noise seeds, the fraction whose 95 % intervals
   (Wald, the default) cover the true C and D; the estimates' z-scores; the
   cost per fit.  One seed again with ``profile=True``.
2. D = 0 data (C = 0.3): the fit without noise and over ``--bound-seeds``
   noisy seeds: how often D is reported at its bound, with its one-sided
   profile interval.
3. A fit of C and D from a fresh process (``python -c "import polyseg_mol ...;
   pm.fit(...)"``, its own empty compilation cache) per method of ``--fresh``:
   wall time end to end (interpreter, imports, compilation, the fit, the run
   at the estimate), solves and gradient evaluations.

The fits use ``--method`` (sensitivities by that method, ``--cfl`` for the TVD
schemes, ``--rtol`` for cvode).  Run from the repository root::

    python comparisons/fit_recovery.py [--seeds 50] [--method tvd-ssprk3] [--fresh tvd-ssprk3,cvode]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
import pandas as pd

import polyseg_mol as pm

TRUTH = {"C": 0.3, "D": 0.004}
TIMES = (2.0, 5.0, 25.0)
SIGMA = 1e-3
LEVEL = 0.95

FRESH = """
import json, sys, time
t0 = time.perf_counter()
import pandas as pd
import polyseg_mol as pm
data = pd.read_csv(sys.argv[1])
scene = pm.Scene.builtin("paper-fig2")
t1 = time.perf_counter()
f = pm.fit(scene, data, ("C", "D"), convention="fraction", **json.loads(sys.argv[2]))
t2 = time.perf_counter()
print(json.dumps({"estimates": f.estimates, "stderr": f.stderr, "stats": {k: f.stats[k] for k in
      ("solves", "gradient_evaluations", "nfev", "njev", "fit_time", "result_time")},
      "imports": t1 - t0, "fit_call": t2 - t1}))
"""


def truth_table(scene):
    """The truth's volume fractions at TIMES on the cell centres (noise-free), by a tight CVODE run."""
    run = pm.solve(scene, method="cvode", t_eval=TIMES, rtol=1e-10, atol=1e-12)
    t, z, s = np.meshgrid(run.t, run.z, run.s, indexing="ij")
    return pd.DataFrame({"t": t.ravel(), "z": z.ravel(), "size": s.ravel(), "phi": (run.phi * run.weights).ravel(),
                         "sigma": SIGMA})


def noisy(table, seed):
    out = table.copy()
    out["phi"] = out["phi"] + np.random.default_rng(seed).normal(0.0, SIGMA, len(out))
    return out


def settings(args, method=None):
    method = method or args.method
    out = {"method": method}
    if method == "cvode":
        out |= {"rtol": args.rtol, "atol": args.rtol * 1e-2} if args.rtol else {}
    else:
        out["cfl"] = args.cfl
    return out


def coverage(args, base, table):
    print(f"== coverage: {args.seeds} seeds, C = {TRUTH['C']}, D = {TRUTH['D']}, data at t = {TIMES} on 20 heights "
          f"x 10 bins ({len(table)} rows), sigma {SIGMA}, fits by {settings(args)}")
    covered = {n: 0 for n in TRUTH}
    zs = {n: [] for n in TRUTH}
    cost = []
    for seed in range(args.seeds):
        f = pm.fit(base, noisy(table, seed), ("C", "D"), convention="fraction", level=LEVEL, **settings(args))
        for n, v in TRUTH.items():
            lo, hi = f.intervals[n]
            covered[n] += lo <= v <= hi
            if f.stderr[n] is not None:
                zs[n].append((f.estimates[n] - v) / f.stderr[n])
        cost.append((f.stats["solves"], f.stats["gradient_evaluations"], f.stats["nfev"], f.stats["njev"],
                     f.stats["wall_time"], f.success, f.chi2 / f.dof))
        if seed == 0:
            print(f.summary())
    cost = np.array(cost, dtype=float)
    for n in TRUTH:
        z = np.array(zs[n])
        print(f"{n}: 95% intervals cover the truth in {covered[n]}/{args.seeds} seeds "
              f"({100 * covered[n] / args.seeds:.0f}%); z-scores mean {z.mean():+.3f}, std {z.std(ddof=1):.3f}")
    print(f"per fit: solves mean {cost[:, 0].mean():.1f} (max {cost[:, 0].max():.0f}), gradient evaluations mean "
          f"{cost[:, 1].mean():.1f}, nfev mean {cost[:, 2].mean():.1f}, njev mean {cost[:, 3].mean():.1f}, wall "
          f"mean {cost[:, 4].mean():.2f} s; converged {int(cost[:, 5].sum())}/{args.seeds}; chi2/dof mean "
          f"{cost[:, 6].mean():.3f}")
    linearised(args, base)
    f = pm.fit(base, noisy(table, 0), ("C", "D"), convention="fraction", level=LEVEL, profile=True, **settings(args))
    print("seed 0 with profile=True:")
    print(f.summary())
    print(f"profile cost: {f.stats['profile']['refits']} refits, {f.stats['profile']['solves']} solves, "
          f"{f.stats['profile_time']:.1f} s")


def linearised(args, base, others=10_000):
    """The coverage the linearised estimator ``(J^T J)^-1 J^T eps`` gives on the same noise seeds, and on
    ``others`` more: how much of the seeds' coverage is the seeds' own chance."""
    scene = base.replace(**TRUTH)
    sens = pm.sensitivity(scene, ("C", "D"), t_eval=TIMES, **settings(args))
    w = pm.Model.from_scene(scene).sizes.w
    J = (sens.derivatives * w).reshape(2, -1).T / SIGMA
    cov = np.linalg.inv(J.T @ J)
    gain, se = cov @ J.T, np.sqrt(np.diag(cov))
    z_cut = 1.959963984540054  # the 97.5 % normal quantile
    for label, seeds in ((f"the same {args.seeds} seeds", range(args.seeds)),
                         (f"{others} other seeds", range(10**6, 10**6 + others))):
        z = np.array([gain @ np.random.default_rng(seed).normal(0.0, 1.0, J.shape[0]) for seed in seeds]) / se
        shares = ", ".join(f"{n} {100 * np.mean(np.abs(z[:, k]) < z_cut):.1f}% (z std {z[:, k].std(ddof=1):.3f})"
                           for k, n in enumerate(TRUTH))
        print(f"linearised estimator at the truth, {label}: intervals cover {shares}")


def bound(args, base):
    print(f"== D = 0 data (C = {TRUTH['C']}): noise-free, then {args.bound_seeds} noisy seeds")
    table = truth_table(base.replace(C=TRUTH["C"], D=0.0))
    f = pm.fit(base, table, ("C", "D"), convention="fraction", level=LEVEL, **settings(args))
    print("noise-free:")
    print(f.summary())
    at = 0
    for seed in range(args.bound_seeds):
        f = pm.fit(base, noisy(table, seed), ("C", "D"), convention="fraction", level=LEVEL, **settings(args))
        at += f.at_bound["D"]
        lo, hi = f.intervals["D"]
        se = "None" if f.stderr["D"] is None else f"{f.stderr['D']:.3g}"
        print(f"seed {seed}: D = {f.estimates['D']:.4g}, at_bound {f.at_bound['D']}, stderr {se}, interval "
              f"[{lo:.4g}, {hi:.4g}] ({f.interval_kind['D']}); C = {f.estimates['C']:.5g} +- {f.stderr['C']:.2g}")
    print(f"D at its bound in {at}/{args.bound_seeds} noisy seeds (the others: an estimate inside (0, ...) whose "
          "interval reaches 0)")


def fresh(args, table):
    directory = tempfile.mkdtemp(prefix="fit-recovery-")
    path = os.path.join(directory, "data.csv")
    noisy(table, 0).to_csv(path, index=False)
    for method in [m for m in args.fresh.split(",") if m]:
        env = dict(os.environ, POLYSEG_CACHE_DIR=tempfile.mkdtemp(prefix=f"cache-{method}-", dir=directory))
        print(f"== fresh process: pm.fit(paper-fig2, ..., {settings(args, method)}), its own empty cache")
        start = time.perf_counter()
        try:
            done = subprocess.run([sys.executable, "-c", FRESH, path, json.dumps(settings(args, method))], env=env,
                                  capture_output=True, text=True, timeout=args.fresh_timeout, check=True)
        except subprocess.TimeoutExpired:
            print(f"{method}: not done after {args.fresh_timeout} s (killed)")
            continue
        except subprocess.CalledProcessError as exc:
            print(f"{method}: failed: {exc.stderr.strip().splitlines()[-1]}")
            continue
        wall = time.perf_counter() - start
        out = json.loads(done.stdout.strip().splitlines()[-1])
        s = out["stats"]
        print(f"{method}: wall time end to end {wall:.1f} s (imports {out['imports']:.1f} s, pm.fit "
              f"{out['fit_call']:.1f} s of which the run at the estimate {s['result_time']:.1f} s); "
              f"{s['solves']} solves, {s['gradient_evaluations']} gradient evaluations (nfev {s['nfev']}, "
              f"njev {s['njev']}); C = {out['estimates']['C']:.5g} +- {out['stderr']['C']:.2g}, "
              f"D = {out['estimates']['D']:.5g} +- {out['stderr']['D']:.2g}")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=50)
    parser.add_argument("--bound-seeds", type=int, default=10)
    parser.add_argument("--method", default="tvd-ssprk3")
    parser.add_argument("--cfl", type=float, default=0.4)
    parser.add_argument("--rtol", type=float, default=None, help="cvode's rtol (atol 1e-2 of it); default its own")
    parser.add_argument("--fresh", default="tvd-ssprk3,cvode", help="methods of the fresh-process fits")
    parser.add_argument("--fresh-timeout", type=float, default=120.0)
    parser.add_argument("--skip", default="", help="comma-separated parts to skip: coverage, bound, fresh")
    args = parser.parse_args(argv)
    skip = set(args.skip.split(","))
    started = time.perf_counter()
    base = pm.Scene.builtin("paper-fig2")
    table = truth_table(base.replace(**TRUTH))
    if "fresh" not in skip:
        fresh(args, table)
    if "coverage" not in skip:
        coverage(args, base, table)
    if "bound" not in skip:
        bound(args, base)
    print(f"total {time.perf_counter() - started:.0f} s")


if __name__ == "__main__":
    main()
