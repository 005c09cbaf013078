"""Signals in the command line: SIGTERM handled like Ctrl-C, and work that signals can interrupt.

A signal ends a run at once, even inside a compiled program, because the work runs in a daemon
thread (:func:`interruptible`) while the main thread waits.  The price is a thread that may still be
inside an XLA call when the command returns.  Ordinary interpreter finalisation cannot end such a
thread safely: when the call returns and the thread asks for the GIL, CPython ends it with
``pthread_exit``, whose forced unwinding through XLA's ``noexcept`` C++ frames calls
``std::terminate`` (``terminate called after throwing an instance of ''`` / ``FATAL: exception not
rethrown``), and the process dies of SIGABRT instead of exiting with the command's code.
:func:`exit_status` is therefore what the process entry points return: it ends the process with
``os._exit`` when such a thread is left, so that finalisation never runs beside it.
"""

from __future__ import annotations

import os
import signal
import sys
import threading

#: one event per call of :func:`interruptible` whose work has not ended; the event is set when it ends
_unfinished: set[threading.Event] = set()


def interruptible(work):
    """``work()`` in a daemon thread while this one waits, so that Ctrl-C and SIGTERM are handled
    within a fraction of a second even inside a compiled program (where the main thread would not
    run a signal handler until the program returns); the process then exits through
    :func:`exit_status`, the thread with it.

    The wait is on an event that the work sets when it ends, not on ``Thread.join``: in Python 3.11 a
    ``join`` that Ctrl-C interrupts marks the still running thread as stopped (``is_alive()`` then
    says False), and :func:`work_left_running` must not be misled."""
    box = {}
    done = threading.Event()

    def target():
        try:
            box["value"] = work()
        except BaseException as exc:  # noqa: BLE001 -- re-raised in the caller's thread
            box["error"] = exc
        finally:
            _unfinished.discard(done)
            done.set()

    _unfinished.add(done)
    threading.Thread(target=target, name="polyseg-solve", daemon=True).start()
    while not done.wait(0.1):
        pass
    if "error" in box:
        raise box["error"]
    return box["value"]


def work_left_running() -> bool:
    """Whether the work of an interrupted :func:`interruptible` is still running in its thread."""
    return bool(_unfinished)


def exit_status(code: int) -> int:
    """``code``, the exit status of a process entry point, after making the exit safe.

    When an interrupted :func:`interruptible` left its thread running (possibly inside an XLA
    call), stdout and stderr are flushed and the process ends here with ``os._exit(code)``:
    interpreter finalisation beside that thread would abort the process (see the module
    docstring).  Only for the process entry points (``polyseg``, ``python -m polyseg_mol``), never
    for ``main()`` called inside another program.
    """
    if work_left_running():
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):  # a closed pipe or stream: nothing more can be said
                pass
        os._exit(code)
    return code


class Terminated(BaseException):
    """SIGTERM, raised where the process is, so that writes unwind as for Ctrl-C."""


def terminate(signum, frame):
    raise Terminated


def on_sigterm(handler):
    """Install ``handler`` for SIGTERM (main thread only); return the one it replaces."""
    if handler is None or threading.current_thread() is not threading.main_thread():
        return None
    return signal.signal(signal.SIGTERM, handler)
