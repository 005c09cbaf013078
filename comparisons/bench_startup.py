"""Time to first solution: what a user waits for in a fresh process.

Everything is measured in this one run on this machine, side by side, each
case in a fresh ``python`` process, the cases interleaved round by round so
that load on a shared machine hits all of them alike (median and minimum of
``--rounds``):

1. ``import polyseg_mol`` against ``import numpy`` (``python -X importtime``,
   cumulative microseconds of the top-level import; bytecode compiled first),
   and ``import sksundae`` after numpy (scikit-sundae, which imports
   scipy.sparse and scipy.optimize): the part of a cvode run's start that a
   tvd run does not pay, and so the floor of the difference of 2.'s runs.
2. ``polyseg run paper-fig2 --out r.nc`` end to end (process start to exit)
   for ``tvd`` and ``cvode-gmres``; cvode-gmres with its default backend
   (``auto``: numpy at this size) and forced onto JAX, the JAX runs with a
   cold cache (a fresh empty ``POLYSEG_CACHE_DIR``) and a warm one.
3. The integrator benchmark's main scene (``bench_integrators.py``: nz = 200,
   ns = 40, van Albada, t in [0, 25]) end to end through the same command
   line, each method at the loosest tolerance that reaches max |phi - ref| <=
   1e-5 in that benchmark (cvode-gmres rtol 1e-5, scipy-bdf rtol 5.6e-6, atol
   = rtol * 1e-3).  The error of every timed run is checked against a tight
   reference (cvode-gmres, rtol 1e-10, computed once and cached in
   ``comparisons/out``).  Beside each: the compile-free time, a second solve
   of the same scene in one process.

With ``--switch`` (about 3 min) also the measurements behind
``backend="auto"`` (``docs/integrators.md``): the RHS per call on numpy and
compiled, and cvode-gmres on the main scene's settings at larger grids on
both backends in one process (the second solve of each, and the JAX
compile time of the first); with ``--diffrax`` (about 1 min) the time to
build each diffrax solve of ``paper-fig2`` in a first and a second process
sharing a cache.

Run from the repository root::

    python comparisons/bench_startup.py            # about 8 min on 2 cores
    python comparisons/bench_startup.py --rounds 1 # smoke run
    python comparisons/bench_startup.py --only --switch --diffrax
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "comparisons" / "out"
MAIN_SET = ["grid.nz=200", "sizes.ns=40", 'numerics.limiter="vanalbada"']
MAIN_SETTINGS = {"cvode-gmres": 1e-5, "scipy-bdf": 5.6e-6}  # bench_results.md, run D
TARGET = 1e-5
REFERENCE = {"method": "cvode-gmres", "rtol": 1e-10, "atol": 1e-13, "backend": "jax"}


def child_env(cache_dir=None) -> dict:
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # a user's install has its bytecode
    env["POLYSEG_CACHE_DIR"] = "off" if cache_dir is None else str(cache_dir)
    return env


def timed(argv, env) -> float:
    start = time.perf_counter()
    subprocess.run(argv, check=True, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    return time.perf_counter() - start


def import_time(module: str, after: str | None = None) -> float:
    """Seconds of ``import module`` in a fresh process, with the module ``after`` imported first."""
    code = f"import {after}; import {module}" if after else f"import {module}"
    out = subprocess.run([sys.executable, "-X", "importtime", "-c", code], check=True,
                         env=child_env(), capture_output=True, text=True).stderr
    line = [row for row in out.splitlines() if row.rstrip().endswith(f"| {module}")][-1]
    return int(line.split("|")[1]) / 1e6


def polyseg(*args) -> list[str]:
    return [sys.executable, "-m", "polyseg_mol", "run", *args, "--quiet"]


def breakdown(argv, cache_dir=None) -> str:
    """One more run with the summary: the wall and compile (imports included) times it reports."""
    loud = [a for a in argv if a != "--quiet"]
    start = time.perf_counter()
    text = subprocess.run(loud, check=True, env=child_env(cache_dir), capture_output=True, text=True).stdout
    total = time.perf_counter() - start
    lines = {line[:17].strip(): line[17:].strip() for line in text.splitlines()}
    wall = float(lines["wall time"].split()[0])
    compile_line = lines.get("compile time", "0 s")
    rest = total - wall - float(compile_line.split()[0])
    return (f"{total:.2f} s = solve {wall:.2f} s + back end {compile_line} + the rest {rest:.2f} s "
            f"(interpreter, numpy, polyseg_mol, scene, writing the file)")


def summary(times) -> str:
    return f"{statistics.median(times):6.2f} s (min {min(times):.2f})"


def run_rounds(cases: dict, rounds: int) -> dict:
    """``cases``: label -> callable returning seconds; interleaved, ``rounds`` times."""
    times = {label: [] for label in cases}
    for _ in range(rounds):
        for label, case in cases.items():
            times[label].append(case())
    return times


def cache_case(argv, state):
    """A run with a cold (fresh, empty) or warm (pre-filled by one run) cache directory."""
    def case():
        with tempfile.TemporaryDirectory(prefix="polyseg-cache-") as tmp:
            if state == "warm":
                timed(argv, child_env(tmp))
            return timed(argv, child_env(tmp))
    return case


COMPILE_FREE = """
import json, sys, time
import polyseg_mol as pm
from polyseg_mol.cli import parse_overrides
scene = pm.Scene.builtin("paper-fig2")
overrides = parse_overrides(json.loads(sys.argv[1]))
scene = scene.override(overrides) if overrides else scene
options = json.loads(sys.argv[2])
pm.solve(scene, **options)
start = time.perf_counter()
r = pm.solve(scene, **options)
print(json.dumps({"second": time.perf_counter() - start, "stats": r.stats}))
"""


def compile_free(sets, options) -> dict:
    out = subprocess.run([sys.executable, "-c", COMPILE_FREE, json.dumps(sets), json.dumps(options)],
                         check=True, env=child_env(), capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


SWITCH = """
import json, sys, time
import numpy as np
import polyseg_mol as pm
from polyseg_mol.model._jax import compiled
nz, ns = int(sys.argv[1]), int(sys.argv[2])
scene = pm.Scene.builtin("paper-fig2").replace(nz=nz, ns=ns, limiter="vanalbada")
model = pm.Model.from_scene(scene)
out = {}
if len(sys.argv) > 3:  # the solves first, so that the first JAX one pays import and compilation
    for backend in ("numpy", "jax"):
        first = pm.solve(scene, "cvode-gmres", backend=backend, rtol=1e-5, atol=1e-8)
        start = time.perf_counter()
        again = pm.solve(scene, "cvode-gmres", backend=backend, rtol=1e-5, atol=1e-8)
        out[f"solve {backend} s"] = time.perf_counter() - start
        out[f"compile {backend} s"] = first.stats["compile_time"]
        out[f"steps {backend}"] = again.stats["steps"]
