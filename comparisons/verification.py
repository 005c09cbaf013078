"""Observed orders against the exact references of :mod:`polyseg_mol.exact`.

Five studies, each an error table with the observed order between
consecutive grids, ``log2(e(h) / e(h/2))``:

1. ``bimixture``: uniform-shear bimixture (s = 0.5, 1; Phi_a = 0.4; C = 1;
   D = 0.05), run with ``cvode`` (rtol 1e-10) until the steady criterion
   falls to 1e-11; max error of ``Phi_a`` against the exact steady state.
2. ``paper``: the paper's Fig. 2 scene, run with ``cvode`` (rtol 1e-10) to
   the steady criterion 1e-10; max error of ``sbar`` against the exact
   steady state, for superbee, van Albada and upwind.
3. ``riemann``: fines over coarse grains under uniform shear, D = 0, superbee,
   ``tvd-ssprk3``; L1 error at t = 0.4 against the exact Riemann solution.
4. ``mms-space``: manufactured solution ``drift`` (bins on [0.5, 1], ns = 3,
   C = 0.5, D = 0.02, Bagnold shear) with ``cvode`` (rtol 1e-11) to t = 0.5;
   L1 error for every limiter.
5. ``mms-time``: manufactured solution ``breathing`` (uniform in z, so the
   error is the time-stepping error alone) to t = 1 at cfl 0.4, 0.2, 0.1,
   0.05 for tvd, tvd-ssprk2, tvd-ssprk3.

Two more print the README's reference numbers:

6. ``fig4-dt``: segregation times of Fig. 4 cases with the default ``tvd``
   (cfl 0.4) against ``cvode`` at rtol 1e-10 (converged in time), on nz = 20
   and 100, and what ``flux = "paper"`` reaches (largest partition error,
   smallest criterion).
7. ``fig2-steady``: the paper-fig2 scene's ``sbar`` at t = 25 and at its
   steady state (cvode to criterion 1e-10) against the exact steady state.
8. ``paper-self``: study 2 for van Albada and upwind as
   :func:`polyseg_mol.convergence` runs it, against the exact steady state
   and by self-convergence (Richardson), side by side.

    python comparisons/verification.py [--only bimixture,paper,...]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import polyseg_mol as pm
from polyseg_mol import exact

STUDIES = ("bimixture", "paper", "riemann", "mms-space", "mms-time", "fig4-dt", "fig2-steady", "paper-self")


def table(title, levels, errors, label="nz"):
    errors = np.asarray(errors, dtype=float)
    print(f"\n{title}")
    print(f"{label:>8} {'error':>12} {'order':>7}")
    for k, (level, e) in enumerate(zip(levels, errors, strict=True)):
        order = "" if k == 0 else f"{np.log2(errors[k - 1] / e):7.2f}"
        print(f"{level:>8} {e:12.3e} {order}")


def to_steady(scene, tol, rtol):
    result = pm.solve(scene, "cvode", rtol=rtol, atol=rtol * 1e-2, steady_tol=tol, t_eval=[0.0])
    if result.t_steady is None:
        raise RuntimeError(f"{scene.name}: steady criterion {tol} not reached by t_end = {scene.t_end}")
    return result


def bimixture():
    base = pm.Scene(name="bimixture", sizes=(0.5, 1.0), mixture="fractions", fractions=(0.4, 0.6), C=1.0,
                    D=0.05, shear="uniform", t_end=500.0)
    steady = exact.steady_state(base)
    levels = (25, 50, 100, 200)
    errors = []
    for nz in levels:
        result = to_steady(base.replace(nz=nz), 1e-11, 1e-10)
        errors.append(np.max(np.abs(result.phi[-1, :, 0] - steady.cell_averages(nz)[:, 0])))
    table("1. uniform-shear bimixture, steady Phi_a, cvode rtol 1e-10, superbee: max error", levels, errors)


def paper():
    base = pm.Scene.builtin("paper-fig2").replace(t_end=5000.0, outputs=None)
    steady = exact.steady_state(base)
    levels = (20, 40, 80, 160, 320)
    for limiter in ("superbee", "vanalbada", "upwind"):
        errors = []
        for nz in levels:
            result = to_steady(base.replace(nz=nz, limiter=limiter), 1e-10, 1e-10)
            sbar_exact = steady.cell_averages(nz) @ (result.weights * result.s)
            errors.append(np.max(np.abs(result.sbar[-1] - sbar_exact)))
        table(f"2. paper-fig2 steady sbar, cvode rtol 1e-10, {limiter}: max error", levels, errors)


def riemann():
    layers = [{"top": 0.5, "fractions": [0.0, 1.0]}, {"top": 1.0, "fractions": [1.0, 0.0]}]
    base = pm.Scene(name="riemann", sizes=(0.5, 1.0), mixture="layered", layers=layers, C=1.0, D=0.0,
                    shear="uniform", t_end=0.4, outputs=[0.0, 0.4])
    reference = exact.riemann(base)
    levels = (50, 100, 200, 400, 800)
    errors = [exact.error(reference, pm.solve(base.replace(nz=nz), "tvd-ssprk3"), times=[0.4]).l1
              for nz in levels]
    print(f"\n(valid until t = {reference.valid_until:g}; waves at speeds {[float(w) for w in reference.waves]})")
    table("3. Riemann problem, fines over coarse, superbee, tvd-ssprk3: L1 error at t = 0.4", levels, errors)


def mms_space():
    levels = (16, 32, 64, 128)
    for limiter in pm.LIMITERS:
        base = pm.Scene(name="mms", s_min=0.5, s_max=1.0, ns=3, C=0.5, D=0.02, manufactured="drift",
                        t_end=0.5, outputs=[0.0, 0.5], limiter=limiter)
        reference = exact.manufactured(base)
        errors = [exact.error(reference, pm.solve(base.replace(nz=nz), "cvode", rtol=1e-11, atol=1e-13)).l1
                  for nz in levels]
        table(f"4. manufactured 'drift', cvode rtol 1e-11, {limiter}: L1 error", levels, errors)


def mms_time():
    base = pm.Scene(name="mms-time", s_min=0.5, s_max=1.0, ns=3, C=0.5, D=0.02, manufactured="breathing",
                    nz=10, t_end=1.0, outputs=[0.0, 1.0])
    reference = exact.manufactured(base)
    levels = (0.4, 0.2, 0.1, 0.05)
    for method in ("tvd", "tvd-ssprk2", "tvd-ssprk3"):
        errors = [exact.error(reference, pm.solve(base, method, cfl=cfl)).max for cfl in levels]
        table(f"5. manufactured 'breathing', {method}: max error at t = 1", levels, errors, label="cfl")


def fig4_dt():
    import warnings

    cases = [("fig4a", {"sizes": (0.3, 1.0)}), ("fig4a", {"sizes": (0.9, 1.0)}),
             ("fig4b", {"fractions": (0.15, 0.85)}), ("fig4b", {"fractions": (0.2, 0.8)}),
             ("fig4b", {"fractions": (0.5, 0.5)})]
    print("\n6. Fig. 4 segregation times: tvd (cfl 0.4) against cvode rtol 1e-10")
    print(f"{'case':>26} {'nz':>4} {'tvd':>8} {'cvode':>8} {'tvd error':>10}")
    for name, change in cases:
        for nz in (20, 100):
            scene = pm.Scene.builtin(name).replace(nz=nz, **change)
            t_tvd = pm.segregation_time(scene)
            t_cvode = pm.segregation_time(scene, method="cvode", rtol=1e-10, atol=1e-12)
            label = f"{name} {list(change.values())[0]}"
            print(f"{label:>26} {nz:4d} {t_tvd:8.4f} {t_cvode:8.4f} {(t_tvd - t_cvode) / t_cvode:10.2%}")
    print("\n   flux = 'paper' (tvd): largest partition error by t_end, smallest criterion")
    for name, change in cases:
        scene = pm.Scene.builtin(name).replace(flux="paper", **change)
        result = pm.solve(scene, "tvd")
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            t = pm.segregation_time(scene)
        message = str(caught[0].message).split("; ")[1] if caught else f"t_s = {t:.4f}"
        print(f"{name} {list(change.values())[0]}: partition error {result.partition_error.max():.3f}; {message}")


def fig2_steady():
    scene = pm.Scene.builtin("paper-fig2")
    steady = exact.steady_state(scene)
    at25 = pm.solve(scene, "tvd")
    late = to_steady(scene.replace(t_end=5000.0, outputs=None), 1e-10, 1e-10)
    sbar_exact = steady.cell_averages(scene.nz) @ (at25.weights * at25.s)
    print("\n7. paper-fig2 (nz = 20) sbar against the exact steady state")
    print(f"   criterion at t = 25: {at25.steady_criterion[-1]:.3e}")
    print(f"   max |sbar(t = 25, tvd) - exact steady| = {np.max(np.abs(at25.sbar[-1] - sbar_exact)):.3e}")
    print(f"   steady run (cvode, criterion 1e-10 at t = {late.t_steady:.1f}): "
          f"max |sbar - exact steady| = {np.max(np.abs(late.sbar[-1] - sbar_exact)):.3e}")
    print(f"   exact steady sbar at the base and surface cells: {sbar_exact[0]:.4f}, {sbar_exact[-1]:.4f}; "
          f"t = 25: {at25.sbar[-1, 0]:.4f}, {at25.sbar[-1, -1]:.4f}")


def paper_self():
    base = pm.Scene.builtin("paper-fig2").replace(t_end=5000.0, outputs=None)
    options = dict(method="cvode", quantity="sbar", norm="max", rtol=1e-10, atol=1e-12, steady_tol=1e-10,
                   workers=2)
    print("\n8. paper-fig2 steady sbar, nz = 20 ... 320: orders against the exact state and by self-convergence")
    for limiter in ("vanalbada", "upwind"):
        scene = base.replace(limiter=limiter)
        levels = {"nz": [20, 40, 80, 160, 320]}
        against = pm.convergence(scene, levels, reference=exact.steady_state(scene), **options)
        self_conv = pm.convergence(scene, levels, **options)
        print(f"   {limiter}: exact {against.table['order'].round(3).tolist()}; "
              f"self {self_conv.table['order'].round(3).tolist()}")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", default=",".join(STUDIES), help=f"comma-separated subset of {STUDIES}")
    args = parser.parse_args(argv)
    for name in args.only.split(","):
        if name not in STUDIES:
            parser.error(f"--only: unknown study {name!r}; choose from {', '.join(STUDIES)}")
        start = time.perf_counter()
        globals()[name.replace("-", "_")]()
        print(f"({name}: {time.perf_counter() - start:.1f} s)")


if __name__ == "__main__":
    main()
