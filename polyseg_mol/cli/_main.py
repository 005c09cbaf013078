"""The ``polyseg`` command line (also ``python -m polyseg_mol``).

Subcommands: ``run``, ``scenes``, ``methods``, ``plot`` and ``cache`` here,
the studies in :mod:`._studies`, ``fit`` in :mod:`._fit`; see ``docs/cli.md``.  Exit codes: 0
success, 1 the solver failed, 2 bad input (one line ``polyseg: error: ...``
on stderr, nothing written), 130 interrupted.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .. import integrators as _integrators
from .._solve import solve
from ..errors import SceneError, SolverError
from ..io._progress import TimeBar
from ..problem._scene import Scene, builtin_scenes
from . import _fit, _studies
from ._common import accuracy_settings, add_scene_arguments, figure_file, output_file, scene_from
from ._signals import Terminated, interruptible, on_sigterm, terminate

PROG = "polyseg"
EXIT_OK, EXIT_SOLVER, EXIT_USAGE, EXIT_INTERRUPT, EXIT_TERMINATED = 0, 1, 2, 130, 143


class _UsageError(Exception):
    """Bad command-line input, reported in one line with exit code 2."""


class _ParserExit(Exception):
    def __init__(self, status):
        super().__init__(status)
        self.status = status


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser that raises instead of printing usage and exiting."""

    def error(self, message):
        raise _UsageError(message)

    def exit(self, status=0, message=None):
        if message:
            sys.stderr.write(message)
        raise _ParserExit(status)


def _build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog=PROG, description="Polydisperse granular size segregation "
                     "(Marks, Rognon & Einav 2012) solved by the method of lines.")
    from .. import __version__

    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    run = sub.add_parser("run", help="solve a scene and print a summary",
                         description="Solve a scene and print a summary of the result.")
    add_scene_arguments(run, accuracy=True)
    run.add_argument("--out", metavar="FILE.nc", help="write the result to this netCDF file")
    run.add_argument("--plot", metavar="FIG.png", help="also draw the Fig. 2 style figure to this file")
    cache = run.add_mutually_exclusive_group()
    cache.add_argument("--cache-dir", metavar="DIR", help="directory of the compiled-program cache")
    cache.add_argument("--no-cache", action="store_true", help="neither read nor write compiled programs")
    _studies.add_parsers(sub)
    _fit.add_parser(sub)

    sub.add_parser("scenes", help="list the built-in scenes", description="List the built-in scenes.")
    sub.add_parser("methods", help="list the integration methods",
                   description="List the integration methods.")

    plot = sub.add_parser("plot", help="draw the Fig. 2 panels from a netCDF file",
                          description="Draw the paper's Fig. 2 panels from a file written by 'run --out'.")
    plot.add_argument("file", metavar="FILE.nc", help="netCDF file written by 'polyseg run --out'")
    plot.add_argument("--out", metavar="FIG.png", help="figure file; default FILE with .png")

    cache = sub.add_parser("cache", help="show or clear the compiled-program cache",
                           description="Show or clear the cache of compiled JAX programs "
                                       "(relocate it with POLYSEG_CACHE_DIR; 'off' turns it off).")
    cache.add_argument("action", choices=("info", "clear"), help="info: where and how big; clear: delete it")
    return parser


# -- commands -----------------------------------------------------------------
def _cmd_scenes(args) -> int:
    names = builtin_scenes()
    width = max(map(len, names), default=0)
    for name in names:
        print(f"{name:<{width}}  {Scene.builtin(name).description}")
    return EXIT_OK


def _cmd_methods(args) -> int:
    methods = _integrators.METHODS
    width = max(map(len, methods), default=0)
    for name, cls in methods.items():
        print(f"{name:<{width}}  {cls.description}")
    return EXIT_OK


