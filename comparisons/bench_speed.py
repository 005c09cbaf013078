"""Speed against an earlier commit, side by side in one run: the solves a user pays for.

Each case runs in a fresh ``python`` process, the baseline checkout's and
this checkout's alternately, round after round, so that load on a shared
machine hits both alike; the table gives the minimum over ``--rounds``.
Per case, two times:

- ``first``: the first solve in the process, import of the package and every
  compilation included (what a user waits for, apart from starting Python);
- ``again``: the same solve a second time in that process (compile-free).

Cases (the main scene is ``paper-fig2`` with nz = 200, ns = 40, van Albada,
t in [0, 25], outputs 0, 2, 5, 25, as in ``bench_integrators.py``; the
tolerances are those that reach max |phi - ref| <= 1e-5 there):

``gmres``   cvode-gmres, rtol 1e-5, atol 1e-8 (``backend="auto"``)
``gmres-numba`` the same on ``backend="numba"`` (the baseline on its default: it has no numba back end)
``bdf``     scipy-bdf, rtol 5.6e-6, atol 5.6e-9
``ssprk3``  tvd-ssprk3 at cfl 1, its default backend
``big``     cvode-gmres, nz = 2000, ns = 500 (N = 1e6), rtol 1e-5, atol 1e-8, t in [0, 25]:
            ``first`` only, the minimum over the rounds, with the process's peak memory (``--big``);
            this checkout once more
            with an empty compiled-program cache (what the first run on a machine pays)
``scaling`` cvode-gmres at rtol 1e-5 on the paper scene's physics, N = 1e3 ... 1e6
            (this checkout only, ``first``): the log-log slope of wall time against N
            (``--scaling``)

Run from the repository root, with the baseline checked out beside::

    git worktree add /tmp/base 635d91b
    python comparisons/bench_speed.py --baseline /tmp/base [--rounds 3] [--big] [--scaling]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent

CHILD = textwrap.dedent("""
    import json, sys, time
    start = time.perf_counter()
    import polyseg_mol as pm
    nz, ns, method, settings, t_end, again = json.loads(sys.argv[1])
    scene = pm.Scene.builtin("paper-fig2").replace(nz=nz, ns=ns, limiter="vanalbada", t_end=t_end,
                                                   outputs=[t for t in (0.0, 2.0, 5.0, 25.0) if t <= t_end])
    result = pm.solve(scene, method, **settings)
    first = time.perf_counter() - start
    second = float("nan")
    if again:
        t0 = time.perf_counter()
        pm.solve(scene, method, **settings)
        second = time.perf_counter() - t0
    with open("/proc/self/status") as status:  # VmHWM: this process image's own peak (Linux)
        peak = next(int(line.split()[1]) for line in status if line.startswith("VmHWM:")) / 2**10
    print(json.dumps({"first": first, "again": second, "steps": result.stats["steps"], "peak_mb": peak,
                      "phi_sum": float(result.phi[-1].sum())}))
