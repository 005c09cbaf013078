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
#: Longest the error-estimate and choice rows may be: with them a result's ``repr`` stays under 1,000 characters.
MAX_RECORD_TEXT = 80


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


def result_title(result) -> str:
    """``Result 'scene' by method (backend)``: the first line of a result's summary."""
    return f"Result {result.scene.name!r} by {result.method} ({result.backend})"


def result_rows(result) -> list[tuple[str, str]]:
    """The rows of a result's summary: grid, output times and steady time, invariants, statistics, options.

    Reads a :class:`~polyseg_mol.Result` by its attributes (this layer knows no result); the
    invariants are left out of a result without outputs, and statistics a method does not count.
    """
    rows = [("grid", f"nz {result.scene.nz} x ns {result.scene.n_sizes}")]
    times = f"{len(result.t)} outputs ({abbreviated(result.t)})" if len(result.t) else "no outputs"
    if result.t_steady is not None:
        times += f"; steady at t = {number(result.t_steady)}"
    elif result.closest_steady is not None:
        criterion, when = result.closest_steady
        times += f"; not steady, closest criterion {number(criterion)} at t = {number(when)}"
    rows.append(("times", times))
    if len(result.t):
        inv = result.invariants
        rows.append(("invariants", f"mass error {number(inv['mass_error'])}, partition error "
                     f"{number(inv['partition_error'])}, min phi {number(inv['min_phi'])} "
                     f"(relative {number(inv['min_phi_relative'])})"))
    stats = result.stats
    counts = []
    if stats.get("steps") is not None:
        counts.append(f"{stats['steps']} steps ({stats.get('rejected_steps') or 0} rejected)")
    for key in ("rhs_evals", "jac_evals", "linear_solves"):
        if stats.get(key):
            counts.append(f"{stats[key]} {key.replace('_', ' ')}")
    if stats.get("wall_time") is not None:
        counts.append(f"wall time {stats['wall_time']:.3g} s")
    if stats.get("compile_time"):
        counts.append(f"compile time {stats['compile_time']:.3g} s")
    rows.append(("stats", ", ".join(counts) or "none"))
    if result.options:
        rows.append(("options", ", ".join(f"{k}={v!r}" for k, v in result.options.items())))
    if getattr(result, "error_estimate", None) is not None:
        rows.append(("error", shorten(estimate_text(result.error_estimate), MAX_RECORD_TEXT)))
    if getattr(result, "choice", None) is not None:
        rows.append(("choice", shorten(choice_text(result.choice), MAX_RECORD_TEXT)))
    return rows


def estimate_text(estimate) -> str:
    """An :class:`~polyseg_mol.ErrorEstimate` in a few words: each part's number (or that it has none)
    and the norm; ``str`` of the estimate says how each was obtained."""
    parts = [f"{name} {'no estimate' if part.value is None else number(part.value)}"
             for name, part in (("time", estimate.time), ("space", estimate.space)) if part is not None]
    return f"{', '.join(parts) or 'no parts'} ({estimate.norm} norm)"


def choice_text(choice) -> str:
    """A :class:`~polyseg_mol.MethodChoice` in a few words: the request, the method chosen and each
    attempt's method and status; ``str`` of the choice gives the reasons and messages."""
    target = "" if choice.target is None else f" {number(choice.target)}"
    tried = ", ".join(f"{a.method} {a.status}" for a in choice.attempts)
    return f"{choice.request}{target}: {choice.method}" + (f" (attempts: {tried})" if tried else "")
