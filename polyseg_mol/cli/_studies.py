"""The study commands of ``polyseg``: ``sweep``, ``converge``, ``compare`` (work-precision), ``stability``.

They share ``run``'s scene and ``--set`` handling (:mod:`._common`); the
table goes to stdout (and to ``--out``'s netCDF file with a CSV of the same
stem beside it, both through :func:`polyseg_mol.io.save_together`), progress
to stderr.  Every study result follows the
:class:`~polyseg_mol.studies.Study` protocol, so one function writes them
all.  Bad input is one line and exit code 2, before anything is written.
"""

from __future__ import annotations

import argparse
import json

from ..exact._error import NORMS
from ._common import add_scene_arguments, figure_file, output_file, scene_from

REFERENCES = ("none", "steady", "riemann", "manufactured")


def add_parsers(sub) -> None:
    """Register the study commands on the subparsers ``sub``."""
    sweep = sub.add_parser("sweep", help="run a scene over swept fields and settings",
                           description="Run a scene over the product (or --zip) of swept values; one point per "
                                       "combination, each point's status, statistics and quantities in one table.")
    add_scene_arguments(sweep)
    sweep.set_defaults(method=None)  # tvd, unless swept: an explicit --method beside --vary method= is refused
    sweep.add_argument("--vary", metavar="NAME=[V1,V2,...]", action="append", default=[],
                       help="a scene key or solve setting and its values as a JSON list (repeatable)")
    sweep.add_argument("--zip", action="store_true", help="pair the lists instead of taking their product")
    sweep.add_argument("--outputs", default="segregation_time",
                       help="comma-separated quantities (segregation_time, mass_error, partition_error, "
                            "min_phi, t_final, sbar, phi); default segregation_time")
    sweep.add_argument("--timeout", type=float, help="seconds a point may run")
    sweep.add_argument("--resume", action="store_true",
                       help="reuse the points stored beside --out by an earlier, interrupted run")
    _executor_options(sweep)

    converge = sub.add_parser("converge", help="observed orders under refinement",
                              description="Errors and observed orders of a quantity as nz, ns, cfl or rtol "
                                          "is refined.")
    add_scene_arguments(converge)
    converge.add_argument("--refine", metavar="NAME=V1,V2,...", required=True,
                          help="nz, ns, cfl or rtol and its levels, coarse to fine")
    converge.add_argument("--quantity", default="phi", choices=("phi", "sbar", "segregation_time"))
    converge.add_argument("--norm", default="l1", choices=NORMS)
    converge.add_argument("--reference", default="none", choices=REFERENCES,
                          help="exact reference (polyseg_mol.exact) or none (self-convergence); default none")
    converge.add_argument("--steady-tol", type=float, help="run each level to this steady criterion")
    converge.add_argument("--plot", metavar="FIG.png", help="draw the log-log error plot")
    _executor_options(converge, default_workers=0)

    compare = sub.add_parser("compare", help="work-precision of several methods",
                             description="Error against wall time of several methods over their rtol "
                                         "(adaptive) or cfl (explicit) values.")
    add_scene_arguments(compare, one_method=False)
    compare.add_argument("--methods", required=True, help="comma-separated method names")
    for option, use in COMPARE_REFUSED.items():
        # hidden, and matched before argparse would read it as an abbreviation of --methods, --rtols or --cfls
        compare.add_argument(option, action=_Refused, nargs="?", help=argparse.SUPPRESS, use=use)
    compare.add_argument("--rtols", help="comma-separated rtol values of the adaptive methods")
    compare.add_argument("--cfls", help="comma-separated cfl values of the explicit methods")
    compare.add_argument("--repeats", type=int, default=3, help="timing rounds; default 3")
    compare.add_argument("--workers", type=int, default=1,
                         help="worker processes per round; default 1, which keeps the timings free of contention")
    compare.add_argument("--norm", default="max", choices=NORMS)
    compare.add_argument("--reference", default="none", choices=REFERENCES,
                         help="exact reference, or none: cvode at rtol 1e-11")
    compare.add_argument("--plot", metavar="FIG.png", help="draw the work-precision diagram")
    compare.add_argument("--out", metavar="FILE.nc", help="write the table as netCDF, with FILE.csv beside it")

    stability = sub.add_parser("stability", help="classify every method on the extreme scenes",
                               description="Run every method on the built-in extreme scenes and classify each "
                                           "run (ok, an invariant violated, nan, solver_error, timeout, crashed).")
    stability.add_argument("--methods", help="comma-separated method names; default eight representative ones")
    stability.add_argument("--scenes", metavar="NAME;NAME",
                           help="';'-separated names from the extreme set; default all")
    stability.add_argument("--timeout", type=float, default=60.0, help="seconds per run; default 60")
    stability.add_argument("--plot", metavar="FIG.png", help="draw the heat map")
    stability.add_argument("--quiet", "-q", action="store_true", help="print nothing but errors")
    _executor_options(stability)


