"""Measure what ``solve(scene, error=...)`` predicts from: each method's global error against its setting,
its steps and its cost per step and unknown.

Adaptive methods run over a ladder of ``rtol`` (``atol = 1e-3 rtol``, as the work-precision study uses),
explicit ones over ``cfl``, on one scene; the error is the largest max-norm ``|phi - ref|`` over the outputs
against ``cvode-sparse`` at rtol 1e-11, atol 1e-14 on the same grid.  The adaptive methods' error and steps
are measured again on other scenes (``curves``: the refined paper grid and a bidisperse scene without
diffusion), so that the prediction can take a central curve and its scatter over scenes.
The cost per step is measured again on a smaller and a larger grid (``scaling``), and each method's
compilation in a fresh process (its ``compile_times`` less the imports, with the package's disk caches as they
are) on the ladder's grid and the larger one (``first_use``).  The output is the Python literal
pasted as ``MEASURED`` into ``polyseg_mol/accuracy/_knowledge.py``::

    python comparisons/accuracy_knowledge.py            # about 9 minutes on 2 cores
"""

from __future__ import annotations

import argparse
import json
import pprint
import subprocess
import sys

import numpy as np

import polyseg_mol as pm
from polyseg_mol._run import run
from polyseg_mol.model._model import model_and_initial_state
from polyseg_mol.model._norms import largest_norm

ADAPTIVE = ("cvode-gmres", "cvode-sparse", "cvode", "scipy-bdf")
EXPLICIT = ("tvd", "tvd-ssprk2", "tvd-ssprk3")
RTOLS = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9)
CFLS = (1.0, 0.5, 0.25)
SCENE = {"nz": 50, "ns": 20, "limiter": "vanalbada"}
#: The smaller and larger grids (and the shorter run) the cost per step is measured on again, for its growth
SCALING = {"grids": ((20, 2), (200, 40)), "t_end": 1.0, "rtol": 1e-5, "cfl": 1.0}
#: The other scenes the adaptive methods' curves are measured on: (builtin, overrides, t_end, methods).
#: scipy-bdf is left out on the refined grid, where its step costs most (it is never the cheapest there).
CURVES = {
    "paper-fig2 nz=200 ns=40 vanalbada, t in [0, 25]":
        ("paper-fig2", {"grid.nz": 200, "sizes.ns": 40, "numerics.limiter": "vanalbada"}, None, ADAPTIVE[:3]),
    "fig4b nz=40, t in [0, 4]": ("fig4b", {"grid.nz": 40}, 4.0, ADAPTIVE),
}


def scene(nz=SCENE["nz"], ns=SCENE["ns"]):
    return pm.Scene.builtin("paper-fig2").override({"grid.nz": nz, "sizes.ns": ns,
                                                    "numerics.limiter": SCENE["limiter"]})


FIRST_USE = """
import json, polyseg_mol as pm
s = pm.Scene.builtin("paper-fig2").override({{"grid.nz": {nz}, "sizes.ns": {ns},
                                              "numerics.limiter": "vanalbada"}}).replace(t_end=0.05)
r = pm.solve(s, {method!r})
print(json.dumps(r.compile_times))
"""


def first_use(method, nz, ns) -> float:
    """Seconds of compilation (imports apart) of the method's first run in a fresh process, on the grid."""
    out = subprocess.run([sys.executable, "-c", FIRST_USE.format(nz=nz, ns=ns, method=method)],
                         capture_output=True, text=True, check=True).stdout
    times = json.loads(out.strip().splitlines()[-1])
    return round(sum(v for k, v in times.items() if not k.startswith("import ")), 3)


def scaling() -> dict:
    """Each method's wall time per step on a smaller and a larger grid (one run each after a first use)."""
    out = {"scene": f"paper-fig2, limiter {SCENE['limiter']}, t in [0, {SCALING['t_end']:g}]",
           "grids": [list(g) for g in SCALING["grids"]], "unknowns": [nz * ns for nz, ns in SCALING["grids"]],
           "wall_per_step": {m: [] for m in (*ADAPTIVE, *EXPLICIT)}}
    for nz, ns in SCALING["grids"]:
        s = scene(nz, ns).replace(t_end=SCALING["t_end"])
        for m in (*ADAPTIVE, *EXPLICIT):
            adaptive = m in ADAPTIVE
            tol = (SCALING["rtol"], 1e-3 * SCALING["rtol"]) if adaptive else (None, None)
            args = (s, m, None, *tol, None, None, {} if adaptive else {"cfl": SCALING["cfl"]})
            run(*args)  # first use: compilation, caches
            r = run(*args)
            out["wall_per_step"][m].append(float(f"{r.stats['wall_time'] / r.stats['steps']:.3g}"))
    return out


