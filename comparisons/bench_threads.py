"""Where numba's threads pay: the switch ``PARALLEL_FROM_UNKNOWNS``, measured in whole solves.

For each grid of the paper scene's physics (``paper-fig2``, van Albada) and
each of cvode-gmres (rtol 1e-5, atol 1e-8, t in [0, 25]) and tvd-ssprk3
(cfl 1, t in [0, 1]), both on ``backend="numba"``, two fresh processes: one
with the switch above the grid's size (one thread: the serial kernels, the
tvd step in one compiled call) and one with it at 0 (the kernels, the
cvode-gmres product and the preconditioner's solve split between numba's
threads).  Each prints its first solve (import, kernel loads and the solve)
and the faster of two more (compile-free); the ratios are one thread's
time over the threads'.

Run from the repository root on an otherwise idle machine (threads waiting
for busy cores make every call slower)::

    python comparisons/bench_threads.py            # about 2 min on 2 cores
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
GRIDS = [(200, 40), (500, 80), (1000, 100)]
METHODS = {"cvode-gmres": ({"rtol": 1e-5, "atol": 1e-8}, 25.0), "tvd-ssprk3": ({"cfl": 1.0}, 1.0)}

CHILD = textwrap.dedent("""
    import json, sys, time
    start = time.perf_counter()
    import polyseg_mol as pm
    from polyseg_mol.model import _numba
    nz, ns, method, settings, t_end, switch = json.loads(sys.argv[1])
    _numba.PARALLEL_FROM_UNKNOWNS = switch
    scene = pm.Scene.builtin("paper-fig2").replace(nz=nz, ns=ns, limiter="vanalbada", t_end=t_end,
                                                   outputs=[0.0, t_end])
    result = pm.solve(scene, method, backend="numba", **settings)
    first = time.perf_counter() - start
    again = []
    for _ in range(2):
        t0 = time.perf_counter()
        pm.solve(scene, method, backend="numba", **settings)
        again.append(time.perf_counter() - t0)
    print(json.dumps({"first": first, "again": min(again), "steps": result.stats["steps"]}))
""")


def run(nz, ns, method, switch):
    settings, t_end = METHODS[method]
    done = subprocess.run([sys.executable, "-c", CHILD, json.dumps([nz, ns, method, settings, t_end, switch])],
                          capture_output=True, text=True, cwd=ROOT, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main():
    print(f"{'N':>8s} {'method':12s} {'one thread first / again':>26s} {'threads first / again':>23s}   "
          "ratio first / again")
    for nz, ns in GRIDS:
        for method in METHODS:
            one = run(nz, ns, method, 10**12)
            many = run(nz, ns, method, 0)
            print(f"{nz * ns:8d} {method:12s} {one['first']:11.3f} s / {one['again']:.3f} s "
                  f"{many['first']:9.3f} s / {many['again']:.3f} s   "
                  f"{one['first'] / many['first']:.2f} / {one['again'] / many['again']:.2f}", flush=True)


if __name__ == "__main__":
    main()
