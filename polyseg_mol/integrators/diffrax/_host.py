"""Per-run state for host callbacks made from inside compiled programs.

A compiled program cannot close over a run's progress callback or counters
(they would be baked into the cached program), so a run registers itself
for its duration and passes its integer token to the program as an argument;
callbacks look the run up by that token.  Concurrent runs get distinct
tokens and never see each other's callbacks.
"""

from __future__ import annotations

import contextlib
import itertools
import math
import threading

_lock = threading.Lock()
_active: dict[int, object] = {}
_tokens = itertools.count(1)


@contextlib.contextmanager
def registered(run):
    """Register ``run`` (with ``counts`` and ``progress``) while the block runs; yield its token."""
    with _lock:
        token = next(_tokens)
        _active[token] = run
    try:
        yield token
    finally:
        with _lock:
            _active.pop(token, None)


def _run(token):
    with _lock:
        return _active.get(int(token))


def count(key):
    """A callback ``cb(token, *_)`` that adds one to ``counts[key]`` of the token's run."""

    def callback(token, *_):
        run = _run(token)
        if run is not None:
            with _lock:
                run.counts[key] = run.counts.get(key, 0) + 1

    return callback


def progress(token, t):
    """Call the progress callback of the token's run with time ``t``."""
    run = _run(token)
    if run is not None and run.progress is not None:
        run.progress(float(t), math.nan)
