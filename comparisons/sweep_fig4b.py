"""Fig. 4(b) as a sweep of 37 points: worker scaling, dask, and an interrupted sweep resumed.

The built-in ``fig4b`` scene on ``nz = 100`` with ``Phi_a = 0.05, 0.075, ...,
0.95`` (37 points), the paper's ``tvd`` scheme, quantity the segregation time.
In one run on this machine:

1. ``workers=1`` and ``workers=2`` (local worker processes), wall time of
   the whole sweep each, process start-up included; their ratio;
2. ``scheduler="local"`` (a dask LocalCluster of 2 workers): the same numbers?
3. the sweep run in a child process with an on-disk store, killed once about
   half the points are stored, then resumed: the points it recomputed, and
   whether the result equals the uninterrupted one (timings and memory apart).

    python comparisons/sweep_fig4b.py [--nz 100]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np

import polyseg_mol as pm

FRACTIONS = [round(0.05 + 0.025 * k, 4) for k in range(37)]


def vary():
    return {"mixture.fractions": [[p, round(1 - p, 4)] for p in FRACTIONS]}


def numbers(ds):
    out = ds.drop_vars(["wall_time", "compile_time", "peak_rss_mb"])
    out.attrs = {}
    return out


def timed(scene, **options):
    start = time.perf_counter()
    ds = pm.sweep(scene, vary(), outputs=["segregation_time"], **options)
    return ds, time.perf_counter() - start


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nz", type=int, default=100)
    args = parser.parse_args(argv)
    scene = pm.Scene.builtin("fig4b").replace(nz=args.nz)
    print(f"fig4b, nz = {args.nz}, {len(FRACTIONS)} points, tvd, segregation time")

    one, t1 = timed(scene, workers=1)
    two, t2 = timed(scene, workers=2)
    print(f"1. workers=1: {t1:.2f} s; workers=2: {t2:.2f} s; speed-up {t1 / t2:.2f}x "
          f"(statuses: {sorted(set(one.status.values.tolist()))})")
    print(f"   same numbers with 1 and 2 workers: {numbers(one).identical(numbers(two))}")

    dask_ds, t3 = timed(scene, scheduler="local", workers=2)
    print(f"2. dask LocalCluster (2 workers): {t3:.2f} s; same numbers: {numbers(dask_ds).identical(numbers(one))}")

    with tempfile.TemporaryDirectory() as tmp:
        store = Path(tmp) / "points"
        script = Path(tmp) / "run.py"
        script.write_text(textwrap.dedent(f"""
            import sys
            import polyseg_mol as pm
            sys.path.insert(0, {str(Path(__file__).parent)!r})
            from sweep_fig4b import vary

            if __name__ == "__main__":  # worker processes are spawned: they import this file
                ds = pm.sweep(pm.Scene.builtin("fig4b").replace(nz={args.nz}), vary(),
                              outputs=["segregation_time"], workers=2, store={str(store)!r}, resume=True)
                ds.to_netcdf({str(Path(tmp) / 'resumed.nc')!r})
                print(ds.attrs["computed"], ds.attrs["loaded"])
        """))
        child = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
        while len(list(store.glob("point-*.nc"))) < len(FRACTIONS) // 2 and child.poll() is None:
            time.sleep(0.05)
        child.kill()
        child.wait()
        stored = len(list(store.glob("point-*.nc")))
        out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, check=True)
        computed, loaded = map(int, out.stdout.split())
        import xarray as xr

        with xr.open_dataset(Path(tmp) / "resumed.nc") as resumed:
            resumed = resumed.load()
        same = np.array_equal(resumed.segregation_time.values, one.segregation_time.values) and \
            resumed.status.values.tolist() == one.status.values.tolist()
        print(f"3. killed with {stored} of {len(FRACTIONS)} points stored; resumed: {computed} computed, "
              f"{loaded} loaded (recomputed none that had finished: {loaded == stored}); "
              f"equals the uninterrupted sweep: {same}")
    k = int(np.nanargmax(one.segregation_time.values))
    print(f"largest segregation time {one.segregation_time.values[k]:.4f} at Phi_a = {FRACTIONS[k]}")


if __name__ == "__main__":
    main()
