"""Integrators side by side: the cost of a fixed accuracy on a refined paper scene.

Every method integrates the *same* semi-discretisation (one RHS, ``_operators``),
so the reference below is the exact solution of that ODE system and each
method's error is its time-integration error alone.

Studies (all by default; pick some with the flags):

``--main``        refined ``paper-fig2`` (nz = 200, ns = 40 bins on [0.5, 1],
                  t in [0, 25], outputs 0, 2, 5, 25).  (a) a tight reference
                  (``--ref-method`` at ``--ref-rtol``) checked against a second
                  method (``--check-method``) at the same tolerance; (b) for each
                  method the loosest setting that reaches ``max |phi - ref| <=
                  --target`` at t = 2, 5, 25: ``rtol`` (``atol = rtol * 1e-3``)
                  for adaptive methods, searched by decades from 1e-3 then
                  refined by two bisections to a quarter decade; ``cfl`` for the explicit TVD
                  schemes (see ``tune_explicit``).  Each method runs in a fresh
                  process (multiprocessing "spawn"), which gives its peak memory
                  as its VmHWM (peak RSS of the process image).
``--scaling-nz``  speed-up of the best implicit method over ``tvd-jax`` (cfl 0.4)
                  at nz = 100, 200, 400 (ns = 40), fixed settings.
``--scaling-ns``  nz = 200: wall time of the best implicit method for ns = 10 ... 160
                  at a fixed tolerance, and the exponent p of wall ~ ns^p.
``--big``         nz = 1000, ns = 100 with cvode-gmres: finishes? peak memory?
``--diffrax``     ``diffrax-kvaerno5`` against ``cvode`` on ``paper-fig2`` (``--limiter``,
                  default van Albada) at rtol 1e-8, timed alternately in one process.

The main study also times the best method and ``scipy-bdf`` alternately in one
process (``--paired-rounds``), so that both see the same load.

Times are wall-clock seconds of ``polyseg_mol.solve`` measured outside it,
less the compile time the method reports (JAX compilation), which is shown
apart.  ``cvode`` and ``cvode-gmres`` run on the compiled RHS (``--backend
jax``, the default here; the package's own default, ``auto``, picks numpy at
this size): this study measures the compile-free cost of a run,
``comparisons/bench_startup.py`` what a fresh process pays.  The scipy
baselines keep the package's default (numpy at this size).  Explicit runs
predicted to take longer than ``--tvd-budget`` seconds are not run: their
time is extrapolated from a run to t = 2 and labelled.

Run from the repository root::

    python comparisons/bench_integrators.py            # everything (~20 min on 2 cores)
    python comparisons/bench_integrators.py --main
    python comparisons/bench_integrators.py --scaling-ns --best cvode-gmres --rtol 1e-5
    python comparisons/bench_integrators.py --quick    # smoke run, < 1 min
"""

from __future__ import annotations

import argparse
import hashlib
import math
import multiprocessing as mp
import os
import platform
import resource
import sys
import tempfile
import time
import warnings

import numpy as np

DEFAULT_METHODS = ("tvd-jax", "tvd", "cvode", "cvode-sparse", "cvode-gmres", "scipy-bdf",
                   "scipy-lsoda", "ida", "diffrax-kvaerno5", "diffrax-kencarp4", "diffrax-tsit5")
ANCHOR, BASELINE = "tvd-jax", "scipy-bdf"
PAPER_OUTPUTS = (0.0, 2.0, 5.0, 25.0)
RTOLS = tuple(10.0 ** -k for k in range(3, 12))  # 1e-3 ... 1e-11
REFINE_STEPS = 2  # bisections of log(rtol) after the decade search: a quarter decade
ATOL_FACTOR = 1e-3
TVD_CFL = 0.4
TVD_ORDER = {"tvd": 1, "tvd-ssprk2": 2, "tvd-ssprk3": 3}
PROBE_T = 2.0  # explicit runs are first probed to this time
REPEAT_BELOW = 15.0  # adaptive runs faster than this (s) are timed --repeat times, fastest kept


# -- setup ---------------------------------------------------------------------------


def scene_for(nz, ns, t_end, limiter):
    import polyseg_mol as pm

    return with_t_end(pm.Scene.builtin("paper-fig2").replace(nz=nz, s_min=0.5, s_max=1.0, ns=ns,
                                                               limiter=limiter), t_end)


def with_t_end(scene, t_end, t_eval=None):
    t_eval = outputs(t_end) if t_eval is None else t_eval
    return scene.replace(t_end=float(t_end), outputs=tuple(float(t) for t in t_eval))


def outputs(t_end):
    ts = [t for t in PAPER_OUTPUTS if t < t_end]
    return np.asarray(ts + [t_end])


def is_explicit(method):
    return method.removesuffix("-jax") in TVD_ORDER


def order_of(method):
    return TVD_ORDER[method.removesuffix("-jax")]


def quiet():
    warnings.filterwarnings("ignore")


def rss_mb():
    """Peak resident memory of this process image, MiB.

    ``VmHWM`` of ``/proc/self/status``: unlike ``ru_maxrss`` it is reset by
    ``exec``, so a spawned child does not inherit its parent's peak.
    """
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB


