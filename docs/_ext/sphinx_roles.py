"""A griffe extension for the API reference: the Sphinx roles of the numpydoc docstrings as code.

The docstrings follow numpydoc, whose cross-references are Sphinx roles
(:class:`~polyseg_mol.Result`, :func:`solve`); mkdocstrings would print them
verbatim.  Each becomes the name it shows in code style: the last dotted part
with ``~``, the target as written (without leading dots) otherwise.
"""

from __future__ import annotations

import re

import griffe

ROLE = re.compile(r":(?:py:)?(?:class|func|meth|mod|data|attr|exc|obj|const):`(~?)\.*([^`]+)`")


def shown(match: re.Match) -> str:
    target = match.group(2)
    return f"`{target.rsplit('.', 1)[-1] if match.group(1) else target}`"


class SphinxRoles(griffe.Extension):
    """Rewrite Sphinx roles in every docstring as inline code."""

    def on_object(self, *, obj, **kwargs) -> None:
        if obj.docstring is not None:
            obj.docstring.value = ROLE.sub(shown, obj.docstring.value)
