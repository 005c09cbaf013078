"""The ``polyseg`` command: run, plot and study scenes from the shell (``docs/cli.md``)."""

from ._main import load_scene, main, parse_overrides, parse_value

__all__ = ["load_scene", "main", "parse_overrides", "parse_value"]
