"""The kernels inside a step, per unknown, beside a memory-bandwidth probe measured in the same run.

For each size N of the paper scene's physics (``paper-fig2`` with van
Albada, C = 0.2, D = 0.007, sizes uniform on [0.5, 1]) it times, in one
process, on one state (the scene's initial state, perturbed by up to 20 %
and renormalised):

- ``probe``: a copy-and-scale of the state, ``np.multiply(y, 2.0, out=buf)``:
  what a pass over the state costs on this machine at this N (one read, one
  write), the yardstick of every other row;
- ``rhs``: one right-hand side on each back end present: numpy, the numba
  kernel when :data:`polyseg_mol.integrators._backend.BACKENDS` has
  ``numba``, and the JAX program (compilation excluded);
- ``jvp``: cvode-gmres's Jacobian-vector product: on numpy and numba the
  one-sided difference quotient (one RHS and a few axpys,
  :func:`~polyseg_mol.integrators.sundials._cvode_linear.difference_quotient`),
  on JAX its forward mode;
- ``precond setup`` (``J_sep`` by coloured differences or AD), ``precond
  factor`` and ``precond solve`` of
  :class:`~polyseg_mol.linalg._preconditioner.SeparablePreconditioner`:
  ``numpy`` by LAPACK (``gbtrf``/``gbtrs``), ``numba`` by the compiled loops
  of :mod:`polyseg_mol.linalg._banded_numba`, ``jax`` by the compiled scans;
  the solve after a set-up and a factorisation at gamma = 0.1.

Each time is the minimum over ``--repeats`` rounds, interleaved over the
quantities, of a batch of calls long enough to time (at least
``--batch-ms``); the table gives ns per unknown and
the ratio to the probe of the same N.  The last lines give what the
preconditioner's compiled loops cost once in a fresh process (importing
numba and loading them from a warm disk cache, and compiling them into a
cold one), and the N from which one cvode-gmres run of the main scene
saves that warm load: the switch
:data:`polyseg_mol.linalg._preconditioner.COMPILED_FROM_UNKNOWNS` of the
numpy back end.

Sizes: N = 200 (the ``paper-fig2`` grid, nz = 20, ns = 10), 8000 (nz = 200,
ns = 40, the integrator benchmark's main scene), 1e5 (nz = 1000, ns = 100)
and 1e6 (nz = 2000, ns = 500).

Run from the repository root::

    python comparisons/bench_kernels.py                 # about 3 min on 2 cores
    python comparisons/bench_kernels.py --quick         # N = 200 and 8000 only
    python comparisons/bench_kernels.py --no-jax --csv comparisons/figures/bench_kernels.csv
"""

from __future__ import annotations

import argparse
import csv
import os
import platform
import subprocess
import sys
import tempfile
import time

import numpy as np

import polyseg_mol as pm
from polyseg_mol.integrators import _backend
from polyseg_mol.integrators.sundials._cvode_linear import difference_quotient
from polyseg_mol.linalg._preconditioner import SeparablePreconditioner
from polyseg_mol.model._mixture import initial_phi
from polyseg_mol.model._numba import installed as numba_installed

#: (nz, ns) of each size; N = 200 is the builtin grid of paper-fig2
GRIDS = {200: (20, 10), 8000: (200, 40), 100_000: (1000, 100), 1_000_000: (2000, 500)}
QUICK = (200, 8000)
GAMMA = 0.1
WARM_UP_S = 0.6  # each callable is called for this long before it is timed (numba's threads take ~0.5 s)


def scene(nz, ns):
    return pm.Scene.builtin("paper-fig2").replace(nz=nz, ns=ns, limiter="vanalbada")


def state(sc, model):
    """The scene's initial state, perturbed by up to 20 % and renormalised to a partition of unity."""
    rng = np.random.default_rng(0)
    phi = initial_phi(sc) * (1 + 0.2 * rng.random((model.nz, model.ns)))
    return (phi / (phi @ model.sizes.w)[:, None]).reshape(-1)