y = pm.solve(scene.replace(t_end=0.5, outputs=(0.0, 0.5)), "tvd").phi[-1].reshape(-1)
f, g = model.flat_rhs(np), compiled(model)
for name, fn in (("numpy", f), ("jax", lambda u: np.asarray(g(u)))):
    fn(y)
    start = time.perf_counter()
    for _ in range(100):
        fn(y)
    out[f"rhs {name} ms"] = (time.perf_counter() - start) * 10
print(json.dumps(out))
"""


def switch_study():
    print("## 4. behind backend='auto': RHS per call, and cvode-gmres (rtol 1e-5) on both backends")
    print("  (one process per grid, no persistent cache; solve = the second of two, compile = the first's)")
    for nz, ns, solve in ((20, 10, False), (200, 40, True), (500, 80, True), (1000, 100, True)):
        argv = [sys.executable, "-c", SWITCH, str(nz), str(ns)] + (["solve"] if solve else [])
        row = json.loads(subprocess.run(argv, check=True, env=child_env(), capture_output=True,
                                        text=True).stdout.strip().splitlines()[-1])
        text = f"  nz x ns = {nz} x {ns} ({nz * ns} unknowns): RHS numpy {row['rhs numpy ms']:.3f} ms, " \
               f"jax {row['rhs jax ms']:.3f} ms"
        if solve:
            text += (f"; cvode-gmres numpy {row['solve numpy s']:.2f} s ({row['steps numpy']} steps), "
                     f"jax {row['solve jax s']:.2f} s ({row['steps jax']} steps) + compile "
                     f"{row['compile jax s']:.2f} s (import jax included)")
        print(text, flush=True)
    print()


DIFFRAX = """
import json, polyseg_mol as pm
r = pm.solve(pm.Scene.builtin("paper-fig2"), __import__("sys").argv[1])
print(json.dumps({"build": r.compile_times.get("diffrax"), "hits": r.stats["cache_hits"],
                  "misses": r.stats["cache_misses"]}))