# -- one run -------------------------------------------------------------------------


BACKEND_ENV = "POLYSEG_BENCH_BACKEND"  # read by the spawned workers too


def run_once(scene, method, t_eval, ref=None, **options):
    """Solve; return wall (excl. compile), compile, stats and max error vs ``ref``."""
    import polyseg_mol as pm

    if method.startswith("cvode") and "backend" in pm.METHODS[method].defaults():
        options = {"backend": os.environ.get(BACKEND_ENV, "jax"), **options}

    start = time.perf_counter()
    try:
        res = pm.solve(scene, method=method, t_eval=t_eval, **options)
    except (pm.SolverError, ValueError) as exc:
        return {"ok": False, "reason": str(exc).split(". Suggestion")[0][:160],
                "wall": time.perf_counter() - start, "options": options}
    ext = time.perf_counter() - start
    comp = res.stats.get("compile_time") or 0.0
    out = {"ok": True, "wall": ext - comp, "compile": comp, "stats": dict(res.stats),
           "options": options, "phi": res.phi}
    if ref is not None:
        n = min(len(ref), len(res.phi))
        out["errors"] = [float(np.max(np.abs(res.phi[k] - ref[k]))) for k in range(1, n)]
        out["err"] = max(out["errors"])
    return out


def adaptive_options(rtol):
    return {"rtol": rtol, "atol": rtol * ATOL_FACTOR}


def fmt_opts(options):
    if "cfl" in options:
        return f"cfl={options['cfl']:.3g}"
    return f"rtol={options['rtol']:.1e}"


def log(msg):
    print(msg, flush=True)


# -- tuning --------------------------------------------------------------------------


def tune_adaptive(scene, method, ref, target, budget, repeat=1):
    """Loosest rtol in 1e-3 ... 1e-11 (decades, then ``REFINE_STEPS`` bisections) reaching ``target``."""
    t_eval = outputs(scene.t_end)
    tries, spent, chosen, failing = [], 0.0, None, None
    compile_time = None
    for rtol in RTOLS:
        r = run_once(scene, method, t_eval, ref, **adaptive_options(rtol))
        spent += r["wall"] + r.get("compile", 0.0)
        tries.append(r)
        if compile_time is None and r["ok"]:
            compile_time = r["compile"]
        log(f"    {method:18s} rtol={rtol:.0e}: " + (f"err={r['err']:.2e} wall={r['wall']:.2f}s"
                                                     if r["ok"] else f"FAILED ({r['reason']})"))
        if r["ok"] and r["err"] <= target:
            chosen = r
            break
        failing = rtol
        if spent > budget:
            log(f"    {method}: search budget {budget:.0f}s spent")
            break
    # bisect log(rtol) between the last failing and the first passing decade, REFINE_STEPS times
    for _ in range(REFINE_STEPS):
        if chosen is None or failing is None or spent > budget:
            break
        mid = math.sqrt(failing * chosen["options"]["rtol"])
        r = run_once(scene, method, t_eval, ref, **adaptive_options(mid))
        spent += r["wall"] + r.get("compile", 0.0)
        tries.append(r)
        log(f"    {method:18s} rtol={mid:.1e}: " + (f"err={r['err']:.2e} wall={r['wall']:.2f}s"
                                                    if r["ok"] else f"FAILED ({r['reason']})"))
        if r["ok"] and r["err"] <= target:
            chosen = r
        else:
            failing = mid
    if chosen is not None:
        # time the chosen setting again (warm), keep the fastest of ``repeat`` runs; the first
        # (cold) run of the search never counts
        n_more = max(repeat - 1, 0) if chosen["wall"] < REPEAT_BELOW else 0
        if chosen is tries[0]:
            n_more = max(n_more, 1)
            chosen = dict(chosen, wall=math.inf)
        walls = [chosen["wall"]]
        for _ in range(n_more):
            r = run_once(scene, method, t_eval, ref, **chosen["options"])
            if r["ok"]:
                walls.append(r["wall"])
        chosen = dict(chosen, wall=min(walls), timed=len([w for w in walls if w < math.inf]))
    if chosen is None:
        ok = [r for r in tries if r["ok"]]
        best = min(ok, key=lambda r: r["err"]) if ok else None
        note = "target not reached" + ("" if ok else f": {tries[-1]['reason']}")
        return {"reached": False, "result": best, "compile": compile_time, "note": note}
    return {"reached": True, "result": chosen, "compile": compile_time, "note": ""}


def probe(scene, method, ref2, cfl):
    """Run to ``PROBE_T`` (outputs 0, 2): the same steps as the full run up to t = 2."""
    short = with_t_end(scene, PROBE_T, [0.0, PROBE_T])
    r = run_once(short, method, np.array([0.0, PROBE_T]), ref2, cfl=cfl)
    return r


