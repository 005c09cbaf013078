"""``pm.solve_batch`` against ``pm.sweep`` with two workers: the same numbers, and the throughput.

256 points of Fig. 4(b) (the bimixture s = 0.5, 1, D = 0, nz = 20): the small
grains' fraction over 16 values in [0.05, 0.95] times ``C`` over 16 values in
[0.5, 2], method ``tvd-ssprk3-jax`` (cfl 0.4, its default), each point to the
paper's steady criterion 0.01, outputs ``segregation_time``, ``sbar`` and
``phi``.  Each runs in a fresh ``python`` process of its own, with a fresh
persistent compilation cache, twice, and then once more in a second fresh
process that finds that cache filled:

- ``first``: the first call in the process, importing JAX and compiling
  included (the sweep's two worker processes start, import and compile in it);
- ``again``: the second call in that process: the batch's program compiled
  already (compile-free); the sweep's workers are new processes again, their
  programs loaded from the persistent cache the first call filled;
- ``warm``: the first call of a fresh process whose persistent cache holds
  the programs (a user's second session): importing included, compiling not.

Printed: the largest absolute difference over every quantity and point
(and whether statuses and step counts agree), and the points per second of
each with their ratio.  Run from the repository root::

    python comparisons/bench_batch.py [--n 16]
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import subprocess
import sys
import tempfile
import time

import numpy as np

QUANTITIES = ("segregation_time", "sbar", "phi")
METHOD = "tvd-ssprk3-jax"


def _setup(n):
    import polyseg_mol as pm

    scene = pm.Scene.builtin("fig4b").replace(nz=20)
    fractions = [[float(f), float(1.0 - f)] for f in np.linspace(0.05, 0.95, n)]
    vary = {"mixture.fractions": fractions, "physics.C": [float(c) for c in np.linspace(0.5, 2.0, n)]}
    return pm, scene, vary


def child(kind, n, out, calls):
    """Run ``kind`` ("sweep" or "batch") ``calls`` times in this process; write the times and the first dataset."""
    start = time.perf_counter()
    pm, scene, vary = _setup(n)
    times, ds = [], None
    for _ in range(calls):
        t0 = time.perf_counter()
        if kind == "sweep":
            got = pm.sweep(scene, vary, method=METHOD, outputs=list(QUANTITIES), workers=2)
        else:
            got = pm.solve_batch(scene, vary, method=METHOD, outputs=list(QUANTITIES))
        times.append(time.perf_counter() - t0)
        ds = got if ds is None else ds
    record = {"times": times, "setup": time.perf_counter() - start - sum(times),
              "status": ds.status.values, "steps": ds.steps.values,
              **{q: ds[q].values for q in QUANTITIES}}
    with open(out, "wb") as f:
        pickle.dump(record, f)


def run_child(kind, n, directory, cache, calls):
    out = os.path.join(directory, f"{kind}.pkl")
    env = dict(os.environ, POLYSEG_CACHE_DIR=cache)
    subprocess.run([sys.executable, __file__, "--child", kind, "--n", str(n), "--out", out, "--calls", str(calls)],
                   check=True, env=env)
    with open(out, "rb") as f:
        return pickle.load(f)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=16, help="values per swept field (n * n points)")
    parser.add_argument("--child", choices=("sweep", "batch"))
    parser.add_argument("--out")
    parser.add_argument("--calls", type=int, default=2)
    args = parser.parse_args()
    if args.child:
        child(args.child, args.n, args.out, args.calls)
        return
    points = args.n**2
    with tempfile.TemporaryDirectory() as directory:
        runs = {}
        for kind in ("sweep", "batch"):
            cache = tempfile.mkdtemp(prefix=f"cache-{kind}-", dir=directory)
            runs[kind] = run_child(kind, args.n, directory, cache, 2)
            runs[kind]["times"] += run_child(kind, args.n, directory, cache, 1)["times"]
        sweep, batch = runs["sweep"], runs["batch"]
    same_status = bool(np.array_equal(sweep["status"], batch["status"]))
    same_steps = bool(np.array_equal(sweep["steps"], batch["steps"]))
    diffs = {q: float(np.nanmax(np.abs(sweep[q] - batch[q]))) for q in QUANTITIES}
    nan_alike = {q: bool(np.array_equal(np.isnan(sweep[q]), np.isnan(batch[q]))) for q in QUANTITIES}
    print(f"{points} points of fig4b (nz = 20), {METHOD}, outputs {', '.join(QUANTITIES)}")
    print(f"statuses equal: {same_status} ({int(np.sum(batch['status'] == 'ok'))} ok); steps equal: {same_steps}; "
          f"NaN where the other has NaN: {all(nan_alike.values())}")
    print("max |solve_batch - sweep|: " + ", ".join(f"{q} {d:.3g}" for q, d in diffs.items())
          + f"; over all {max(diffs.values()):.3g}")
    rows = []
    for label, k in (("first (fresh process, fresh cache: import and compilation included)", 0),
                     ("again (second call in that process: the batch compile-free)", 1),
                     ("warm (fresh process, persistent cache filled: import included, no compilation)", 2)):
        rs, rb = points / sweep["times"][k], points / batch["times"][k]
        rows.append({"call": label, "sweep_s": sweep["times"][k], "batch_s": batch["times"][k],
                     "sweep_pts_per_s": rs, "batch_pts_per_s": rb, "ratio": rb / rs})
        print(f"{label}: sweep(workers=2) {sweep['times'][k]:.3f} s ({rs:.1f} points/s), solve_batch "
              f"{batch['times'][k]:.3f} s ({rb:.1f} points/s): {rb / rs:.1f}x")
    print(json.dumps({"max_abs_difference": max(diffs.values()), "rows": rows}))


if __name__ == "__main__":
    main()
