"""Reproduce Fig. 4 of Marks, Rognon & Einav (2012): segregation time of bimixtures.

The segregation time t_s is the first time at which the paper's criterion
``int int |dphi/dt| dz ds <= 0.01`` holds (section 4.3, D = 0), computed with
:func:`polyseg_mol.segregation_time` and the paper's explicit TVD scheme
(``method="tvd"``, SuperBee limiter, the package's default consistent flux).

(a) t_s against the small size s_a (s_b = 1, Phi_a = 0.5): built-in ``fig4a``
    with ``scene.replace(sizes=(s_a, 1.0))``; a hyperbolic trend
    ``t_s = A / (1 - s_a) + B`` is fitted by least squares.
(b) t_s against the small-grain fraction Phi_a (s_a = 0.5, s_b = 1): built-in
    ``fig4b`` with ``scene.replace(fractions=(Phi_a, 1 - Phi_a))``.

The criterion is grid dependent, so every curve is computed on the paper's
grid nz = 20 and on nz = 100, each panel as one :func:`polyseg_mol.sweep`
over the grids and the swept values (a worker process per core).  When a run does not meet the criterion by the
built-in t_end, t_end is doubled (up to 8 times) and the run repeated; the
table reports the t_end each point needed.

Writes ``fig4_bidisperse.png`` and ``fig4_bidisperse.csv`` to ``--out-dir`` and
prints the table and the location of the maximum of t_s(Phi_a).

    python comparisons/fig4_bidisperse.py [--out-dir comparisons/figures]
"""

from __future__ import annotations

import argparse
import csv
import math
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import polyseg_mol as pm  # noqa: E402

METHOD = "tvd"
TOL = 0.01
GRIDS = (20, 100)
S_A = np.round(np.arange(0.30, 0.9001, 0.05), 4)
PHI_A = np.round(np.arange(0.05, 0.9501, 0.025), 4)


def seg_time(scene):
    """Segregation time of ``scene``; raise t_end (doubling) until the criterion is met."""
    t_end = scene.t_end
    for _ in range(8):
        ts = pm.segregation_time(scene.replace(t_end=t_end), TOL, method=METHOD)
        if math.isfinite(ts):
            return ts, t_end
        t_end *= 2.0
    return math.nan, t_end


def sweep(base, key, values, pair):
    """Segregation times over ``GRIDS`` x ``values`` as one :func:`polyseg_mol.sweep` (a worker per
    core); a point that misses the criterion by ``t_end`` is run again with ``t_end`` doubled."""
    ds = pm.sweep(base, {"grid.nz": list(GRIDS), key: [pair(float(v)) for v in values]},
                  outputs=["segregation_time"], method=METHOD)
    rows = []
    for i, nz in enumerate(GRIDS):
        for j, v in enumerate(values):
            ts, t_end = float(ds.segregation_time.values[i, j]), base.t_end
            if not math.isfinite(ts):
                ts, t_end = seg_time(base.override({"grid.nz": nz, key: pair(float(v))}))
            rows.append((nz, float(v), ts, t_end))
    return rows


def hyperbola_fit(s_a, ts):
    """Least-squares ``ts = A / (1 - s_a) + B``; returns A, B and R^2."""
    x = 1.0 / (1.0 - np.asarray(s_a))
    M = np.column_stack([x, np.ones_like(x)])
    (A, B), *_ = np.linalg.lstsq(M, ts, rcond=None)
    fit = M @ (A, B)
    r2 = 1.0 - np.sum((ts - fit) ** 2) / np.sum((ts - np.mean(ts)) ** 2)
    return A, B, r2