""")

CASES = {
    "gmres": (200, 40, "cvode-gmres", {"rtol": 1e-5, "atol": 1e-8}, 25.0),
    "gmres-numba": (200, 40, "cvode-gmres", {"rtol": 1e-5, "atol": 1e-8, "backend": "numba"}, 25.0),
    "bdf": (200, 40, "scipy-bdf", {"rtol": 5.6e-6, "atol": 5.6e-9}, 25.0),
    "ssprk3": (200, 40, "tvd-ssprk3", {"cfl": 1.0}, 25.0),
}
BIG = (2000, 500, "cvode-gmres", {"rtol": 1e-5, "atol": 1e-8}, 25.0)
SCALING = [(100, 10), (250, 40), (1000, 100), (2000, 500)]


def run(checkout: Path, case, again=True, timeout=900.0, cache_dir=None) -> dict:
    """One case in a fresh process importing the package from ``checkout`` (with the compiled-program
    cache in ``cache_dir`` where given)."""
    env = dict(os.environ, PYTHONPATH=str(checkout))
    if cache_dir is not None:
        env["POLYSEG_CACHE_DIR"] = str(cache_dir)
        env.pop("NUMBA_CACHE_DIR", None)
    done = subprocess.run([sys.executable, "-c", CHILD, json.dumps([*case, again])], capture_output=True,
                          text=True, env=env, timeout=timeout, cwd=checkout)
    if done.returncode != 0:
        return {"error": done.stderr.strip().splitlines()[-1] if done.stderr.strip() else f"exit {done.returncode}"}
    return json.loads(done.stdout.strip().splitlines()[-1])


def for_baseline(case):
    """``case`` without the settings an earlier checkout may not know (``backend``: its default there)."""
    nz, ns, method, settings, t_end = case
    return nz, ns, method, {k: v for k, v in settings.items() if k != "backend"}, t_end


def best(records, key):
    values = [r[key] for r in records if key in r and not math.isnan(r[key])]
    return min(values) if values else math.nan


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", type=Path, required=True, help="a checkout of the earlier commit")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--cases", default=",".join(CASES), help="comma-separated: " + ", ".join(CASES))
    parser.add_argument("--big", action="store_true", help="also N = 1e6 (--rounds rounds each)")
    parser.add_argument("--scaling", action="store_true", help="also the cost against N (this checkout)")
    args = parser.parse_args(argv)
    names = [c for c in args.cases.split(",") if c]
    sides = {"baseline": args.baseline.resolve(), "now": HERE}
    records = {(n, side): [] for n in names for side in sides}
    for _ in range(args.rounds):
        for n in names:
            for side, checkout in sides.items():
                records[n, side].append(run(checkout, CASES[n] if side == "now" else for_baseline(CASES[n])))
    print(f"{'case':11s} {'baseline first':>15s} {'now first':>10s} {'ratio':>6s}   "
          f"{'baseline again':>15s} {'now again':>10s} {'ratio':>6s}   steps (baseline, now)")
    for n in names:
        b, c = records[n, "baseline"], records[n, "now"]
        bf, cf, ba, ca = best(b, "first"), best(c, "first"), best(b, "again"), best(c, "again")
        errors = [r["error"] for r in b + c if "error" in r]
        print(f"{n:11s} {bf:14.3f}s {cf:9.3f}s {bf / cf:6.2f}   {ba:14.3f}s {ca:9.3f}s {ba / ca:6.2f}   "
              f"({best(b, 'steps'):.0f}, {best(c, 'steps'):.0f})" + (f"  errors: {errors}" if errors else ""))
    if "gmres" in names and "bdf" in names:
        print(f"now: scipy-bdf / cvode-gmres, compile-free: "
              f"{best(records['bdf', 'now'], 'again') / best(records['gmres', 'now'], 'again'):.1f}x")
    if "gmres-numba" in names and "bdf" in names:
        print(f"now: scipy-bdf / cvode-gmres on numba, compile-free: "
              f"{best(records['bdf', 'now'], 'again') / best(records['gmres-numba', 'now'], 'again'):.1f}x")
    if args.big:
        big = {side: [] for side in sides}
        for _ in range(args.rounds):
            for side, checkout in sides.items():
                big[side].append(run(checkout, BIG, again=False, timeout=1800.0))
        for side, runs in big.items():
            done = [r for r in runs if "error" not in r]
            each = ", ".join(f"{r['first']:.1f}" for r in done)
            print(f"N = 1e6 {side:9s}: " + (runs[-1]["error"] if not done else
                  f"{best(done, 'first'):.1f} s end to end (import and compilation included; "
                  f"{each} s in the {len(done)} rounds), "
                  f"peak {max(r['peak_mb'] for r in done):.0f} MB, {best(done, 'steps'):.0f} steps"))
        with tempfile.TemporaryDirectory() as cold:  # this checkout's first run on a machine: nothing cached
            r = run(HERE, BIG, again=False, timeout=1800.0, cache_dir=cold)
            print("N = 1e6 now, empty cache: " + (r["error"] if "error" in r else
                  f"{r['first']:.1f} s end to end (every kernel compiled), peak {r['peak_mb']:.0f} MB"))
    if args.scaling:
        points = []
        for nz, ns in SCALING:
            r = run(HERE, (nz, ns, "cvode-gmres", {"rtol": 1e-5, "atol": 1e-8}, 25.0), again=True, timeout=1800.0)
            points.append((nz * ns, r.get("again", math.nan), r.get("steps")))
            print(f"N = {nz * ns:8d}: {r.get('again', math.nan):8.3f} s compile-free, {r.get('steps')} steps")
        xs = [math.log(n) for n, w, _ in points if w > 0]
        ys = [math.log(w) for _, w, _ in points if w > 0]
        mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
        slope = sum((x - mx) * (y - my) for x, y in zip(xs, ys, strict=True)) / sum((x - mx) ** 2 for x in xs)
        print(f"log-log slope of wall time against N: {slope:.2f}")


if __name__ == "__main__":
    main()