def tune_explicit(scene, method, ref, target, budget):
    """The largest cfl reaching ``target``, within ``budget`` seconds per run.

    1. Probe to t = 2 at cfl 0.4 and 0.2: error at t = 2 (exact for the full
       run, which takes the same steps up to 2), observed order, seconds per
       unit time.
    2. Full run at cfl 0.4 if predicted within budget.
    3. Target met: try cfl 1.0 then 0.7 (SSP coefficient 1) for SSPRK2/3.
       Not met: cfl* = 0.4 (target / err)^(1/p) * 0.8; run it if predicted
       within budget, else report cfl* and its time as extrapolated.
    """
    t_eval, T = outputs(scene.t_end), scene.t_end
    ref2 = ref[:2] if ref is not None else None  # reference at t = 0 and 2 (output 1 is t = 2)
    p1 = probe(scene, method, ref2, TVD_CFL)
    if not p1["ok"]:
        return {"reached": False, "result": None, "compile": None, "note": p1["reason"]}
    compile_time = p1["compile"]
    p2 = probe(scene, method, ref2, TVD_CFL / 2)
    # seconds per step from the second (warm) probe; steps ~ t / cfl (the step is nearly constant)
    per_step = (p2 if p2["ok"] else p1)["wall"] / (p2 if p2["ok"] else p1)["stats"]["steps"]
    steps_04 = p1["stats"]["steps"] * T / PROBE_T

    def predicted(cfl):
        return per_step * steps_04 * TVD_CFL / cfl

    p_obs = order_of(method)
    if p2["ok"] and p2["err"] > 0 and p1["err"] > p2["err"]:
        p_obs = math.log(p1["err"] / p2["err"]) / math.log(2.0)
    log(f"    {method:18s} probe t<={PROBE_T:g}: err(cfl 0.4)={p1['err']:.2e} err(cfl 0.2)="
        f"{p2.get('err', float('nan')):.2e} observed order {p_obs:.2f}; "
        f"predicted full run at cfl 0.4: {predicted(TVD_CFL):.0f}s")

    def full(cfl):
        if predicted(cfl) > budget:
            return None
        r = run_once(scene, method, t_eval, ref, cfl=cfl)
        log(f"    {method:18s} cfl={cfl:.3g}: " + (f"err={r['err']:.2e} wall={r['wall']:.2f}s steps="
                                                   f"{r['stats']['steps']}" if r["ok"] else
                                                   f"FAILED ({r['reason']})"))
        return r if r["ok"] else None

    base = full(TVD_CFL)
    if base is None:  # too slow even at 0.4: extrapolate from the probe
        base = dict(p1, wall=predicted(TVD_CFL), extrapolated=True,
                    stats={k: (v * T / PROBE_T if k in ("steps", "rhs_evals") else v)
                           for k, v in p1["stats"].items()}, options={"cfl": TVD_CFL})
    at_04 = base
    if base["err"] <= target:
        chosen = base
        if order_of(method) > 1:
            for cfl in (1.0, 0.7):
                r = full(cfl)
                if r is not None and r["err"] <= target:
                    chosen = r
                    break
        return {"reached": True, "result": chosen, "compile": compile_time, "at_04": at_04,
                "note": "err at t=2 only (extrapolated)" if chosen.get("extrapolated") else ""}
    exponent = max(p_obs, 0.5)
    cfl_star = TVD_CFL * (target / base["err"]) ** (1.0 / exponent) * 0.8
    r = full(cfl_star)
    if r is not None and r["err"] <= target:
        return {"reached": True, "result": r, "compile": compile_time, "at_04": at_04, "note": ""}
    if r is not None:
        return {"reached": False, "result": r, "compile": compile_time, "at_04": at_04,
                "note": f"best measured at cfl={cfl_star:.3g}"}
    steps_star = base["stats"]["steps"] * TVD_CFL / cfl_star
    extra = {"cfl": cfl_star, "wall": predicted(cfl_star), "steps": steps_star,
             "rhs_evals": steps_star * base["stats"]["rhs_evals"] / max(base["stats"]["steps"], 1)}
    return {"reached": False, "result": base, "compile": compile_time, "at_04": at_04,
            "extrapolated_target": extra,
            "note": (f"needs cfl~{cfl_star:.3g} (err ~ cfl^{exponent:.2f}): predicted "
                     f"{extra['wall']:.0f}s > --tvd-budget, not run")}


# -- one method in a fresh process ---------------------------------------------------------


def method_task(task):
    """Child process: tune one method; report its result and peak RSS."""
    quiet()
    import polyseg_mol as pm  # noqa: F401
    from polyseg_mol._jax import jax_modules

    jax_modules()
    scene = scene_for(task["nz"], task["ns"], task["t_end"], task["limiter"])
    base_rss = rss_mb()
    if is_explicit(task["method"]):
        out = tune_explicit(scene, task["method"], task["ref"], task["target"], task["budget"])
    else:
        out = tune_adaptive(scene, task["method"], task["ref"], task["target"], task["budget"],
                            task["repeat"])
    for key in ("result", "at_04"):
        if out.get(key) is not None:
            out[key] = {k: v for k, v in out[key].items() if k != "phi"}
    out["rss_peak"] = rss_mb()
    out["rss_base"] = base_rss
    return out