def maximum(x, y):
    """Sampled argmax and the vertex of the parabola through it and its neighbours."""
    k = int(np.nanargmax(y))
    if 0 < k < len(x) - 1:
        c = np.polyfit(x[k - 1:k + 2], y[k - 1:k + 2], 2)
        xv = -c[1] / (2 * c[0])
        return x[k], y[k], xv, np.polyval(c, xv)
    return x[k], y[k], x[k], y[k]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out-dir", type=Path, default=Path("comparisons/figures"),
                    help="folder for fig4_bidisperse.png and .csv (default comparisons/figures)")
    args = ap.parse_args(argv)
    args.out_dir.mkdir(parents=True, exist_ok=True)

    sa_scene = pm.Scene.builtin("fig4a")
    pa_scene = pm.Scene.builtin("fig4b")
    start = time.perf_counter()
    rows_a = sweep(sa_scene, "sizes.values", S_A, lambda v: [v, 1.0])
    rows_b = sweep(pa_scene, "mixture.fractions", PHI_A, lambda v: [v, 1.0 - v])
    elapsed = time.perf_counter() - start

    print(f"segregation time t_s: first t with int int |dphi/dt| dz ds <= {TOL} (D = {sa_scene.D:g}, "
          f"C = {sa_scene.C:g}); method {METHOD!r}, limiter {sa_scene.limiter!r}, flux {sa_scene.flux!r}")
    print(f"built-in t_end: fig4a {sa_scene.t_end:g}, fig4b {pa_scene.t_end:g}")
    print()

    def table(title, name, rows):
        print(title)
        print(f"  {name:>6} " + " ".join(f"{'t_s nz=' + str(nz):>11} {'t_end':>6}" for nz in GRIDS))
        values = sorted({v for _, v, _, _ in rows})
        for v in values:
            cells = []
            for nz in GRIDS:
                (ts, t_end), = [(r[2], r[3]) for r in rows if r[0] == nz and r[1] == v]
                cells.append(f"{ts:>11.4f} {t_end:>6g}")
            print(f"  {v:>6.3f} " + " ".join(cells))
        print()

    table("(a) s_b = 1, Phi_a = 0.5", "s_a", rows_a)
    table("(b) s_a = 0.5, s_b = 1", "Phi_a", rows_b)

    all_rows = rows_a + rows_b
    n_raised = sum(1 for r in all_rows if r[3] > sa_scene.t_end)
    n_nan = sum(1 for r in all_rows if not math.isfinite(r[2]))
    print(f"runs needing t_end above the built-in value: {n_raised}; "
          f"runs never meeting the criterion: {n_nan}")
    print()

    fig, (ax_a, ax_b) = plt.subplots(1, 2, figsize=(12, 4.8), layout="constrained")
    colors = {20: "k", 100: "C0"}
    markers = {20: "o", 100: "s"}
    print("(a) hyperbolic fit t_s = A / (1 - s_a) + B:")
    for nz in GRIDS:
        x = np.array([r[1] for r in rows_a if r[0] == nz])
        y = np.array([r[2] for r in rows_a if r[0] == nz])
        A, B, r2 = hyperbola_fit(x, y)
        print(f"  nz = {nz:>3}: A = {A:.4f}, B = {B:.4f}, R^2 = {r2:.5f}")
        xf = np.linspace(x.min(), x.max(), 200)
        ax_a.plot(x, y, markers[nz], color=colors[nz], mfc="none", label=f"nz = {nz} (dz = {1 / nz:g})")
        ax_a.plot(xf, A / (1 - xf) + B, "-", color=colors[nz], lw=1,
                  label=f"nz = {nz}: fit {A:.3f}/(1 - s_a) {B:+.3f}")
    print()
    print("(b) maximum of t_s(Phi_a):")
    for nz in GRIDS:
        x = np.array([r[1] for r in rows_b if r[0] == nz])
        y = np.array([r[2] for r in rows_b if r[0] == nz])
        xs, ys, xv, yv = maximum(x, y)
        coarse = np.isclose(np.round(x / 0.05) * 0.05, x)
        xc, yc, xcv, ycv = maximum(x[coarse], y[coarse])
        print(f"  nz = {nz:>3}, all {x.size} samples (step 0.025): largest t_s = {ys:.4f} at "
              f"Phi_a = {xs:.3f}; parabolic vertex Phi_a = {xv:.3f} (t_s = {yv:.4f})")
        print(f"  nz = {nz:>3}, {coarse.sum()} samples at multiples of 0.05: largest t_s = {yc:.4f} at "
              f"Phi_a = {xc:.3f}; parabolic vertex Phi_a = {xcv:.3f} (t_s = {ycv:.4f})")
        ax_b.plot(x, y, "-" + markers[nz], color=colors[nz], mfc="none", ms=4, lw=1,
                  label=f"nz = {nz} (dz = {1 / nz:g}): largest $t_s$ at $\\Phi_a$ = {xs:.3f}")
        ax_b.axvline(xs, color=colors[nz], ls=":", lw=0.8)
    ax_b.axvline(0.2, color="C3", ls="--", lw=0.8, label=r"paper: max near $\Phi_a \approx 0.2$")
    print("  paper (Fig. 4b): maximum near Phi_a = 0.2")
    print("  (on nz = 20 the step-0.025 samples zig-zag with period dz = 0.05 in Phi_a)")
    print()
    print("grid dependence |t_s(nz=20) - t_s(nz=100)| / t_s(nz=100):")
    for label, name, rows in (("(a)", "s_a", rows_a), ("(b)", "Phi_a", rows_b)):
        coarse = {v: ts for nz, v, ts, _ in rows if nz == GRIDS[0]}
        fine = {v: ts for nz, v, ts, _ in rows if nz == GRIDS[-1]}
        rel = {v: abs(coarse[v] - fine[v]) / fine[v] for v in fine}
        lo, hi = min(rel, key=rel.get), max(rel, key=rel.get)
        print(f"  {label}: {100 * rel[lo]:.1f} % ({name} = {lo:g}) to "
              f"{100 * rel[hi]:.1f} % ({name} = {hi:g})")

    ax_a.set_xlabel("small grainsize $s_a$")
    ax_a.set_ylabel("segregation time $t_s$")
    ax_a.set_title(r"(a) $s_b = 1$, $\Phi_a = 0.5$, C = 1, D = 0", fontsize=10)
    ax_a.legend(fontsize=8)
    ax_b.set_xlabel(r"small-grain fraction $\Phi_a$")
    ax_b.set_ylabel("segregation time $t_s$")
    ax_b.set_title(r"(b) $s_a = 0.5$, $s_b = 1$, C = 1, D = 0", fontsize=10)
    ax_b.legend(fontsize=8)
    fig.suptitle(f"Marks, Rognon & Einav (2012) Fig. 4: $t_s$ = first t with "
                 f"$\\int\\int|\\partial\\phi/\\partial t|\\,dz\\,ds \\leq {TOL}$; method '{METHOD}', "
                 f"limiter '{sa_scene.limiter}', grids nz = {' and '.join(map(str, GRIDS))}", fontsize=10)
    png = args.out_dir / "fig4_bidisperse.png"
    fig.savefig(png, dpi=110)
    plt.close(fig)

    csv_path = args.out_dir / "fig4_bidisperse.csv"
    with open(csv_path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["panel", "nz", "s_a", "s_b", "Phi_a", "t_s", "t_end", "method", "tol"])
        for nz, v, ts, t_end in rows_a:
            w.writerow(["a", nz, f"{v:g}", "1", "0.5", f"{ts:.6g}", f"{t_end:g}", METHOD, TOL])
        for nz, v, ts, t_end in rows_b:
            w.writerow(["b", nz, "0.5", "1", f"{v:g}", f"{ts:.6g}", f"{t_end:g}", METHOD, TOL])
    print()
    print(f"{len(all_rows)} segregation-time runs in {elapsed:.1f} s")
    print(f"wrote {png} and {csv_path}")


if __name__ == "__main__":
    main()
