"""Progress bars, drawn on a terminal only.

:class:`ProgressBar` is handed to :func:`polyseg_mol.solve` as
``progress=``; the integrators call it with the current time ``t``.  Nothing
is written unless the stream is a TTY, and only once the run has taken longer
than ``delay`` seconds, so short runs, pipes, log files and tests see no
output at all.  :func:`point_counter` is the studies' bar over points (tqdm).
"""

from __future__ import annotations

import math
import sys
import time


def _is_tty(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):
        return False


class ProgressBar:
    """Percentage of ``t_end`` reached, redrawn in place on one line.

    Parameters
    ----------
    t_end : float
        End time of the run (100 %).
    stream : file-like, optional
        Where to draw; default ``sys.stderr``.  Nothing is drawn when it is not
        a TTY (or when ``enabled`` is False).
    enabled : bool
        Set False to switch the bar off (``--quiet``).
    delay : float
        Seconds of run time before the bar first appears.
    interval : float
        Minimum seconds between redraws.
    width : int
        Number of characters of the bar itself.

    Notes
    -----
    Use it as a context manager so that the line is cleared at the end, also
    when the run fails::

        with ProgressBar(scene.t_end) as bar:
            result = solve(scene, progress=bar)
    """

    def __init__(self, t_end: float, stream=None, *, enabled: bool = True, delay: float = 0.5,
                 interval: float = 0.1, width: int = 30):
        self.t_end = float(t_end)
        self.stream = sys.stderr if stream is None else stream
        self.active = bool(enabled) and _is_tty(self.stream)
        self.delay = delay
        self.interval = interval
        self.width = width
        self._start = time.perf_counter()
        self._last = -float("inf")
        self._drawn = False

    def __call__(self, t: float, dt: float = math.nan) -> None:
        """Report that the run has reached time ``t`` with a last step of ``dt``.

        Parameters
        ----------
        t : float
            Current time of the integrator.
        dt : float, optional
            Size of the last step; when given, the line shows it and the steps
            that remain at that size.
        """
        if not self.active:
            return
        now = time.perf_counter()
        if now - self._start < self.delay or now - self._last < self.interval:
            return
        self._last = now
        frac = min(max(float(t) / self.t_end, 0.0), 1.0) if self.t_end > 0 else 1.0
        filled = int(round(frac * self.width))
        bar = "#" * filled + "-" * (self.width - filled)
        line = f"\r[{bar}] {100 * frac:5.1f}%  t = {float(t):.4g} / {self.t_end:.4g}"
        if dt > 0:
            line += f"  dt = {dt:.2e}, ~{max(self.t_end - t, 0.0) / dt:.2g} steps to go"
        self._write(line)
        self._drawn = True

    def close(self) -> None:
        """Erase the bar's line, if one was drawn."""
        if self._drawn:
            self._write("\r" + " " * (self.width + 80) + "\r")
            self._drawn = False

    def _write(self, text: str) -> None:
        try:
            self.stream.write(text)
            self.stream.flush()
        except (OSError, ValueError):  # closed or broken stream: stop drawing
            self.active = False

    def __enter__(self) -> ProgressBar:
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