#: options of one method's run that ``compare`` refuses, and what to give instead
COMPARE_REFUSED = {"--method": "name the methods to compare with --methods",
                   "--rtol": "compare varies rtol: give its values with --rtols",
                   "--cfl": "compare varies cfl: give its values with --cfls",
                   "--atol": "compare sets each adaptive point's atol from its rtol"}


class _Refused(argparse.Action):
    """An option a command does not take: one usage error saying what to give instead."""

    def __init__(self, option_strings, dest, use, **kwargs):
        super().__init__(option_strings, dest, **kwargs)
        self.use = use

    def __call__(self, parser, namespace, values, option_string=None):
        parser.error(f"{option_string}: not an option of {parser.prog.split()[-1]}; {self.use}")


def _executor_options(parser, default_workers=None):
    parser.add_argument("--workers", type=int, default=default_workers,
                        help="worker processes (0: this process); default " +
                             ("0" if default_workers == 0 else "one per core"))
    parser.add_argument("--scheduler", metavar="local|ADDRESS", help="run on dask.distributed")
    parser.add_argument("--out", metavar="FILE.nc", help="write the table as netCDF, with FILE.csv beside it")


def _parse_vary(items) -> dict:
    vary = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or not name.strip():
            raise ValueError(f"--vary: expected NAME=[V1, V2, ...], got {item!r}")
        try:
            values = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"--vary: the values of {name.strip()} are not a JSON list ({exc.msg})") from None
        if not isinstance(values, list):
            raise ValueError(f"--vary: the values of {name.strip()} must be a JSON list, got {text!r}")
        vary[name.strip()] = values
    if not vary:
        raise ValueError("--vary: give at least one NAME=[V1, V2, ...]")
    return vary


def _solve_options(args) -> dict:
    return {k: getattr(args, k) for k in ("rtol", "atol", "cfl", "backend") if getattr(args, k, None) is not None}


def _outputs_of(args):
    """``--out`` (a dataset) and the CSV table beside it, checked; ``(None, None)`` without ``--out``."""
    if args.out is None:
        return None, None
    nc = output_file(args.out, "--out")
    return nc, output_file(nc.with_suffix(".csv"), "--out", kind="table")


def _write(dataset, table, nc, csv):
    """Write ``dataset`` to ``nc`` and ``table`` to ``csv``, atomically, both or neither."""
    from ..io import save_together

    save_together([(nc, dataset, "dataset"), (csv, table, "table")])


def _save(study, nc, csv, plot) -> int:
    """Write a study's dataset and table (``--out``) and its figure (``--plot``), where asked."""
    if nc is not None:
        _write(study.to_dataset(), study.table, nc, csv)
    if plot is not None:
        from ..io.plotting import save_figure

        save_figure(study.plot(), plot)
    return 0


def cmd_sweep(args) -> int:
    from ..studies import sweep
    from ..studies._protocol import format_table
    from ..studies._sweep import point_table

    scene = scene_from(args)
    vary = _parse_vary(args.vary)
    if args.method is not None and "method" in vary:
        raise ValueError("--method: the method is swept (--vary method=...); give one or the other")
    nc, csv = _outputs_of(args)
    store = None if nc is None else nc.with_name(nc.name + ".points")
    if args.resume and store is None:
        raise ValueError("--resume: needs --out (the points are stored beside it)")
    outputs = [o.strip() for o in args.outputs.split(",") if o.strip()]
    ds = sweep(scene, vary, method=args.method or "tvd", outputs=outputs, zip=args.zip, workers=args.workers,
               scheduler=args.scheduler, timeout=args.timeout, store=store, resume=args.resume,
               progress=not args.quiet, **_solve_options(args))
    frame = point_table(ds)
    if not args.quiet:
        print(format_table(frame))
        print(f"points: {ds.status.size} ({ds.attrs['computed']} computed, {ds.attrs['loaded']} loaded from "
              f"{store}); status: " + ", ".join(f"{s} {int((ds.status == s).sum())}"
                                                for s in sorted(set(ds.status.values.ravel()))))
    if nc is not None:
        _write(ds, frame, nc, csv)
    return 0