def best_times(calls, repeats, batch_s):
    """``{key: seconds}``: per callable, the minimum over ``repeats`` rounds of the mean time of one call
    in a batch of at least ``batch_s``; the rounds are interleaved over the callables, so that a burst of
    load on a shared machine hits one round of each rather than every round of one."""
    sizes, best = {}, {}
    for key, fn in calls.items():
        start = time.perf_counter()
        while time.perf_counter() - start < WARM_UP_S:  # steady state: caches, a thread pool's start-up
            once = time.perf_counter()
            fn()
            once = time.perf_counter() - once
        sizes[key], best[key] = max(1, int(batch_s / max(once, 1e-9))), once
    for _ in range(repeats):
        for key, fn in calls.items():
            start = time.perf_counter()
            for _ in range(sizes[key]):
                fn()
            best[key] = min(best[key], (time.perf_counter() - start) / sizes[key])
    return best


def kernels(model, y, backends):
    """``{(row, backend): callable}`` of the quantities timed at one size."""
    rng = np.random.default_rng(1)
    v, r = rng.standard_normal(y.size), rng.standard_normal(y.size)
    out = np.empty_like(y)
    calls = {("probe", "numpy"): lambda: np.multiply(y, 2.0, out=out)}
    rhs = {"numpy": model.flat_tendency}
    if "numba" in backends:
        from polyseg_mol.model._numba import numba_rhs

        rhs["numba"] = numba_rhs(model)
    for name, f in rhs.items():
        jv, fy = difference_quotient(f), f(y)
        calls["rhs", name] = lambda f=f: f(y)
        calls["jvp", name] = lambda jv=jv, fy=fy: jv(y, fy, v, None, out=out)
    if "jax" in backends:
        import jax

        from polyseg_mol.model._jax import compiled

        f, jvp = compiled(model), compiled(model, "jvp")
        calls["rhs", "jax"] = lambda: jax.block_until_ready(f(y))
        calls["jvp", "jax"] = lambda: jax.block_until_ready(jvp(y, v))
    pres = {"numpy": SeparablePreconditioner(model, "numpy", compiled_loops=False)}  # LAPACK
    if numba_installed():
        pres["numba"] = SeparablePreconditioner(model, "numpy", compiled_loops=True)
    if "jax" in backends:
        pres["jax"] = SeparablePreconditioner(model, "jax")
    for name, pre in pres.items():
        pre.setup(y)
        pre.factor(GAMMA)
        assert pre.n_pivoted == 0, f"{name}: the factorisation fell back to LAPACK"
        calls["precond setup", name] = lambda pre=pre: pre.setup(y)
        calls["precond factor", name] = lambda pre=pre: pre.factor(GAMMA)
        calls["precond solve", name] = lambda pre=pre: pre.solve(r, out=out)
    return calls


def measure(sizes, backends, repeats, batch_s):
    rows = []
    for n in sizes:
        nz, ns = GRIDS[n]
        sc = scene(nz, ns)
        model = pm.Model.from_scene(sc)
        y = state(sc, model)
        times = best_times(kernels(model, y, backends), repeats, batch_s)
        probe = times["probe", "numpy"]
        for (what, backend), t in times.items():
            rows.append(dict(N=n, nz=nz, ns=ns, what=what, backend=backend, seconds=t,
                             ns_per_unknown=1e9 * t / n, ratio_to_probe=t / probe))
        print(f"  N = {n}: done", file=sys.stderr, flush=True)
    return rows


def fresh_process_cost():
    """Seconds a fresh process spends importing numba and loading the preconditioner's compiled loops
    (:meth:`~polyseg_mol.linalg._preconditioner.SeparablePreconditioner.compile`): (warm, cold) cache."""
    code = ("import time; t = time.perf_counter(); import polyseg_mol as pm; "
            "from polyseg_mol.linalg._preconditioner import SeparablePreconditioner; "
            "from polyseg_mol.model._mixture import initial_phi; sc = pm.Scene.builtin('paper-fig2'); "
            "m = pm.Model.from_scene(sc); t = time.perf_counter(); "
            "SeparablePreconditioner(m, 'numpy', compiled_loops=True).compile(initial_phi(sc).reshape(-1)); "
            "print(time.perf_counter() - t)")
    with tempfile.TemporaryDirectory() as cold:
        env = {**os.environ, "POLYSEG_CACHE_DIR": cold}
        env.pop("NUMBA_CACHE_DIR", None)
        run = [sys.executable, "-c", code]
        first = float(subprocess.run(run, env=env, capture_output=True, text=True, check=True).stdout)
        warm = min(float(subprocess.run(run, env=env, capture_output=True, text=True, check=True).stdout)
                   for _ in range(3))
    return warm, first


