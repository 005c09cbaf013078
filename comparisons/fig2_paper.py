"""Reproduce Fig. 2(b) and Fig. 3(b) of Marks, Rognon & Einav (2012).

The built-in scene ``paper-fig2`` (s uniform by volume on [0.5, 1],
ds = dz = 0.05, C = 0.2, D = 0.007) is solved with the paper's explicit TVD
scheme (``method="tvd"``, forward Euler on the SuperBee-limited flux) on a dense
set of output times joined with the paper's times 0, 2, 5, 25.

The figure shows

* the spatiotemporal map of the mean grainsize sbar(z, t) (Fig. 2b, top);
* phi(s) averaged over the cells of the top, middle and bottom thirds of the
  depth at t = 0 (dashed), 2 (dash-dotted), 5 (dotted), 25 (solid) (Fig. 2b);
* the shear rate and downslope velocity at t = 0 (dashed) and 25 (solid)
  (Fig. 3b), in units of the rheology prefactor K, which the scene leaves
  unset;
* the partition-of-unity error ``max_z |sum_j phi_j ds - 1|`` of the default
  (consistent) face flux and of the paper's per-size flux.

Writes ``fig2_paper.png`` and ``fig2_paper.csv`` (columns t, z, s, phi, sbar at
the four paper times) to ``--out-dir`` and prints the grid, the partition
errors and the mass errors.

    python comparisons/fig2_paper.py [--out-dir comparisons/figures]
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import polyseg_mol as pm  # noqa: E402

PAPER_TIMES = (0.0, 2.0, 5.0, 25.0)
STYLES = {0.0: "--", 2.0: "-.", 5.0: ":", 25.0: "-"}
METHOD = "tvd"
N_DENSE = 251  # dense output times for the sbar(z, t) map (every 0.1)


def thirds(z):
    """Cell indices of the bottom, middle and top thirds of the depth (by cell centre)."""
    edges = (0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0 + 1e-12)
    return {name: np.nonzero((z >= lo) & (z < hi))[0]
            for name, lo, hi in zip(("bottom", "middle", "top"), edges[:-1], edges[1:], strict=True)}


def time_index(result, t):
    k = int(np.argmin(np.abs(result.t - t)))
    assert abs(result.t[k] - t) < 1e-12, f"time {t} missing from the output"
    return k


def write_csv(path, result):
    sbar = result.sbar
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t", "z", "s", "phi", "sbar"])
        for t in PAPER_TIMES:
            k = time_index(result, t)
            for i, z in enumerate(result.z):
                for j, s in enumerate(result.s):
                    w.writerow([f"{t:g}", f"{z:.6g}", f"{s:.6g}", f"{result.phi[k, i, j]:.10g}",
                                f"{sbar[k, i]:.10g}"])


def make_figure(path, res, res_paper, scene):
    z, s, t = res.z, res.s, res.t
    nz, ns = z.size, s.size
    dz = 1.0 / nz
    z_faces = np.linspace(0.0, 1.0, nz + 1)
    t_faces = np.concatenate([[t[0]], 0.5 * (t[1:] + t[:-1]), [t[-1]]])
    grid_label = (f"nz = {nz} (dz = {dz:g}), ns = {ns} bins on [{scene.s_min:g}, {scene.s_max:g}] "
                  f"(ds = {res.weights[0]:g}), C = {scene.C:g}, D = {scene.D:g}, "
                  f"method '{res.method}', limiter '{scene.limiter}', flux '{scene.flux}'")

    fig = plt.figure(figsize=(12, 12), layout="constrained")
    gs = fig.add_gridspec(4, 2, width_ratios=(1.5, 1.0))
    fig.suptitle("Marks, Rognon & Einav (2012) Fig. 2(b) and Fig. 3(b), scene 'paper-fig2'\n"
                 + grid_label, fontsize=10)

    # sbar(z, t) map
    ax = fig.add_subplot(gs[0, 0])
    pc = ax.pcolormesh(t_faces, z_faces, res.sbar.T, cmap="viridis", shading="flat")
    fig.colorbar(pc, ax=ax, label=r"$\bar{s}$")
    for ref in (1 / 3, 2 / 3):
        ax.axhline(ref, color="w", lw=0.6, ls=":")
    ax.set_xlabel("t")
    ax.set_ylabel("z")
    ax.set_title(r"mean grainsize $\bar{s}(z, t)$")

    # phi(s) per third
    parts = thirds(z)
    phi_max = 0.0
    axes_phi = []
    for row, name in enumerate(("top", "middle", "bottom"), start=1):
        ax = fig.add_subplot(gs[row, 0])
        idx = parts[name]
        for tt in PAPER_TIMES:
            k = time_index(res, tt)
            prof = res.phi[k, idx].mean(axis=0)
            phi_max = max(phi_max, prof.max())
            ax.plot(s, prof, STYLES[tt], color="k", lw=1.4, label=f"t = {tt:g}")
        lo, hi = z_faces[idx[0]], z_faces[idx[-1] + 1]
        ax.set_title(f"{name} third: cells {idx[0]}..{idx[-1]} (z in [{lo:.2f}, {hi:.2f}])", fontsize=10)
        ax.set_ylabel(r"$\phi(s)$")
        ax.set_xlim(scene.s_min, scene.s_max)
        axes_phi.append(ax)
    for ax in axes_phi:
        ax.set_ylim(0.0, 1.05 * phi_max)
    axes_phi[0].legend(loc="upper left", fontsize=9)
    axes_phi[-1].set_xlabel("s")

    # shear rate and velocity (Fig. 3b)
    k0, k1 = time_index(res, 0.0), time_index(res, 25.0)
    ax = fig.add_subplot(gs[0, 1])
    for k, ls in ((k0, "--"), (k1, "-")):
        ax.plot(res.shear_rate[k], z, ls, color="k", label=f"t = {t[k]:g}")
    ax.set_xlabel(r"shear rate $\dot\gamma / K$")
    ax.set_ylabel("z")
    ax.set_ylim(0, 1)
    ax.set_xlim(left=0)
    ax.legend(fontsize=9)
    ax.set_title(r"shear rate (eq. 2.20), $K = (\tan\theta-\mu_c)\sqrt{3\cos\theta/2}\,/k$", fontsize=10)

    ax = fig.add_subplot(gs[1, 1])
    for k, ls in ((k0, "--"), (k1, "-")):
        ax.plot(res.velocity[k], z, ls, color="k", label=f"t = {t[k]:g}")
    ax.set_xlabel(r"downslope velocity $u / K$")
    ax.set_ylabel("z")
    ax.set_ylim(0, 1)
    ax.set_xlim(left=0)
    ax.legend(fontsize=9)
    ax.set_title(r"velocity $u(z) = \int_0^z \dot\gamma\,dz'$", fontsize=10)

    # partition of unity: consistent vs paper flux
    ax = fig.add_subplot(gs[2, 1])
    floor = 1e-17
    ax.semilogy(t, np.maximum(res.partition_error, floor), "-", color="C0", label="consistent flux (default)")
    ax.semilogy(t, np.maximum(res_paper.partition_error, floor), "-", color="C3",
                label="paper's per-size flux")
    ax.set_xlabel("t")
    ax.set_ylabel(r"$\max_z |\sum_j \phi_j\,\Delta s - 1|$")
    ax.set_title("partition-of-unity error", fontsize=10)
    ax.legend(fontsize=9)

    # sbar profiles at the four paper times, both fluxes
    ax = fig.add_subplot(gs[3, 1])
    for tt in PAPER_TIMES:
        k = time_index(res, tt)
        ax.plot(res.sbar[k], z, STYLES[tt], color="k", label=f"t = {tt:g}, consistent")
    k = time_index(res_paper, 25.0)
    ax.plot(res_paper.sbar[k], z, "-", color="C3", lw=1.0, label="t = 25, paper flux")
    ax.set_xlabel(r"$\bar{s}$")
    ax.set_ylabel("z")
    ax.set_ylim(0, 1)
    ax.legend(fontsize=8)
    ax.set_title(r"$\bar{s}(z)$ at the paper's times", fontsize=10)

    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out-dir", type=Path, default=Path("comparisons/figures"),
                    help="folder for fig2_paper.png and fig2_paper.csv (default comparisons/figures)")
    args = ap.parse_args(argv)
    args.out_dir.mkdir(parents=True, exist_ok=True)

    scene = pm.Scene.builtin("paper-fig2")
    t_eval = np.union1d(np.linspace(0.0, scene.t_end, N_DENSE), PAPER_TIMES)
    start = time.perf_counter()
    res = pm.solve(scene, METHOD, t_eval=t_eval)
    res_paper = pm.solve(scene.replace(flux="paper"), METHOD, t_eval=t_eval)
    elapsed = time.perf_counter() - start

    print(f"scene {scene.name!r}: {scene.description}")
    print(f"grid: nz = {res.z.size} cells (dz = {1 / res.z.size:g}), ns = {res.s.size} bins on "
          f"[{scene.s_min:g}, {scene.s_max:g}] (ds = {res.weights[0]:g}); C = {scene.C:g}, D = {scene.D:g}")
    print(f"method {METHOD!r} (forward Euler, cfl 0.4 of dt = cfl / (max|v|/dz + 2D/dz^2)), "
          f"limiter {scene.limiter!r}; {t_eval.size} output times in [0, {scene.t_end:g}]")
    print("thirds (cell indices): " + ", ".join(f"{k} {v[0]}..{v[-1]}" for k, v in thirds(res.z).items()))
    print()
    print(f"{'flux':<12} {'steps':>6} {'max_t partition err':>20} {'partition err t=25':>19} "
          f"{'max_t mass err':>15}")
    for label, r in (("consistent", res), ("paper", res_paper)):
        print(f"{label:<12} {r.stats['steps']:>6d} {r.partition_error.max():>20.3e} "
              f"{r.partition_error[-1]:>19.3e} {r.mass_error.max():>15.3e}")
    print()
    print("sbar at the bottom / middle / top cell (consistent flux):")
    for tt in PAPER_TIMES:
        k = time_index(res, tt)
        sb = res.sbar[k]
        print(f"  t = {tt:>4g}: {sb[0]:.4f} / {sb[sb.size // 2]:.4f} / {sb[-1]:.4f}")
    png = args.out_dir / "fig2_paper.png"
    csv_path = args.out_dir / "fig2_paper.csv"
    make_figure(png, res, res_paper, scene)
    write_csv(csv_path, res)
    print()
    print(f"solve time (both fluxes): {elapsed:.2f} s")
    print(f"wrote {png} and {csv_path}")


if __name__ == "__main__":
    main()
