"""Short text and HTML summaries of scenes and results, for the terminal and notebooks.

A summary is a title and a few ``(label, text)`` rows; :func:`text_summary`
lays them out as a few lines for ``repr`` and :func:`html_summary` as a small
HTML table for ``_repr_html_`` (Jupyter's rich display), every text escaped.
Long values (names, lists of times) are shortened here, so that a summary
stays short whatever the size of the run it describes.
"""

from __future__ import annotations

import html

#: Longest a name or a row's text may be before it is cut with an ellipsis.
MAX_TEXT = 120


def shorten(text: str, limit: int = MAX_TEXT) -> str:
    """``text`` cut to at most ``limit`` characters, ending in ``...`` when cut."""
    text = str(text)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def number(x) -> str:
    """A float in four significant figures, ``%g`` style (``25``, ``0.007``, ``1.23e-15``)."""
    return f"{float(x):.4g}"


def abbreviated(values, head: int = 3, tail: int = 2) -> str:
    """Numbers joined by commas, the middle replaced by ``...`` when there are more than ``head + tail + 1``."""
    values = [number(v) for v in values]
    if len(values) > head + tail + 1:
        values = [*values[:head], "...", *values[-tail:]]
    return ", ".join(values)


def text_summary(title: str, rows) -> str:
    """``<title`` then one indented ``label: text`` line per row, closed by ``>``."""
    lines = [f"<{shorten(title)}", *(f"  {label}: {shorten(text)}" for label, text in rows)]
    return "\n".join(lines) + ">"


def html_summary(title: str, rows) -> str:
    """The rows as a two-column HTML table captioned by ``title``; all text HTML-escaped."""
    body = "".join(f"<tr><th style=\"text-align: left\">{html.escape(label)}</th>"
                   f"<td style=\"text-align: left\">{html.escape(shorten(text))}</td></tr>"
                   for label, text in rows)
    return (f"<table class=\"polyseg-summary\"><caption style=\"text-align: left\"><b>"
            f"{html.escape(shorten(title))}</b></caption>{body}</table>")