def calls_per_run():
    """Set-ups, factorisations and solves of the preconditioner in one cvode-gmres run of the main scene
    (nz = 200, ns = 40, rtol 1e-5, atol 1e-8, t in [0, 25]; LAPACK, numpy back end)."""
    counts = {"setup": 0, "factor": 0, "solve": 0}
    originals = {name: getattr(SeparablePreconditioner, name) for name in counts}

    def counting(name):
        def method(self, *args, **kwargs):
            counts[name] += 1
            return originals[name](self, *args, **kwargs)
        return method

    try:
        for name in counts:
            setattr(SeparablePreconditioner, name, counting(name))
        pm.solve(scene(200, 40).replace(outputs=[0.0, 2.0, 5.0, 25.0]), "cvode-gmres", backend="numpy",
                 rtol=1e-5, atol=1e-8)
    finally:
        for name, fn in originals.items():
            setattr(SeparablePreconditioner, name, fn)
    return counts


def break_even(rows, load, counts, n=8000):
    """Unknowns from which one run like the main scene saves ``load`` seconds by the compiled loops,
    from the per-unknown times of ``n`` unknowns."""
    t = {(r["what"], r["backend"]): r["seconds"] / r["N"] for r in rows if r["N"] == n}
    saving = sum(counts[k] * (t[f"precond {k}", "numpy"] - t[f"precond {k}", "numba"]) for k in counts)
    return load / saving if saving > 0 else float("inf")


def table(rows):
    """Markdown: one row per quantity and back end, one column pair (ns/unknown, x probe) per N."""
    sizes = sorted({r["N"] for r in rows})
    keys = list(dict.fromkeys((r["what"], r["backend"]) for r in rows))
    cell = {(r["what"], r["backend"], r["N"]): r for r in rows}
    head = "| what | backend | " + " | ".join(f"N = {n if n < 10_000 else f'{n:.0e}'.replace('e+0', 'e')}"
                                            for n in sizes) + " |"
    lines = [head, "|" + "---|" * (2 + len(sizes))]
    for what, backend in keys:
        vals = []
        for n in sizes:
            r = cell.get((what, backend, n))
            vals.append("" if r is None else f"{r['ns_per_unknown']:.3g} ns ({r['ratio_to_probe']:.3g}x)")
        lines.append(f"| {what} | {backend} | " + " | ".join(vals) + " |")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="N = 200 and 8000 only")
    ap.add_argument("--no-jax", action="store_true", help="leave the JAX back end out (no compilation)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--batch-ms", type=float, default=50.0, help="least duration of one timed batch")
    ap.add_argument("--csv", help="also write the rows to this CSV file")
    args = ap.parse_args(argv)
    backends = [b for b in _backend.BACKENDS if b != "auto" and not (b == "jax" and args.no_jax)]
    sizes = QUICK if args.quick else tuple(GRIDS)
    rows = measure(sizes, backends, args.repeats, args.batch_ms / 1e3)
    print(f"Kernels per unknown on {platform.processor() or platform.machine()}, {os.cpu_count()} cores; "
          f"minimum of {args.repeats} batches; in parentheses the ratio to the probe (copy-and-scale of the "
          f"state) of the same N.\n")
    print(table(rows))
    if numba_installed():
        warm, cold = fresh_process_cost()
        print(f"\nThe preconditioner's compiled loops, once per fresh process (import numba included): "
              f"{warm:.2f} s from a warm disk cache, {cold:.2f} s compiling into a cold one.")
        counts = calls_per_run()
        print(f"One cvode-gmres run of the main scene makes {counts['setup']} set-ups, {counts['factor']} "
              f"factorisations and {counts['solve']} solves: the compiled loops save the warm load in one such "
              f"run from N = {break_even(rows, warm, counts):.3g} unknowns (per-unknown times at N = 8000).")
    if args.csv:
        with open(args.csv, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)


if __name__ == "__main__":
    main()
