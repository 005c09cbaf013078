"""Progress of a run and of a study: what a callback receives, and the tqdm bars that draw it.

:class:`Progress` is the one argument of a ``progress=`` callback of
:func:`polyseg_mol.solve`: the time the run has reached (a ``float``), with
the last step size, the end time and the steps taken as attributes.
:class:`TimeBar` draws those reports as a tqdm bar (``tqdm.auto``: a widget
in a notebook, a line on stderr elsewhere); ``solve(progress=True)`` and
``polyseg run`` use it.  :func:`point_counter` is the studies' bar over
points.  tqdm is imported only when a bar is made.
"""

from __future__ import annotations

import math
import sys
import time


class Progress(float):
    """A progress report: the time ``t`` a run has reached, as a float, with its context.

    A ``progress=`` callback of :func:`polyseg_mol.solve` is called with one
    such report, ``progress(p)``, after each step (the TVD loops and the
    one-step adaptive methods) or every so often (the compiled loops).  It
    compares and computes as the plain time, so ``progress=times.append``
    collects the times; the rest is read from its attributes.

    Attributes
    ----------
    t : float
        The time reached (``float(p)``).
    dt : float
        The size of the last step; nan where a compiled diffrax solve reports
        from inside its program (it knows ``t`` only).
    t_end : float
        The time the run ends at.
    steps : int or None
        Steps taken so far; None where ``dt`` is nan.
    """

    __slots__ = ("dt", "t_end", "steps")

    def __new__(cls, t: float, dt: float, t_end: float, steps: int | None):
        self = super().__new__(cls, t)
        self.dt, self.t_end, self.steps = float(dt), float(t_end), steps
        return self

    @property
    def t(self) -> float:
        """The time reached, a plain float."""
        return float(self)

    def __reduce__(self):
        return (Progress, (float(self), self.dt, self.t_end, self.steps))

    def __repr__(self) -> str:
        return f"Progress(t={float(self)!r}, dt={self.dt!r}, t_end={self.t_end!r}, steps={self.steps!r})"


def _is_tty(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):
        return False


def describe(p: Progress) -> str:
    """The bar's text: ``t`` of ``t_end`` and, when the step size is known, the steps left at it."""
    t = float(p)
    text = f"t = {t:.4g} / {p.t_end:.4g}"
    if p.dt > 0:
        text += f"  dt = {p.dt:.2e}, ~{max(p.t_end - t, 0.0) / p.dt:.2g} steps to go"
    return text


class TimeBar:
    """A tqdm bar over a run's time ``[0, t_end]``, fed :class:`Progress` reports.

    Parameters
    ----------
    t_end : float
        End time of the run (100 %).
    stream : file-like, optional
        Where to draw; default ``sys.stderr``.
    enabled : bool
        False draws nothing (``--quiet``).
    terminal_only : bool
        Draw only when ``stream`` is a terminal (the command line: pipes, log
        files and tests see nothing).  ``solve(progress=True)`` draws wherever
        it was asked to, a notebook included.
    delay : float
        Seconds of run time before the bar first appears, so short runs draw nothing.
    interval : float
        Minimum seconds between redraws; reports in between cost a clock read.

    Notes
    -----
    The bar shows the percentage of ``t_end`` and, after it, ``t`` of
    ``t_end``, the last step size and the steps to go at that size (tqdm's
    description, the one text field that a notebook widget shows too).  It is
    erased when closed; use it as a context manager so that this happens
    also when the run fails::

        with TimeBar(scene.t_end) as bar:
            result = solve(scene, progress=bar)
    """

    def __init__(self, t_end: float, stream=None, *, enabled: bool = True, terminal_only: bool = False,
                 delay: float = 0.5, interval: float = 0.1):
        self.t_end = float(t_end)
        stream = sys.stderr if stream is None else stream
        self.active = bool(enabled) and (not terminal_only or _is_tty(stream))
        self.interval = interval
        self._last = -math.inf
        self._bar = None
        if self.active:
            from tqdm.auto import tqdm

            self._bar = tqdm(total=self.t_end, file=stream, delay=delay, leave=False, dynamic_ncols=True,
                             bar_format="{percentage:5.1f}%|{bar}| {desc}", mininterval=interval)

    def __call__(self, p: Progress) -> None:
        """Show report ``p`` (a :class:`Progress`, or a plain time)."""
        bar = self._bar
        if bar is None:
            return
        now = time.perf_counter()
        if now - self._last < self.interval:
            return
        self._last = now
        if not isinstance(p, Progress):
            p = Progress(p, math.nan, self.t_end, None)
        bar.set_description_str(describe(p), refresh=False)
        bar.update(min(max(float(p), 0.0), self.t_end) - bar.n)

    def close(self) -> None:
        """Erase the bar, if one was drawn."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self) -> TimeBar:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def point_counter(total: int, progress=True, initial: int = 0):
    """A tqdm bar over the ``total`` points of a study, on stderr, drawn on a terminal only.

    ``progress`` is False (no bar), True, or a label shown before the bar;
    ``initial`` points are already done (loaded from a store).  Call
    ``update(1)`` per finished point and ``close()`` at the end.
    """
    from tqdm import tqdm

    label = progress if isinstance(progress, str) else None
    return tqdm(total=total, initial=initial, desc=label, unit="point", file=sys.stderr, leave=False,
                dynamic_ncols=True, disable=None if progress else True)