"""


def diffrax_study():
    print("## 5. building the diffrax solve of paper-fig2: first and second process, one cache")
    for method in ("diffrax-tsit5", "diffrax-kvaerno5", "diffrax-kencarp4"):
        with tempfile.TemporaryDirectory(prefix="polyseg-cache-") as tmp:
            rows = [json.loads(subprocess.run([sys.executable, "-c", DIFFRAX, method], check=True,
                                              env=child_env(tmp), capture_output=True,
                                              text=True).stdout.strip().splitlines()[-1]) for _ in range(2)]
        print(f"  {method:18s} first {rows[0]['build']:.2f} s ({rows[0]['misses']} compiled), "
              f"second {rows[1]['build']:.2f} s ({rows[1]['hits']} loaded, {rows[1]['misses']} compiled)",
              flush=True)
    print()


def main_reference():
    OUT.mkdir(exist_ok=True)
    path = OUT / "startup-main-reference.npy"
    if not path.exists():
        import polyseg_mol as pm
        from polyseg_mol.cli import parse_overrides

        scene = pm.Scene.builtin("paper-fig2").override(parse_overrides(MAIN_SET))
        np.save(path, pm.solve(scene, **REFERENCE).phi)
    return np.load(path)


def max_error(nc_path, ref) -> float:
    import xarray as xr

    with xr.open_dataset(nc_path) as ds:
        phi = ds["phi"].values
    return float(np.max(np.abs(phi[1:] - ref[1:])))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--switch", action="store_true", help="also the study behind backend='auto'")
    parser.add_argument("--diffrax", action="store_true", help="also the diffrax build times")
    parser.add_argument("--only", action="store_true", help="only the studies asked for by flags")
    args = parser.parse_args(argv)
    rounds = args.rounds
    subprocess.run([sys.executable, "-m", "compileall", "-q", str(ROOT / "polyseg_mol")], check=True)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                            cwd=ROOT).stdout.strip()
    print(f"# bench_startup  {time.strftime('%Y-%m-%d %H:%M')}  commit {commit}")
    print(f"machine: nproc={os.cpu_count()}, Python {platform.python_version()}, "
          f"load average at start {os.getloadavg()[0]:.2f}; {rounds} interleaved rounds, median (min)\n")
    if args.switch:
        switch_study()
    if args.diffrax:
        diffrax_study()
    if args.only:
        return

    print("## 1. import (python -X importtime, cumulative)")
    imports = run_rounds({"numpy": lambda: import_time("numpy"),
                          "polyseg_mol": lambda: import_time("polyseg_mol"),
                          "sksundae (numpy loaded)": lambda: import_time("sksundae", after="numpy")}, max(rounds, 5))
    for label, t in imports.items():
        print(f"  import {label:24s} {statistics.median(t) * 1e3:6.0f} ms (min {min(t) * 1e3:.0f})")
    ratio = min(imports["polyseg_mol"]) / min(imports["numpy"])
    print(f"  ratio polyseg_mol / numpy (minima): {ratio:.2f} (target <= 1.3)\n")

    work = Path(tempfile.mkdtemp(prefix="polyseg-startup-"))
    try:
        print("## 2. polyseg run paper-fig2 --out r.nc, end to end (fresh process)")
        out = str(work / "r.nc")
        tvd = polyseg("paper-fig2", "--out", out)
        gmres = polyseg("paper-fig2", "--method", "cvode-gmres", "--out", out)
        gmres_jax = [*gmres, "--backend", "jax"]
        fig2 = run_rounds({
            "tvd": lambda: timed(tvd, child_env()),
            "cvode-gmres (auto: numpy), cold cache": cache_case(gmres, "cold"),
            "cvode-gmres (auto: numpy), warm cache": cache_case(gmres, "warm"),
            "cvode-gmres --backend jax, cold cache": cache_case(gmres_jax, "cold"),
            "cvode-gmres --backend jax, warm cache": cache_case(gmres_jax, "warm"),
        }, rounds)
        for label, t in fig2.items():
            print(f"  {label:40s} {summary(t)}")
        base = statistics.median(fig2["tvd"])
        print(f"  where the time goes, tvd:                 {breakdown(tvd)}")
        with tempfile.TemporaryDirectory(prefix="polyseg-cache-") as tmp:
            print(f"  where the time goes, cvode-gmres (numpy): {breakdown(gmres, tmp)}")
            breakdown(gmres_jax, tmp)
            print(f"  where the time goes, cvode-gmres (jax, warm cache): {breakdown(gmres_jax, tmp)}")
        for state, target in (("warm", 1.5), ("cold", 3.0)):
            label = f"cvode-gmres (auto: numpy), {state} cache"
            print(f"  ratio cvode-gmres / tvd, {state} cache: {statistics.median(fig2[label]) / base:.2f} "
                  f"(target <= {target})")
        floor = (base + statistics.median(imports["sksundae (numpy loaded)"])) / base
        print(f"  of which importing scikit-sundae alone: (tvd + import sksundae) / tvd = {floor:.2f}")
        print()

        print("## 3. nz = 200, ns = 40, t in [0, 25], error 1e-5: end to end through the CLI (fresh process)")
        ref = main_reference()
        sets = [a for s in MAIN_SET for a in ("--set", s)]
        cases, argvs = {}, {}
        for method, rtol in MAIN_SETTINGS.items():
            tol = ["--rtol", str(rtol), "--atol", str(rtol * 1e-3)]
            backends = ("auto", "jax") if method == "cvode-gmres" else ("auto",)
            for backend in backends:
                flag = [] if backend == "auto" else ["--backend", backend]
                for state in ("cold", "warm"):
                    label = f"{method} rtol {rtol:g} backend {backend}, {state} cache"
                    path = str(work / f"{method}-{backend}-{state}.nc")
                    argvs[label] = path
                    cases[label] = cache_case(polyseg("paper-fig2", *sets, "--method", method, *tol, *flag,
                                                      "--out", path), state)
        main_times = run_rounds(cases, rounds)
        for label, t in main_times.items():
            print(f"  {label:48s} {summary(t)}  max err {max_error(argvs[label], ref):.2e}")
        bdf = statistics.median(main_times[f"scipy-bdf rtol {MAIN_SETTINGS['scipy-bdf']:g} backend auto, cold cache"])
        for backend in ("auto", "jax"):
            for state, target in (("cold", 5), ("warm", 10)):
                label = f"cvode-gmres rtol {MAIN_SETTINGS['cvode-gmres']:g} backend {backend}, {state} cache"
                print(f"  speed-up of cvode-gmres ({backend}) over scipy-bdf, {state} cache: "
                      f"{bdf / statistics.median(main_times[label]):.2f} (target >= {target})")
        print("\n  compile-free: the second solve of the scene in one process")
        for method, rtol in MAIN_SETTINGS.items():
            for backend in (("auto", "jax") if method == "cvode-gmres" else ("auto",)):
                options = {"method": method, "rtol": rtol, "atol": rtol * 1e-3, "backend": backend}
                second = compile_free(MAIN_SET, options)
                st = second["stats"]
                print(f"  {method} backend {backend:4s}: {second['second']:.2f} s  ({st['steps']} steps, "
                      f"{st['rhs_evals']} RHS evaluations)")
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
