"""``polyseg fit``: scene parameters fitted to a table of observations (docs/calibration.md)."""

from __future__ import annotations

from pathlib import Path

from ._common import add_scene_arguments, output_file, scene_from
from ._signals import interruptible

CONVENTIONS = ("fraction", "density")


def add_parser(sub) -> None:
    """Register ``fit`` on the subparsers ``sub``."""
    fit = sub.add_parser("fit", help="fit scene parameters to observed profiles",
                         description="Fit scene parameters (C, D, a size, a fraction, a density) to a CSV "
                                     "table of observations by weighted least squares with exact Jacobians; "
                                     "print the estimates with their uncertainties.")
    add_scene_arguments(fit, one_method=False)
    fit.add_argument("--method", default="tvd-ssprk3",
                     help="how the derivatives are computed: tvd, tvd-ssprk2, tvd-ssprk3 (the scheme's compiled "
                          "loop differentiated; default tvd-ssprk3) or cvode (forward sensitivity equations)")
    fit.add_argument("--rtol", type=float, help="relative tolerance of cvode")
    fit.add_argument("--atol", type=float, help="absolute tolerance of cvode")
    fit.add_argument("--cfl", type=float, help="CFL fraction of the stable step (TVD schemes)")
    fit.add_argument("data", metavar="DATA.csv",
                     help="observations: columns t, z, size, phi, sigma (or t, z, sbar, sigma)")
    fit.add_argument("--params", required=True, metavar="NAMES",
                     help="comma-separated parameters to fit, e.g. C,D or C,D,sizes[0]")
    fit.add_argument("--convention", choices=CONVENTIONS,
                     help="what phi is for continuous size bins: a bin's volume fraction or the density in s")
    fit.add_argument("--profile", action="store_true", help="profile-likelihood intervals instead of Wald's")
    fit.add_argument("--level", type=float, default=0.95, help="confidence level of the intervals (default 0.95)")
    fit.add_argument("--out", metavar="FIT.nc",
                     help="write the fit here, its residuals beside it (FIT.residuals.csv) and the fitted run "
                          "(FIT.run.nc)")


def _read_table(path):
    import pandas as pd

    src = Path(path)
    if not src.is_file():
        raise ValueError(f"DATA.csv: {str(src)!r} does not exist or is not a file")
    try:
        return pd.read_csv(src, comment="#")
    except (OSError, ValueError, pd.errors.ParserError) as exc:
        reason = " ".join(str(exc).split())[:160]
        raise ValueError(f"DATA.csv: cannot read {str(src)!r} as a CSV table ({reason})") from None


def _beside(out: Path, tag: str, suffix: str) -> Path:
    """``FIT.nc`` -> ``FIT.<tag><suffix>``."""
    return out.with_name(f"{out.stem}.{tag}{suffix}")


def cmd_fit(args) -> int:
    from ..calibration import fit
    from ..io import save_together

    scene = scene_from(args)
    data = _read_table(args.data)
    outputs = None
    if args.out:
        out = output_file(args.out, "--out")
        outputs = (out, output_file(_beside(out, "residuals", ".csv"), "--out", "table"),
                   output_file(_beside(out, "run", out.suffix), "--out"))
    options = {k: v for k, v in (("rtol", args.rtol), ("atol", args.atol), ("cfl", args.cfl)) if v is not None}
    result = interruptible(lambda: fit(scene, data, params=args.params, method=args.method,
                                       convention=args.convention, profile=args.profile, level=args.level,
                                       **options))
    written = []
    if outputs is not None:
        written = save_together([(outputs[0], result.to_dataset(), "dataset"),
                                 (outputs[1], result.residuals, "table"),
                                 (outputs[2], result.result.to_dataset(), "dataset")])
    if not args.quiet:
        print(result.summary())
        for p in written:
            print(f"wrote            {p}")
    return 0
