"""What every ``polyseg`` command shares: the scene options, scene loading, ``--set`` and output checks.

The run and study commands import these directly.  An output is checked
before any work (:func:`output_file`, :func:`figure_file`): its directory
exists and takes a new file, and its suffix names a format that holds what
goes there; a bad one is one ``ValueError`` naming the option.
"""

from __future__ import annotations

import os
import tomllib
from pathlib import Path

from .. import integrators as _integrators
from ..io._files import check_writable
from ..io._formats import format_for
from ..problem._scene import Scene, builtin_scenes

__all__ = ["accuracy_settings", "add_scene_arguments", "check_writable", "figure_file", "load_scene",
           "output_file", "parse_overrides", "parse_value", "scene_from"]


def add_scene_arguments(parser, *, one_method: bool = True, accuracy: bool = False) -> None:
    """The scene, method, ``--set`` and tolerance options that ``run`` and the study commands share.

    ``one_method=False`` (``compare``, which names its methods and varies
    their tolerances itself) leaves out ``--method``, ``--rtol``, ``--atol``,
    ``--cfl`` and ``--backend``: a command offers only options it uses.
    ``accuracy=True`` (``run``) adds ``--error``, ``--space`` and
    ``--estimate-error`` (:func:`accuracy_settings` checks them), and
    ``--method`` takes ``auto`` and has no fixed default: ``tvd`` for a
    plain run, the cheapest predicted method with ``--error``.
    """
    parser.add_argument("scene", metavar="SCENE", help="built-in scene name or path to a .toml scene file")
    parser.add_argument("--set", dest="overrides", metavar="KEY=VALUE", action="append", default=[],
                        help="override a scene field, value in TOML syntax (repeatable), "
                             "e.g. physics.C=0.5, sizes.values=[0.4,1.0], numerics.limiter=minmod")
    if one_method:
        _add_method_arguments(parser)
    if accuracy:
        _add_accuracy_arguments(parser)
    parser.add_argument("--quiet", "-q", action="store_true", help="print nothing but errors")


def _add_method_arguments(parser) -> None:
    """``--method`` and the settings of that one method's run."""
    parser.add_argument("--method", default="tvd", help="integrator (see 'polyseg methods'); default tvd")
    parser.add_argument("--rtol", type=float, help="relative tolerance (adaptive methods only)")
    parser.add_argument("--atol", type=float, help="absolute tolerance (adaptive methods only)")
    parser.add_argument("--cfl", type=float, help="CFL fraction of the stable step (explicit TVD methods)")
    parser.add_argument("--backend", choices=_integrators.BACKENDS,
                        help="array library of the RHS for cvode, cvode-gmres and scipy-*; default auto")


def _add_accuracy_arguments(parser) -> None:
    """``--error E [--space]`` and ``--estimate-error``; ``--method`` takes ``auto``."""
    parser.set_defaults(method=None)
    for action in parser._actions:
        if action.dest == "method":
            action.help = ("integrator (see 'polyseg methods'), or auto: chosen from the scene, falling back to "
                           "the next candidate when one fails; default tvd, with --error the cheapest predicted")
    parser.add_argument("--error", type=float, metavar="E",
                        help="the error wanted (max over the outputs of |phi|'s time error): method (unless "
                             "--method names one) and tolerance chosen for the least predicted cost, checked by "
                             "an estimate and tightened once if it missed")
    parser.add_argument("--space", action="store_true",
                        help="with --error: choose the grid's nz too, so that time and space errors together meet it")
    parser.add_argument("--estimate-error", action="store_true",
                        help="estimate the run's time and space errors (extra runs; their cost is printed)")


def accuracy_settings(args) -> dict:
    """The keywords of :func:`~polyseg_mol.solve` that ``run``'s accuracy options give, checked before any work.

    Raises
    ------
    ValueError
        ``--error`` not a positive finite number; ``--space`` without
        ``--error``; ``--rtol`` or ``--cfl`` with ``--error`` (which
        chooses the tolerance); an unknown ``--method``.
    """
    import math

    if args.method not in (None, "auto"):
        _integrators.get_integrator(args.method)
    if args.error is None:
        if args.space:
            raise ValueError("--space: chooses the grid for a requested error; give --error with it")
        return {"estimate_error": bool(args.estimate_error)}
    if not (math.isfinite(args.error) and args.error > 0):
        raise ValueError(f"--error: must be a positive finite number, got {args.error!r}")
    for name in ("rtol", "cfl"):
        if getattr(args, name) is not None:
            raise ValueError(f"--{name}: --error chooses the method's tolerance; give one or the other")
    return {"error": args.error, "space": bool(args.space), "estimate_error": bool(args.estimate_error)}


def parse_value(text: str):
    """Parse a ``--set`` value as a TOML value, falling back to the bare string.

    Parameters
    ----------
    text : str
        The text after ``=``, e.g. ``"0.5"``, ``"[0.4, 1.0]"``, ``"minmod"``.

    Returns
    -------
    object
        The TOML value (int, float, bool, str, list, table), or ``text`` itself
        when it is not a single valid TOML value.
    """
    try:
        parsed = tomllib.loads(f"v = {text}")
    except tomllib.TOMLDecodeError:
        return text
    if set(parsed) != {"v"}:  # e.g. a value smuggling in a second key
        return text
    return parsed["v"]


def parse_overrides(items) -> dict:
    """Turn ``["key=value", ...]`` into a dict of dotted keys to parsed values.

    Parameters
    ----------
    items : iterable of str
        The ``--set`` arguments.

    Returns
    -------
    dict

    Raises
    ------
    ValueError
        If an item has no ``=`` or an empty key.
    """
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ValueError(f"--set: expected KEY=VALUE (e.g. physics.C=0.5), got {item!r}")
        out[key] = parse_value(value.strip())
    return out


def load_scene(spec: str) -> Scene:
    """A built-in scene by name, or a scene read from a TOML file path.

    Parameters
    ----------
    spec : str
        Built-in name (``polyseg scenes``) or path to a ``.toml`` file.  A
        spec ending in ``.toml`` or holding a path separator is a path; else a
        built-in name wins over a file of the same name.

    Returns
    -------
    Scene
    """
    path = Path(spec)
    looks_like_path = spec.endswith(".toml") or os.sep in spec or bool(os.altsep and os.altsep in spec)
    if looks_like_path or (spec not in builtin_scenes() and path.is_file()):
        return Scene.from_toml(path)
    return Scene.builtin(spec)


def scene_from(args) -> Scene:
    """The scene of a command's ``SCENE`` argument with its ``--set`` overrides applied."""
    scene = load_scene(args.scene)
    overrides = parse_overrides(args.overrides)
    return scene.override(overrides) if overrides else scene


def output_file(path, option: str, kind: str = "dataset") -> Path:
    """``path`` checked as a new ``kind`` file (:func:`check_writable`, and a suffix that holds ``kind``)."""
    path = check_writable(path, option)
    try:
        format_for(path, kind)
    except ValueError as exc:
        raise ValueError(f"{option}: {exc}") from None
    return path


def figure_file(path, option: str) -> Path:
    """``path`` checked as a new figure file: writable, with an extension matplotlib writes."""
    path = check_writable(path, option)
    from ..io.plotting import figure_format  # imports matplotlib: only when a figure is asked for

    try:
        figure_format(path)
    except ValueError as exc:
        raise ValueError(f"{option}: {exc}") from None
    return path
