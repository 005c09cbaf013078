"""The ``polyseg`` command: run, plot and study scenes from the shell (``docs/cli.md``).

``_main`` holds the parser and the run, plot, scenes, methods and cache
commands, ``_studies`` the study commands, ``_common`` what they share
(scene options and loading, ``--set`` overrides, output checks) and
``_signals`` the Ctrl-C / SIGTERM handling.
"""

from typing import TYPE_CHECKING

from .._lazy import lazy

__all__ = ["load_scene", "main", "parse_overrides", "parse_value"]

__getattr__, __dir__ = lazy(__name__, {"load_scene": "._common", "parse_overrides": "._common",
                                       "parse_value": "._common", "main": "._main"})

if TYPE_CHECKING:
    from ._common import load_scene, parse_overrides, parse_value
    from ._main import main