def paired_task(task):
    """Child process: time two methods alternately, warm, ``rounds`` times each.

    Both see the same load on a shared machine, so their ratio is steadier
    than one of runs made minutes apart.  The scene is the refined one of
    ``scene_for`` or, with ``builtin``, that built-in scene with ``limiter``.
    """
    import polyseg_mol as pm

    quiet()
    if task.get("builtin"):
        scene = pm.Scene.builtin(task["builtin"]).replace(limiter=task["limiter"])
    else:
        scene = scene_for(task["nz"], task["ns"], task["t_end"], task["limiter"])
    t_eval = scene.output_times if task.get("builtin") else outputs(scene.t_end)
    walls = {name: [] for name, _ in task["methods"]}
    compile_time = {}
    for name, options in task["methods"]:  # warm-up: compilation and first-call costs
        compile_time[name] = run_once(scene, name, t_eval, None, **options).get("compile", 0.0)
    for _ in range(task["rounds"]):
        for name, options in task["methods"]:
            walls[name].append(run_once(scene, name, t_eval, None, **options)["wall"])
    return {"walls": walls, "compile": compile_time}


def paired_line(pair, out, rounds):
    """One log line of :func:`paired_task`'s result; returns it and ``t(second) / t(first)``."""
    (first, _), (second, _) = pair
    walls = out["walls"]
    fast = {name: min(w) for name, w in walls.items()}
    per_round = sorted(b / a for a, b in zip(walls[first], walls[second], strict=True))
    line = (f"paired timing, one process, {rounds} alternating warm rounds: "
            + ", ".join(f"{name} {fmt_opts(opts)} fastest {fast[name]:.3g}s (all: "
                        + " ".join(f"{w:.3g}" for w in walls[name])
                        + f"; compile {out['compile'][name]:.2f}s)" for name, opts in pair)
            + f"; ratio of fastest {fast[second] / fast[first]:.3g}, median of the rounds' ratios "
              f"{per_round[len(per_round) // 2]:.3g}")
    return line, fast[second] / fast[first]


def _child_main(conn, fn, task):
    try:
        conn.send(("ok", fn(task)))
    except BaseException as exc:  # report, don't hang the parent
        conn.send(("error", repr(exc)[:300]))
    finally:
        conn.close()


def in_child(fn, task, timeout=None):
    """``fn(task)`` in a fresh spawned process; ``TimeoutError`` after ``timeout`` seconds."""
    ctx = mp.get_context("spawn")
    recv, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child_main, args=(send, fn, task))
    proc.start()
    send.close()
    try:
        if not recv.poll(timeout):
            raise TimeoutError(f"no result after {timeout:.0f}s")
        status, value = recv.recv()
    except EOFError:
        status, value = "error", f"the process died (exit code {proc.exitcode})"
    finally:
        if proc.is_alive() and not recv.poll(0):
            proc.terminate()  # only this child, by its handle
        proc.join(10)
    if status != "ok":
        raise RuntimeError(value)
    return value


# -- reference -----------------------------------------------------------------------------


def cached_solution(cache_dir, scene, method, rtol, label):
    """A tight solution of ``scene`` by ``method`` at ``rtol``, cached on disk."""
    t_eval = outputs(scene.t_end)
    key = f"{scene.nz}-{scene.ns}-{scene.t_end}-{scene.limiter}-{scene.flux}-{method}-{rtol:.1e}"
    path = os.path.join(cache_dir, f"ref-{hashlib.sha1(key.encode()).hexdigest()[:12]}.npz")
    if os.path.exists(path):
        data = np.load(path)
        log(f"  {label}: {method} rtol={rtol:.0e} atol={rtol * ATOL_FACTOR:.0e}: {int(data['steps'])} "
            f"steps, {float(data['wall']):.1f}s when computed (cached: {path})")
        return data["phi"], {"wall": float(data["wall"]), "steps": int(data["steps"])}
    r = run_once(scene, method, t_eval, None, **adaptive_options(rtol))
    if not r["ok"]:
        raise SystemExit(f"{label} {method} failed: {r['reason']}")
    os.makedirs(cache_dir, exist_ok=True)
    np.savez(path, phi=r["phi"], wall=r["wall"], steps=r["stats"]["steps"])
    log(f"  {label}: {method} rtol={rtol:.0e} atol={rtol * ATOL_FACTOR:.0e}: "
        f"{r['stats']['steps']} steps, {r['wall']:.1f}s")
    return r["phi"], {"wall": r["wall"], "steps": r["stats"]["steps"]}


# -- tables --------------------------------------------------------------------------------


def _num(x, f="{:.3g}"):
    return "—" if x is None else f.format(x)


def _count(x, star=""):
    return "—" if x is None else f"{x:.0f}{star}"


