"""The paper's §4.4: multicomponent coefficients B_ij of a four-component geometric mixture.

Sizes ``s_j = 2^j / 8`` (0.125, 0.25, 0.5, 1), equal volumes, uniformly
mixed; ``C = 0.2``, ``D = 0.007`` and the Bagnold shear profile as in the
paper's Fig. 2 scene, ``nz = 40``, solved with ``cvode`` (rtol 1e-8) to
``t = 10``.  The coefficients ``B_ij(z, t) = (s_i - s_j) / sbar`` are taken
from the run by :func:`polyseg_mol.reductions.multicomponent_coefficients`
and checked against the paper's closed form for geometric bins,
``(1 - 2^(j-i)) / sum_m Phi_m 2^(m-i)`` (eq. 4.7), at every output.

Gray & Ancey (2011) take the ``B_ij`` constant; here they change with
height and time through ``sbar``.  The figure shows ``B_ij(z)`` of the pairs
(0, 1), (0, 3), (2, 3) at four times, and ``B_03(t)`` at the base, the
middle and the surface.  Writes ``section44.png`` and ``section44.csv``
(columns ``t, z, sbar, B01, B03, B23`` every 0.5 in time) to ``--out-dir``
and prints the table quoted in the README.

    python comparisons/section44.py [--out-dir comparisons/figures]
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import polyseg_mol as pm  # noqa: E402
from polyseg_mol import reductions  # noqa: E402

PAIRS = ((0, 1), (0, 3), (2, 3))
SHOWN_TIMES = (0.0, 1.0, 3.0, 10.0)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out-dir", type=Path, default=Path("comparisons/figures"))
    args = parser.parse_args(argv)
    scene = pm.Scene(name="section44", sizes=(0.125, 0.25, 0.5, 1.0), mixture="fractions",
                     fractions=(0.25, 0.25, 0.25, 0.25), C=0.2, D=0.007, nz=40, t_end=10.0,
                     outputs=tuple(np.round(np.linspace(0.0, 10.0, 101), 10)))
    result = pm.solve(scene, "cvode", rtol=1e-8, atol=1e-11)
    B = reductions.multicomponent_coefficients(result)
    closed = reductions.geometric_coefficients(result.phi)
    gap = float(np.max(np.abs(B - closed)))
    print(f"scene: sizes {scene.sizes}, C = {scene.C}, D = {scene.D}, nz = {scene.nz}, cvode rtol 1e-8")
    print(f"max |B_ij(run) - closed form (eq. 4.7)| over all outputs: {gap:.2e}")

    rows = {"base": 0, "middle": scene.nz // 2, "surface": scene.nz - 1}
    print(f"\n{'t':>5} " + " ".join(f"B{i}{j}@{where:<7}" for i, j in PAIRS for where in rows))
    for ts in SHOWN_TIMES:
        k = int(np.argmin(np.abs(result.t - ts)))
        print(f"{result.t[k]:5.1f} " + " ".join(f"{B[k, r, i, j]:11.4f}" for i, j in PAIRS for r in rows.values()))

    args.out_dir.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(1, len(PAIRS) + 1, figsize=(15, 4), constrained_layout=True)
    for ax, (i, j) in zip(axes, PAIRS, strict=False):
        for ts, style in zip(SHOWN_TIMES, ("--", "-.", ":", "-"), strict=True):
            k = int(np.argmin(np.abs(result.t - ts)))
            ax.plot(B[k, :, i, j], result.z, style, color="k", label=f"t = {result.t[k]:g}")
        ax.set(xlabel=f"$B_{{{i}{j}}}$", ylabel="z", title=f"$s_{i}$ = {result.s[i]:g}, $s_{j}$ = {result.s[j]:g}")
        ax.legend(fontsize=8)
    for where, r in rows.items():
        axes[-1].plot(result.t, B[:, r, 0, 3], label=where)
    axes[-1].set(xlabel="t", ylabel="$B_{03}$", title="$B_{03}(t)$ at three heights")
    axes[-1].legend(fontsize=8)
    fig.savefig(args.out_dir / "section44.png", dpi=120)
    with open(args.out_dir / "section44.csv", "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["t", "z", "sbar", *(f"B{i}{j}" for i, j in PAIRS)])
        for k in range(0, len(result.t), 5):
            for r, z in enumerate(result.z):
                writer.writerow([f"{result.t[k]:g}", f"{z:.6g}", f"{result.sbar[k, r]:.10g}",
                                 *(f"{B[k, r, i, j]:.10g}" for i, j in PAIRS)])
    print(f"\nwrote {args.out_dir / 'section44.png'} and {args.out_dir / 'section44.csv'}")


if __name__ == "__main__":
    main()