def cmd_converge(args) -> int:
    from ..studies import convergence

    scene = scene_from(args)
    name, sep, text = args.refine.partition("=")
    if not sep:
        raise ValueError(f"--refine: expected NAME=V1,V2,..., got {args.refine!r}")
    try:
        levels = [int(v) if name.strip() in ("nz", "ns") else float(v) for v in text.split(",")]
    except ValueError:
        raise ValueError(f"--refine: levels must be numbers, got {text!r}") from None
    nc, csv = _outputs_of(args)
    plot = figure_file(args.plot, "--plot") if args.plot else None
    reference = _reference(args.reference, scene)
    options = _solve_options(args)
    if args.steady_tol is not None:
        options["steady_tol"] = args.steady_tol
    study = convergence(scene, {name.strip(): levels}, method=args.method, quantity=args.quantity,
                        norm=args.norm, reference=reference, workers=args.workers, scheduler=args.scheduler,
                        progress=not args.quiet, **options)
    if not args.quiet:
        print(f"{args.quantity}, {args.norm} norm, {study.reference}, method {args.method}")
        print(study.to_string())
    return _save(study, nc, csv, plot)


def _numbers(text, option):
    try:
        return [float(v) for v in text.split(",")]
    except ValueError:
        raise ValueError(f"{option}: comma-separated numbers, got {text!r}") from None


def _reference(name, scene):
    from .. import exact

    return {"none": lambda s: None, "steady": exact.steady_state, "riemann": exact.riemann,
            "manufactured": exact.manufactured}[name](scene)


def cmd_compare(args) -> int:
    from ..integrators import get_integrator
    from ..studies import work_precision
    from ..studies._protocol import format_table

    scene = scene_from(args)
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    classes = {m: get_integrator(m) for m in methods}
    rtols = _numbers(args.rtols, "--rtols") if args.rtols else None
    cfls = _numbers(args.cfls, "--cfls") if args.cfls else None
    settings = {m: (rtols if cls.adaptive else cfls) for m, cls in classes.items()
                if (rtols if cls.adaptive else cfls) is not None}
    nc, csv = _outputs_of(args)
    plot = figure_file(args.plot, "--plot") if args.plot else None
    study = work_precision(scene, methods, settings=settings, reference=_reference(args.reference, scene),
                           repeats=args.repeats, norm=args.norm, workers=args.workers, progress=not args.quiet)
    shown = study.table.drop(columns=["message"])
    if not args.quiet:
        print(format_table(shown))
        print("Pareto front: " + ", ".join(f"{r.method} {r.setting}={r.value:g}" for r in study.pareto.itertuples()))
    return _save(study, nc, csv, plot)


def cmd_stability(args) -> int:
    from ..integrators import get_integrator
    from ..studies import extreme_scenes, stability
    from ..studies._stability import DEFAULT_METHODS

    methods = [m.strip() for m in args.methods.split(",") if m.strip()] if args.methods else list(DEFAULT_METHODS)
    for m in methods:
        get_integrator(m)
    if args.timeout <= 0:
        raise ValueError(f"--timeout: a positive number of seconds, got {args.timeout}")
    scenes = extreme_scenes()
    if args.scenes:
        names = [n.strip() for n in args.scenes.split(";") if n.strip()]
        unknown = [n for n in names if n not in scenes]
        if unknown:
            raise ValueError(f"--scenes: unknown scene {unknown[0]!r}; the extreme set is: {'; '.join(scenes)}")
        scenes = {n: scenes[n] for n in names}
    nc, csv = _outputs_of(args)
    plot = figure_file(args.plot, "--plot") if args.plot else None
    smap = stability(methods, scenes, timeout=args.timeout, workers=args.workers, scheduler=args.scheduler,
                     progress=not args.quiet)
    if not args.quiet:
        print(smap.grid().to_string())
        counts = smap.table["class"].value_counts()
        print("cells: " + ", ".join(f"{c} {n}" for c, n in counts.items()))
    return _save(smap, nc, csv, plot)


#: The study commands by name, for the parser's dispatch.
COMMANDS = {"sweep": cmd_sweep, "converge": cmd_converge, "compare": cmd_compare, "stability": cmd_stability}
