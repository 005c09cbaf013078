"""Attributes of a package imported when first asked for (PEP 562), so that importing it loads nothing else.

A package's ``__init__`` lists where each public name lives and takes the
module ``__getattr__`` and ``__dir__`` from :func:`lazy`; the same names are
imported under ``if TYPE_CHECKING:`` for type checkers and the API
documentation, which read the source and never run it.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys


def lazy(package: str, names: dict[str, str], modules: dict[str, str] | None = None):
    """The ``__getattr__`` and ``__dir__`` of ``package`` that import its public names on first use.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    names : dict
        Public name -> the module (relative to ``package``) that defines it.
    modules : dict, optional
        Public name -> the module (relative to ``package``) that is the attribute itself.

    Returns
    -------
    tuple of callable
        ``(__getattr__, __dir__)``, to assign in the package's namespace.
        A name once resolved is stored in the package, so that later uses
        cost a plain attribute look-up.  Any other submodule is imported
        when asked for, as an eager ``__init__`` would have made it an
        attribute.
    """
    modules = modules or {}

    def __getattr__(name):
        if name in names:
            value = getattr(importlib.import_module(names[name], package), name)
        elif name in modules:
            value = importlib.import_module(modules[name], package)
        elif not name.startswith("__") and importlib.util.find_spec(f"{package}.{name}"):
            value = importlib.import_module(f"{package}.{name}")  # a submodule, as after an eager import
        else:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        setattr(sys.modules[package], name, value)
        return value

    def __dir__():
        return sorted({*vars(sys.modules[package]), *names, *modules})

    return __getattr__, __dir__