def _summary(result) -> str:
    sc = result.scene
    sbar = result.sbar[-1]
    z = result.z
    nz = len(z)
    cells = {"base": 0, "middle": nz // 2, "top": nz - 1}
    st = result.stats
    chosen = "backend" in _integrators.get_integrator(result.method).defaults()  # the method can use either
    worst = result.invariants

    def stat(key, fmt="{}"):
        value = st.get(key)
        return "n/a" if value is None else fmt.format(value)

    lines = [
        f"scene            {sc.name}" + (f"  ({sc.description})" if sc.description else ""),
        f"method           {result.method}" + (f" (RHS on {result.backend})" if chosen else ""),
        f"grid             nz x ns = {nz} x {len(result.s)}",
        f"final sbar       (t = {result.t[-1]:g}) "
        + ", ".join(f"{k} {sbar[i]:.4f} (z = {z[i]:.3g})" for k, i in cells.items()),
        f"mass error       max over t {worst['mass_error']:.3g}",
        f"partition error  max over t {worst['partition_error']:.3g}",
        f"smallest phi     {worst['min_phi']:.3g} ({worst['min_phi_relative']:.3g} of the largest at t = 0; "
        "at the steps' ends and outputs)",
        f"steps            {stat('steps')} (rejected {stat('rejected_steps')})",
        f"RHS evaluations  {stat('rhs_evals')}",
        f"wall time        {stat('wall_time', '{:.3g}')} s",
    ]
    if st.get("compile_time"):
        programs = ", ".join(f"{k} {v:.2g} s" for k, v in result.compile_times.items())
        lines.append(f"compile time     {st['compile_time']:.3g} s ({programs})")
    if st.get("cache_hits") or st.get("cache_misses"):
        lines.append(f"program cache    {st['cache_hits']} loaded, {st['cache_misses']} compiled")
    if result.t_steady is not None:
        lines.append(f"steady at        t = {result.t_steady:.4g}")
    return "\n".join(lines)


def _estimate_cost(stats) -> str:
    """The error estimate's cost line: its extra runs' seconds, and each part's over the run's own."""
    parts = [f"{name} part {stats[key]:.3g}x the run" for name, key in
             (("time", "estimate_time_cost"), ("space", "estimate_space_cost")) if stats.get(key) is not None]
    return (f"estimate cost    {stats['estimate_wall_time']:.3g} s of extra runs"
            + (f" ({', '.join(parts)})" if parts else ""))


def _cmd_run(args) -> int:
    scene = scene_from(args)
    accuracy = accuracy_settings(args)
    options = {k: v for k, v in (("cfl", args.cfl), ("backend", args.backend)) if v is not None}
    if args.no_cache or args.cache_dir:
        from .. import cache

        try:
            cache.configure(None if args.no_cache else args.cache_dir)
        except ValueError as exc:  # an unusable directory: refused before any work
            raise ValueError(f"--cache-dir: {exc}") from None
    out = output_file(args.out, "--out") if args.out else None
    fig = figure_file(args.plot, "--plot") if args.plot else None
    if out is not None and fig is not None and out.resolve() == fig.resolve():
        raise ValueError("--plot: must differ from --out")

    with TimeBar(scene.t_end, enabled=not args.quiet, terminal_only=True) as bar:
        # no callback when nothing is drawn: a compiled program with one is neither faster nor cached
        result = interruptible(lambda: solve(scene, method=args.method, rtol=args.rtol, atol=args.atol,
                                              progress=bar if bar.active else None, **accuracy, **options))

    written = []
    try:
        if out is not None:
            written.append(result.save(out))
        if fig is not None:
            from ..io.plotting import plot_fig2, save_figure

            written.append(save_figure(plot_fig2(result), fig))
    except BaseException:
        for p in written:  # an error exit leaves no outputs behind
            Path(p).unlink(missing_ok=True)
        raise
    if not args.quiet:
        print(_summary(result))
        for record in (result.choice, result.error_estimate):
            if record is not None:
                print(record)
        if result.stats.get("estimate_wall_time") is not None:
            print(_estimate_cost(result.stats))
        for p in written:
            print(f"wrote            {p}")
    return EXIT_OK


def _cmd_plot(args) -> int:
    src = Path(args.file)
    if not src.is_file():
        raise ValueError(f"FILE.nc: {str(src)!r} does not exist or is not a file")
    dest = figure_file(args.out if args.out else src.with_suffix(".png"), "--out")
    import xarray as xr

    from ..io.plotting import plot_fig2, save_figure

    try:
        with xr.open_dataset(src) as ds:
            ds.load()
    except (OSError, ValueError) as exc:
        reason = _one_line(exc).split(". ")[0][:160]
        raise ValueError(f"FILE.nc: cannot read {str(src)!r} as netCDF ({reason})") from None
    path = save_figure(plot_fig2(ds), dest)
    print(f"wrote {path}")
    return EXIT_OK


def _cmd_cache(args) -> int:
    from .. import cache

    if args.action == "clear":
        print(f"removed {cache.clear()} compiled programs and kernels from {cache.directory() or '(cache off)'}")
    else:
        print(cache.info())
    return EXIT_OK


_COMMANDS = {"run": _cmd_run, "scenes": _cmd_scenes, "methods": _cmd_methods, "plot": _cmd_plot,
             "cache": _cmd_cache, "fit": _fit.cmd_fit,
             **_studies.COMMANDS}


def _one_line(exc) -> str:
    text = " ".join(str(exc).split("\n")).strip()
    return text or type(exc).__name__


def _fail(message: str, code: int) -> int:
    print(f"{PROG}: error: {message}", file=sys.stderr)
    return code


def main(argv=None) -> int:
    """Run the ``polyseg`` command line.

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name; default ``sys.argv[1:]``.

    Returns
    -------
    int
        Exit code: 0 success, 1 the solver failed (``SolverError``), 2 bad
        input (unknown scene, key, method or option, invalid value, unwritable
        output, unreadable file), 130 interrupted (Ctrl-C), 143 terminated
        (SIGTERM).  Errors are reported as one
        line ``polyseg: error: <message>`` on stderr.
    """
    parser = _build_parser()
    previous = on_sigterm(terminate)
    try:
        args = parser.parse_args(argv)
        return _COMMANDS[args.command](args)
    except _ParserExit as exc:  # --help, --version
        return exc.status if isinstance(exc.status, int) else EXIT_USAGE
    except _UsageError as exc:
        return _fail(_one_line(exc), EXIT_USAGE)
    except SolverError as exc:
        return _fail(_one_line(exc), EXIT_SOLVER)
    except BrokenPipeError:  # output piped into a reader that stopped (e.g. head)
        sys.stderr.close()
        return 0
    except (SceneError, ValueError, OSError) as exc:
        return _fail(_one_line(exc), EXIT_USAGE)
    except KeyboardInterrupt:
        return _fail("interrupted", EXIT_INTERRUPT)
    except Terminated:
        return _fail("terminated (SIGTERM); nothing was written", EXIT_TERMINATED)
    finally:
        on_sigterm(previous)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
