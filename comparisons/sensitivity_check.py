"""Derivatives of method ``cvode`` (forward sensitivities) against finite differences of converged runs.

Scenes: paper-fig2 as built in (C, D and s_min; its mixture is uniform, so it
has no ``fractions[j]`` parameter) and fig4b (C, D, sizes[0], fractions[0]).
Quantities: phi at the scene's outputs (max-norm relative error
``max|S - FD| / max|FD|`` over every output, cell and class) and the
segregation time (tol 0.01, relative error).

fig4b's phi is checked up to ``--fig4b-t-end`` (default 3, its first six
outputs) instead of its t_end 30: its D is 0, and past the segregation time
(about 3.65) each class's volume fraction decays to round-off level in the
layer of the other; SuperBee's branch there is chosen by round-off, so the
sensitivities' right-hand side jumps at that level and CVODE's step
collapses (to ``t + h == t`` near t = 9.45 at rtol 1e-10; at rtol 1e-8 and
1e-9 the error test already fails near t = 2.9).  Its sensitivities are
therefore run at ``--fig4b-rtol`` (default 1e-10), and its segregation time
is taken on the built-in scene (the crossing, about 3.65, comes first).

References: central differences of ``pm.solve`` / ``pm.segregation_time``
runs of method cvode at ``--ref-rtol`` (atol = rtol / 100) at the steps
:data:`STEPS` relative to the value, and the Richardson extrapolation
``(4 D(h) - D(2h)) / 3`` at the largest.  The runs depend on the parameters
only piecewise smoothly (the limiter's kinks), so the differences converge
more slowly than at second order and extrapolation does not always help;
the table shows every step, and a derivative passes where its closest
difference (marked) is within ``--target``.  A parameter at its bound 0
(fig4b's D) is differenced one-sidedly, ``(-3 f(0) + 4 f(h) - f(2h)) /
(2h)``, at :data:`BOUND_STEPS`.

    python comparisons/sensitivity_check.py [--rtol 1e-9] [--fig4b-rtol 1e-10] [--ref-rtol 1e-12] [--only ...]

Exits with status 1 if a derivative misses ``--target`` (default 1e-6) at every step.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

import polyseg_mol as pm
from polyseg_mol.calibration._parameters import parse, with_values

TOL = 0.01  # the paper's steady criterion threshold
STEPS = (1e-3, 1e-4, 1e-5)  # central differences' steps, relative to the value
BOUND_STEPS = (1e-5, 1e-6, 1e-7)  # one-sided steps at a bound 0


def fig2():
    return pm.Scene.builtin("paper-fig2"), pm.Scene.builtin("paper-fig2"), ("C", "D", "s_min")


def fig4b(t_end):
    scene = pm.Scene.builtin("fig4b")
    outputs = tuple(float(t) for t in scene.output_times if t <= t_end + 1e-12)
    return scene.replace(t_end=outputs[-1], outputs=outputs), scene, ("C", "D", "sizes[0]", "fractions[0]")


def evaluate(scene, quantity, ref_rtol):
    options = dict(method="cvode", rtol=ref_rtol, atol=ref_rtol * 1e-2)
    if quantity == "phi":
        return pm.solve(scene, **options).phi
    return np.asarray(pm.segregation_time(scene, TOL, **options))


def differences(scene, name, quantity, ref_rtol):
    """``[(label, estimate)]``: central differences at :data:`STEPS` (relative), Richardson-extrapolated
    from the largest pair too; at a bound 0, one-sided differences of second order at :data:`BOUND_STEPS`."""
    (param,) = parse(scene, [name])
    value = param.value(scene)

    def at(v):
        return evaluate(with_values(scene, [param], [v]), quantity, ref_rtol)

    if value == 0.0:
        f0 = at(0.0)
        return [(f"one-sided h={h:g}", (-3 * f0 + 4 * at(h) - at(2 * h)) / (2 * h)) for h in BOUND_STEPS]
    out = []
    for rel in STEPS:
        h = rel * abs(value)
        out.append((f"central h={rel:g}|v|", (at(value + h) - at(value - h)) / (2 * h)))
        if rel == STEPS[0]:
            d2 = (at(value + 2 * h) - at(value - 2 * h)) / (4 * h)
            out.append((f"richardson h={rel:g}|v|", (4 * out[0][1] - d2) / 3))
    return out


def relative(a, b) -> float:
    return float(np.max(np.abs(np.asarray(a) - b)) / np.max(np.abs(b)))


def show_stats(label, sens, wall):
    s = sens.stats
    extra = f" runs={s['runs']} locate_steps={s['locate_steps']}" if "runs" in s else ""
    print(f"  {label}: wall {wall:.1f} s (solver wall_time {s['wall_time']:.1f} s, compile {s['compile_time']:.1f} s), "
          f"steps={s['steps']} rhs_evals={s['rhs_evals']} jac_evals={s['jac_evals']}{extra}", flush=True)


def check(name, phi_scene, time_scene, params, args, rows):
    print(f"\n{name}: params {', '.join(params)}; phi outputs {tuple(float(t) for t in phi_scene.output_times)}",
          flush=True)
    if name == "paper-fig2":
        print("  (paper-fig2's mixture is uniform: no fractions[j] parameter; fig4b checks a fraction)")
    rtol = args.fig4b_rtol if name == "fig4b" else args.rtol
    print(f"  sensitivities at rtol {rtol:g}", flush=True)
    options = dict(method="cvode", rtol=rtol, atol=rtol * 1e-2)
    sens = {}
    for quantity, scene in (("phi", phi_scene), ("segregation_time", time_scene)):
        start = time.perf_counter()
        try:
            sens[quantity] = pm.sensitivity(scene, params, quantity=quantity, tol=TOL, **options)
        except pm.SolverError as exc:
            print(f"  {quantity} sensitivities FAILED: {exc}", flush=True)
            rows.extend((name, quantity, p, "-", np.nan, False) for p in params)
            continue
        value = float(sens[quantity].value) if quantity != "phi" else None
        label = "phi sensitivities" if value is None else f"segregation time t* = {value:.12g}"
        show_stats(label, sens[quantity], time.perf_counter() - start)
    for quantity, scene in (("phi", phi_scene), ("segregation_time", time_scene)):
        if quantity not in sens:
            continue
        for param in params:
            start = time.perf_counter()
            refs = differences(scene, param, quantity, args.ref_rtol)
            errors = [relative(sens[quantity][param], ref) for _, ref in refs]
            best = int(np.argmin(errors))
            rows.append((name, quantity, param, refs[best][0], errors[best], errors[best] <= args.target))
            for (label, ref), error in zip(refs, errors, strict=True):
                print(f"  {quantity:16s} {param:13s} {label:22s} max|FD| {np.max(np.abs(ref)):11.5g}  "
                      f"rel.err {error:9.2e}{'  <- best' if error == errors[best] else ''}", flush=True)
            print(f"  {'':16s} {param:13s} ({time.perf_counter() - start:.0f} s of reference runs)", flush=True)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rtol", type=float, default=1e-9, help="of the sensitivities (atol = rtol / 100)")
    parser.add_argument("--ref-rtol", type=float, default=1e-12, help="of the differenced runs")
    parser.add_argument("--target", type=float, default=1e-6)
    parser.add_argument("--fig4b-t-end", type=float, default=3.0)
    parser.add_argument("--fig4b-rtol", type=float, default=1e-10, help="of fig4b's sensitivities (see above)")
    parser.add_argument("--only", choices=("fig2", "fig4b"))
    args = parser.parse_args(argv)
    print(f"sensitivities: cvode rtol {args.rtol:g} (fig4b {args.fig4b_rtol:g}); references: cvode rtol "
          f"{args.ref_rtol:g}; target {args.target:g}")
    start = time.perf_counter()
    rows: list = []
    if args.only != "fig2":
        check("fig4b", *fig4b(args.fig4b_t_end), args, rows)
    if args.only != "fig4b":
        check("paper-fig2", *fig2(), args, rows)
    missed = [r for r in rows if not r[5]]
    print(f"\n{len(rows) - len(missed)} of {len(rows)} derivatives within {args.target:g} of their closest "
          f"difference; total {time.perf_counter() - start:.0f} s")
    for r in missed:
        print(f"  missed: {r[0]} {r[1]} d/d{r[2]}: closest {r[3]}, {r[4]:.2e}")
    return 1 if missed else 0


if __name__ == "__main__":
    sys.exit(main())