def main_study(args, methods):
    import polyseg_mol as pm

    nz, ns, T = args.nz, args.ns, args.t_end
    scene = scene_for(nz, ns, T, args.limiter)
    log(f"\n## Main study: nz={nz}, ns={ns}, t_end={T:g}, limiter={args.limiter}, "
        f"flux={scene.flux}, C={scene.C}, D={scene.D}, N={nz * ns}, outputs {[float(t) for t in outputs(T)]}")
    log("\n(a) reference")
    ref, _ = cached_solution(args.cache_dir, scene, args.ref_method, args.ref_rtol, "reference")
    chk, _ = cached_solution(args.cache_dir, scene, args.check_method, args.ref_rtol, "check")
    diffs = [float(np.max(np.abs(chk[k] - ref[k]))) for k in range(1, len(ref))]
    log(f"  max |{args.check_method} - {args.ref_method}| at t = {[float(t) for t in outputs(T)[1:]]}: "
        + ", ".join(f"{d:.1e}" for d in diffs)
        + f"  ({'OK' if max(diffs) <= args.target / 100 else 'WARNING'}: "
          f"{'<=' if max(diffs) <= args.target / 100 else '>'} target/100 = {args.target / 100:.0e})")

    log(f"\n(b) loosest setting reaching max|phi - ref| <= {args.target:.0e} (each method in a fresh "
        "process)")
    rows = {}
    for method in methods:
        pm._integrators.get_integrator(method)  # an unknown name fails here, before any work
        log(f"  {method}:")
        task = dict(method=method, nz=nz, ns=ns, t_end=T, limiter=args.limiter, ref=ref,
                    target=args.target,
                    repeat=args.repeat,
                    budget=(args.anchor_budget if method == ANCHOR else args.tvd_budget)
                    if is_explicit(method) else args.search_budget)
        try:
            rows[method] = in_child(method_task, task, timeout=args.method_timeout)
        except (TimeoutError, RuntimeError) as exc:  # a crash or hang of the child is a result too
            rows[method] = {"reached": False, "result": None, "note": f"crashed: {exc!r}"[:160]}
            log(f"    {method}: {rows[method]['note']}")

    def t_target(m):
        row = rows.get(m)
        if not row or not row["reached"]:
            if row and row.get("extrapolated_target"):
                return row["extrapolated_target"]["wall"], True
            return None, False
        return row["result"]["wall"], bool(row["result"].get("extrapolated"))

    t_anchor, anchor_extrap = t_target(ANCHOR)
    t_base, _ = t_target(BASELINE)
    log(f"\n### Cost to reach max|phi - ref| <= {args.target:.0e} (nz={nz}, ns={ns}, "
        f"t_end={T:g}, {args.limiter})\n")
    log("wall: seconds excluding compile time (one run, or the fastest of a few warm runs as noted); "
        "speed-up: time of tvd-jax (resp. scipy-bdf) "
        "at the target divided by this method's; RSS: peak resident memory (VmHWM) of the "
        "method's own spawned process, and its growth over the same process after imports; * = extrapolated, not run\n")
    log("| method | setting | max err | wall s | compile s | steps | RHS evals | Jac evals | "
        "peak RSS MB | ΔRSS MB | speed-up vs tvd-jax | speed-up vs scipy-bdf | note |")
    log("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    best, best_t = None, math.inf
    for m, row in rows.items():
        r = row.get("result")
        if r is None:
            log(f"| {m} | — | — | — | — | — | — | — | — | — | — | — | {row['note']} |")
            continue
        st = r["stats"]
        extrap = row.get("extrapolated_target")
        if row["reached"]:
            wall, star = r["wall"], "*" if r.get("extrapolated") else ""
            setting, steps, rhs = fmt_opts(r["options"]), st["steps"], st["rhs_evals"]
            err = f"{r['err']:.2e}"
            if r.get("timed", 1) > 1:
                row["note"] = (row["note"] + "; " if row["note"] else "") + f"fastest of {r['timed']} runs"
        elif extrap:
            wall, star = extrap["wall"], "*"
            setting, steps, rhs = f"cfl={extrap['cfl']:.3g}*", extrap["steps"], extrap["rhs_evals"]
            err = f"({r['err']:.2e} at cfl={r['options']['cfl']:.3g}{'*' if r.get('extrapolated') else ''})"
        else:
            wall, star = r["wall"], ""
            setting, steps, rhs = fmt_opts(r["options"]), st["steps"], st["rhs_evals"]
            err = f"{r['err']:.2e} (not met)"
        sp_a = f"{t_anchor / wall:.3g}" + ("*" if anchor_extrap or star else "") if t_anchor else "—"
        sp_b = f"{t_base / wall:.3g}" + star if t_base else "—"
        log(f"| {m} | {setting} | {err} | {wall:.3g}{star} | {_num(row.get('compile'), '{:.2f}')} | "
            f"{_count(steps, star)} | {_count(rhs, star)} | {_num(st.get('jac_evals'), '{}')} | "
            f"{row['rss_peak']:.0f} | {row['rss_peak'] - row['rss_base']:.0f} | {sp_a} | {sp_b} | "
            f"{row['note']} |")
        if row["reached"] and not star and wall < best_t:
            best, best_t = m, wall
        a = row.get("at_04")
        if a is not None and a is not r and (row["reached"] is False or a["options"] != r["options"]):
            st, star = a["stats"], "*" if a.get("extrapolated") else ""
            err = f"{a['err']:.2e}" + (" (t=2 only)" if star else "")
            sp_a = f"{t_anchor / a['wall']:.3g}" + ("*" if anchor_extrap or star else "") if t_anchor else "—"
            sp_b = f"{t_base / a['wall']:.3g}{star}" if t_base else "—"
            log(f"| {m} @ cfl 0.4 | cfl=0.4 | {err} | {a['wall']:.3g}{star} | — | {_count(st['steps'], star)} | "
                f"{_count(st['rhs_evals'], star)} | 0 | (same process) | | {sp_a} | {sp_b} | "
                "misses the target; shown for scale |")
    at04 = rows.get(ANCHOR, {}).get("at_04")
    log("")
    if best is None:
        log("no method reached the target")
        return rows, None
    log(f"best method: {best} ({fmt_opts(rows[best]['result']['options'])}, {best_t:.3g}s)")
    verdicts = []
    if t_anchor:
        s = t_anchor / best_t
        verdicts.append(("best >= 10x faster than tvd-jax (at the target" +
                         (", tvd-jax time extrapolated)" if anchor_extrap else ")"), s))
    if at04 is not None:
        s = at04["wall"] / best_t
        verdicts.append((f"best >= 10x faster than tvd-jax at cfl 0.4 (err {at04['err']:.1e}"
                         f"{', extrapolated' if at04.get('extrapolated') else ''}; conservative)", s))
    if t_base:
        verdicts.append(("best >= 10x faster than scipy-bdf (at the target)", t_base / best_t))
    base_row = rows.get(BASELINE)
    if base_row and base_row["reached"] and best != BASELINE:
        pair = [(best, rows[best]["result"]["options"]), (BASELINE, base_row["result"]["options"])]
        task = dict(methods=pair, rounds=args.paired_rounds, nz=nz, ns=ns, t_end=T, limiter=args.limiter)
        line, ratio = paired_line(pair, in_child(paired_task, task, timeout=args.method_timeout),
                                  args.paired_rounds)
        log("\n" + line)
        verdicts.append(("best >= 10x faster than scipy-bdf (at the target, paired timing)", ratio))
    for text, s in verdicts:
        log(f"  {'PASS' if s >= 10 else 'FAIL'}: {text}: {s:.3g}x")
    return rows, (best, rows[best]["result"]["options"].get("rtol"))


def timed(scene, method, t_eval, repeat, **options):
    """The fastest of ``repeat`` runs (fewer when a run takes over ``REPEAT_BELOW`` s)."""
    best = None
    for _ in range(max(repeat, 1)):
        r = run_once(scene, method, t_eval, None, **options)
        if not r["ok"]:
            return r
        best = r if best is None or r["wall"] < best["wall"] else best
        if r["wall"] > REPEAT_BELOW:
            break
    return best


def warm_up(scene, method, **options):
    """A very short run with the same number of outputs: compiles outside the timing."""
    te = outputs(scene.t_end) * 1e-4
    run_once(with_t_end(scene, te[-1], te), method, te, None, **options)


def scaling_nz(args, best, rtol):
    log(f"\n## Scaling in nz: {best} (rtol={rtol:.1e}, atol={rtol * ATOL_FACTOR:.1e}) vs tvd-jax "
        f"(cfl {TVD_CFL}), ns={args.ns}, t_end={args.t_end:g}, {args.limiter}; fixed settings\n")
    log(f"{best}: fastest of {args.repeat} warm runs; tvd-jax: one run\n")
    log("| nz | N | tvd-jax wall s | tvd-jax steps | " + best + " wall s | " + best
        + " steps | speed-up |")
    log("|---|---|---|---|---|---|---|")
    extrapolated = False
    for nz in args.nz_list:
        scene = scene_for(nz, args.ns, args.t_end, args.limiter)
        t_eval = outputs(args.t_end)
        warm_up(scene, ANCHOR, cfl=TVD_CFL)
        probe(scene, ANCHOR, None, TVD_CFL)  # compiles the probe
        p = probe(scene, ANCHOR, None, TVD_CFL)
        pred = p["wall"] / PROBE_T * args.t_end
        if pred <= args.tvd_budget:
            a = run_once(scene, ANCHOR, t_eval, None, cfl=TVD_CFL)
            ta, sa, star = a["wall"], a["stats"]["steps"], ""
        else:
            ta, sa, star = pred, p["stats"]["steps"] * args.t_end / PROBE_T, "*"
            extrapolated = True
        warm_up(scene, best, **adaptive_options(rtol))
        b = timed(scene, best, t_eval, args.repeat, **adaptive_options(rtol))
        if not b["ok"]:
            log(f"| {nz} | {nz * args.ns} | {ta:.3g}{star} | {sa:.0f}{star} | failed: {b['reason']} | | |")
            continue
        log(f"| {nz} | {nz * args.ns} | {ta:.3g}{star} | {sa:.0f}{star} | {b['wall']:.3g} | "
            f"{b['stats']['steps']} | {ta / b['wall']:.3g}{star} |")
    if extrapolated:
        log("\n(* = extrapolated from a run to t = 2, steps ~ t: the explicit step is nearly "
            "constant in time here)")


def scaling_ns(args, best, rtol):
    log(f"\n## Scaling in ns: {best} (rtol={rtol:.1e}), nz={args.scaling_ns_nz}, t_end={args.t_end:g}; "
        f"fastest of {args.repeat} warm runs\n")
    log("| ns | N | wall s | steps | RHS evals | Jac evals | linear solves |")
    log("|---|---|---|---|---|---|---|")
    pts = []
    for ns in args.ns_list:
        scene = scene_for(args.scaling_ns_nz, ns, args.t_end, args.limiter)
        t_eval = outputs(args.t_end)
        warm_up(scene, best, **adaptive_options(rtol))
        r = timed(scene, best, t_eval, args.repeat, **adaptive_options(rtol))
        if not r["ok"]:
            log(f"| {ns} | {args.scaling_ns_nz * ns} | failed: {r['reason']} | | | | |")
            continue
        st = r["stats"]
        pts.append((ns, r["wall"]))
        log(f"| {ns} | {args.scaling_ns_nz * ns} | {r['wall']:.3g} | {st['steps']} | {st['rhs_evals']} | "
            f"{st['jac_evals']} | {st['linear_solves']} |")
    if len(pts) >= 2:
        x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
        p = float(np.polyfit(x, y, 1)[0])
        tail = float(np.polyfit(x[-3:], y[-3:], 1)[0]) if len(pts) >= 3 else p
        log(f"\nfitted exponent wall ~ ns^p: p = {p:.2f} (all points), {tail:.2f} (largest three)")
        log(f"  {'PASS' if p <= 1.3 else 'FAIL'}: p <= 1.3 (p = {p:.2f})")


def big_task(task):
    quiet()
    import polyseg_mol  # noqa: F401
    from polyseg_mol._jax import jax_modules

    jax_modules()
    scene = scene_for(task["nz"], task["ns"], task["t_end"], task["limiter"])
    base = rss_mb()
    start, last = time.perf_counter(), [0.0]

    def progress(t):  # a line a minute, so a slow run shows how far it got
        now = time.perf_counter() - start
        if now - last[0] >= 60.0:
            last[0] = now
            log(f"    t = {t:.4g} of {task['t_end']:g} after {now:.0f}s")

    r = run_once(scene, task["method"], outputs(task["t_end"]), None, progress=progress,
                 **adaptive_options(task["rtol"]))
    r.pop("phi", None)
    r.pop("options", None)  # holds the progress callback, which does not pickle
    r["rss_peak"], r["rss_base"] = rss_mb(), base
    return r


def big(args, rtol):
    nz, ns = args.big_nz, args.big_ns
    log(f"\n## Big: nz={nz}, ns={ns} (N={nz * ns}), cvode-gmres rtol={rtol:.1e}, t_end={args.t_end:g}, "
        "fresh process\n")
    try:
        r = in_child(big_task, dict(nz=nz, ns=ns, t_end=args.t_end, limiter=args.limiter,
                                    method="cvode-gmres", rtol=rtol), timeout=args.big_timeout)
    except (TimeoutError, RuntimeError) as exc:
        log(f"  FAIL: cvode-gmres did not finish: {exc} (--big-timeout {args.big_timeout:.0f}s)")
        return
    if not r["ok"]:
        log(f"  FAIL: cvode-gmres did not finish: {r['reason']}")
        return
    st = r["stats"]
    log("| N | wall s | compile s | steps | RHS evals | Jac evals | linear solves | peak RSS MB | ΔRSS MB |")
    log("|---|---|---|---|---|---|---|---|---|")
    log(f"| {nz * ns} | {r['wall']:.3g} | {r['compile']:.2f} | {st['steps']} | {st['rhs_evals']} | "
        f"{st['jac_evals']} | {st['linear_solves']} | {r['rss_peak']:.0f} | "
        f"{r['rss_peak'] - r['rss_base']:.0f} |")
    ok = r["rss_peak"] < 2048
    log(f"\n  PASS: finishes\n  {'PASS' if ok else 'FAIL'}: peak RSS < 2 GB ({r['rss_peak']:.0f} MB, "
        "whole process including Python, JAX and XLA)")


def diffrax_vs_cvode(args):
    """``diffrax-kvaerno5`` against ``cvode`` on ``paper-fig2`` with a smooth limiter, rtol 1e-8."""
    options = {"rtol": 1e-8, "atol": 1e-10}
    pair = [("cvode", options), ("diffrax-kvaerno5", options)]
    log(f"\n## diffrax-kvaerno5 vs cvode: paper-fig2, limiter={args.limiter}, rtol=1e-8, atol=1e-10\n")
    out = in_child(paired_task, dict(methods=pair, rounds=args.paired_rounds, builtin="paper-fig2",
                                     limiter=args.limiter), timeout=args.method_timeout)
    line, ratio = paired_line(pair, out, args.paired_rounds)
    log(line)
    log(f"  {'PASS' if ratio <= 5 else 'FAIL'}: diffrax-kvaerno5 within 5x of cvode's wall time "
        f"(compile apart): {ratio:.3g}x")


def git_head():
    import subprocess

    try:
        here = os.path.dirname(os.path.abspath(__file__))
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=here, capture_output=True,
                              text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return head + (" (+ uncommitted changes)" if dirty else "") if head else "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def machine():
    cpu = "unknown"
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    load = os.getloadavg() if hasattr(os, "getloadavg") else ("?",)
    return (f"{platform.node()}: nproc={os.cpu_count()}, CPU {cpu}, Python {platform.python_version()}, "
            f"load average at start {load[0]:.2f}")


def parse(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--nz", type=int, default=200)
    ap.add_argument("--ns", type=int, default=40)
    ap.add_argument("--t-end", type=float, default=25.0)
    ap.add_argument("--limiter", default="vanalbada",
                    help="limiter of the scene (default vanalbada: smooth, as Newton needs)")
    ap.add_argument("--methods", default=",".join(DEFAULT_METHODS),
                    help="comma-separated methods of the main study")
    ap.add_argument("--target", type=float, default=1e-5, help="max |phi - ref| to reach")
    ap.add_argument("--backend", default="jax", choices=("auto", "numpy", "jax"),
                    help="backend option of cvode and cvode-gmres (default jax)")
    ap.add_argument("--ref-method", default="cvode-sparse")
    ap.add_argument("--check-method", default="cvode")
    ap.add_argument("--ref-rtol", type=float, default=1e-11)
    ap.add_argument("--tvd-budget", type=float, default=150.0,
                    help="seconds an explicit run may be predicted to take before it is extrapolated")
    ap.add_argument("--anchor-budget", type=float, default=150.0,
                    help="--tvd-budget for the anchor tvd-jax (about 450 lets it run at the target cfl "
                         "on the default scene: ~7 min on 2 busy cores)")
    ap.add_argument("--paired-rounds", type=int, default=5,
                    help="alternating warm runs of the best method and scipy-bdf in one process")
    ap.add_argument("--repeat", type=int, default=3,
                    help=f"adaptive runs under {REPEAT_BELOW:g}s at the chosen setting: fastest of this many")
    ap.add_argument("--search-budget", type=float, default=240.0,
                    help="seconds of solves after which a tolerance search stops")
    ap.add_argument("--method-timeout", type=float, default=1200.0,
                    help="seconds after which one method's process in the main study is stopped")
    ap.add_argument("--cache-dir", default=os.path.join(tempfile.gettempdir(), "polyseg_bench"))
    ap.add_argument("--main", action="store_true", help="run the main study")
    ap.add_argument("--scaling-nz", action="store_true")
    ap.add_argument("--scaling-ns", action="store_true")
    ap.add_argument("--big", action="store_true")
    ap.add_argument("--diffrax", action="store_true", help="diffrax-kvaerno5 vs cvode on paper-fig2")
    ap.add_argument("--best", default=None,
                    help="implicit method of the scaling studies (default: the main study's best, "
                         "else cvode-gmres)")
    ap.add_argument("--rtol", type=float, default=None,
                    help="rtol of the scaling and big studies (default: the best method's from the "
                         "main study, else 1e-5)")
    ap.add_argument("--nz-list", default="100,200,400")
    ap.add_argument("--ns-list", default="10,20,40,80,160")
    ap.add_argument("--scaling-ns-nz", type=int, default=200)
    ap.add_argument("--big-nz", type=int, default=1000)
    ap.add_argument("--big-ns", type=int, default=100)
    ap.add_argument("--big-timeout", type=float, default=600.0,
                    help="seconds after which the --big run is stopped and reported as not finished")
    ap.add_argument("--quick", action="store_true", help="tiny smoke run (< 1 min)")
    args = ap.parse_args(argv)
    os.environ[BACKEND_ENV] = args.backend
    if args.quick:
        args.nz, args.ns, args.t_end = 20, 10, 5.0
        if args.methods == ",".join(DEFAULT_METHODS):
            args.methods = "tvd-jax,cvode-gmres,scipy-bdf"
        args.ref_rtol, args.tvd_budget, args.search_budget = 1e-10, 5.0, 10.0
        args.anchor_budget, args.repeat, args.paired_rounds = 5.0, 1, 2
        args.nz_list, args.ns_list, args.scaling_ns_nz = "20", "5,10", 20
        args.big_nz, args.big_ns = 40, 20
    args.nz_list = [int(x) for x in args.nz_list.split(",")]
    args.ns_list = [int(x) for x in args.ns_list.split(",")]
    if not (args.main or args.scaling_nz or args.scaling_ns or args.big or args.diffrax):
        args.main = args.scaling_nz = args.scaling_ns = args.big = args.diffrax = True
    return args


def main(argv=None):
    args = parse(argv)
    quiet()
    from polyseg_mol._jax import jax_modules

    jax_modules()
    log(f"# bench_integrators  {time.strftime('%Y-%m-%d %H:%M')}\n\nmachine: {machine()}\n"
        f"command: python {' '.join(sys.argv)}\ncommit: {git_head()}")
    start = time.perf_counter()
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    best, rtol = None, None
    if args.main:
        _, found = main_study(args, methods)
        if found is not None and not is_explicit(found[0]):
            best, rtol = found
    best = args.best or best or "cvode-gmres"
    rtol = args.rtol or rtol or 1e-5
    if args.scaling_nz:
        scaling_nz(args, best, rtol)
    if args.scaling_ns:
        scaling_ns(args, best, rtol)
    if args.big:
        big(args, rtol)
    if args.diffrax:
        diffrax_vs_cvode(args)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    log(f"\ntotal bench time {time.perf_counter() - start:.0f}s; load average at end {load:.2f}")


if __name__ == "__main__":
    main()