def first_uses() -> dict:
    """Each method's compilation in a fresh process, on the ladder's grid and on the larger one."""
    grids = ((SCENE["nz"], SCENE["ns"]), SCALING["grids"][-1])
    return {m: {nz * ns: first_use(m, nz, ns) for nz, ns in grids} for m in (*ADAPTIVE, *EXPLICIT)}


def error(result, reference, weights) -> float:
    return largest_norm(result.phi - reference.phi, weights, 1.0 / result.scene.nz, "max")


def rates(s) -> tuple:
    """The explicit step rate ``max|v|/dz + 2D/dz^2`` of the initial state and of the separated mixture."""
    model, phi0 = model_and_initial_state(s)
    _, rate = model.tendency_and_rate(phi0.reshape(model.nz, model.ns), np)
    return float(rate), float(model.separated_rate())


def measure(method, setting, values, s, reference, weights) -> dict:
    rows = {setting: [], "error": [], "steps": [], "wall_per_step_unknown": []}
    unknowns = s.nz * s.n_sizes
    for value in values:
        options = {"cfl": value} if setting == "cfl" else {}
        rtol, atol = (value, 1e-3 * value) if setting == "rtol" else (None, None)
        r = run(s, method, None, rtol, atol, None, None, options)
        rows[setting].append(value)
        rows["error"].append(float(f"{error(r, reference, weights):.3g}"))
        rows["steps"].append(int(r.stats["steps"]))
        rows["wall_per_step_unknown"].append(float(f"{r.stats['wall_time'] / r.stats['steps'] / unknowns:.3g}"))
    return rows


def curves() -> dict:
    """The adaptive methods' error and steps over the ladder on each scene of :data:`CURVES`."""
    from polyseg_mol.model._mixture import size_classes

    out = {}
    for label, (name, overrides, t_end, methods) in CURVES.items():
        s = pm.Scene.builtin(name).override(overrides)
        s = s if t_end is None else s.replace(t_end=t_end)
        reference = run(s, "cvode-sparse", None, 1e-11, 1e-14, None, None, {})
        weights = size_classes(s).w
        out[label] = {"unknowns": s.nz * s.n_sizes,
                      **{m: measure(m, "rtol", RTOLS, s, reference, weights) for m in methods}}
    return out


def main():
    argparse.ArgumentParser(description=__doc__.split("\n\n")[0]).parse_args()
    s = scene()
    from polyseg_mol.model._mixture import size_classes

    weights = size_classes(s).w
    reference = run(s, "cvode-sparse", None, 1e-11, 1e-14, None, None, {})
    rate0, separated = rates(s)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    measured = {"command": "python comparisons/accuracy_knowledge.py", "commit": commit,
                "scene": f"paper-fig2, nz = {s.nz}, ns = {s.n_sizes}, limiter {SCENE['limiter']}, "
                         f"t in [0, {s.t_end:g}]",
                "unknowns": s.nz * s.n_sizes, "t_end": float(s.t_end),
                "rate": float(f"{rate0:.4g}"), "separated_rate": float(f"{separated:.4g}"),
                "adaptive": {}, "explicit": {}}
    for m in ADAPTIVE:
        measured["adaptive"][m] = measure(m, "rtol", RTOLS, s, reference, weights)
    for m in EXPLICIT:
        measured["explicit"][m] = measure(m, "cfl", CFLS, s, reference, weights)
    measured["curves"] = curves()
    measured["scaling"] = scaling()
    measured["first_use"] = first_uses()
    print("MEASURED = ", end="")
    pprint.pprint(measured, width=118, sort_dicts=False, compact=True)


if __name__ == "__main__":
    main()
