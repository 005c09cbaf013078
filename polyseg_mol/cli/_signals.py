"""Signals in the command line: SIGTERM handled like Ctrl-C, and work that signals can interrupt."""

from __future__ import annotations

import signal
import threading


def interruptible(work):
    """``work()`` in a daemon thread while this one waits, so that Ctrl-C and SIGTERM are handled
    within a fraction of a second even inside a compiled program (where the main thread would not
    run a signal handler until the program returns); the process then exits, the thread with it."""
    box = {}

    def target():
        try:
            box["value"] = work()
        except BaseException as exc:  # noqa: BLE001 -- re-raised in the caller's thread
            box["error"] = exc

    thread = threading.Thread(target=target, name="polyseg-solve", daemon=True)
    thread.start()
    while thread.is_alive():
        thread.join(0.1)
    if "error" in box:
        raise box["error"]
    return box["value"]


class Terminated(BaseException):
    """SIGTERM, raised where the process is, so that writes unwind as for Ctrl-C."""


def terminate(signum, frame):
    raise Terminated


def on_sigterm(handler):
    """Install ``handler`` for SIGTERM (main thread only); return the one it replaces."""
    if handler is None or threading.current_thread() is not threading.main_thread():
        return None
    return signal.signal(signal.SIGTERM, handler)
