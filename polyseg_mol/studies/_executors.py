"""Where the points of a study run: in this process, in local worker processes, or on dask.distributed.

Every executor takes the points to run and calls ``done(k, record)`` as each
finishes (``k`` its position in the list, ``record`` what
:func:`._worker.run_point` returns).  Worker processes contain what a point
does to its process: a point that kills it (a C library calling ``exit``,
e.g. SuperLU_MT on an allocation failure) is recorded as ``crashed`` with
the exit status, one that runs past ``timeout`` seconds as ``timeout`` (with
the time it reached and, at its pace over its last ten seconds, the time it
needed: a worker under a timeout reports its point's progress once a
second), and the worker is replaced; the other points go on.  A worker keeps its imports
and compiled programs from point to point.

The local pool is this module's own rather than pebble's or loky's: each
worker has its own pipe, which carries its point's progress reports as well
as its results and its "ready" (imports done, so a timeout counts the
point's own time).  pebble's ``ProcessPool`` has per-task timeouts and
replaces dead workers, but gives a running task no channel to the parent:
the reports would need one beside it, either a ``multiprocessing.Queue``
shared by the workers, which a worker killed while writing to it (what a
timeout does to the very workers that report) can leave corrupted for the
others, or a pipe handed over with each task, bookkeeping much like this
pool's own; and a worker that dies while starting (the missing ``__main__``
guard) ends the pool as "All workers expired", without its exit status.
loky cannot stop a running task: a timeout would mean restarting the whole
pool.
"""

from __future__ import annotations

import inspect
import math
import multiprocessing
import os
import sys
import time
from collections import deque
from multiprocessing.connection import wait

from ._worker import failed, run_point

POLL = 0.1  # seconds between checks of running points
REPORTS_KEPT = 11  # progress reports of a running point kept to judge its pace (about 10 s)
#: exit status of a spawned worker that met a study while importing the main script (no ``__main__`` guard)
MAIN_GUARD_EXIT = 87


def importing_main_in_worker() -> bool:
    """Whether this process is a spawned worker that is importing the main script right now.

    A spawned process runs the parent's main script again, as module
    ``__mp_main__``, before it takes any work; a study called at the top
    level of that script, outside ``if __name__ == "__main__":``, would
    start its own workers from there.
    """
    if multiprocessing.current_process().name == "MainProcess":  # named before the import, parent_process after
        return False
    frame = inspect.currentframe()
    while frame is not None:
        if frame.f_code.co_name == "<module>" and frame.f_globals.get("__name__") == "__mp_main__":
            return True
        frame = frame.f_back
    return False


def called_function() -> str:
    """The package function the user called (e.g. ``work_precision``): the outermost of this package's frames
    around this call."""
    name, frame = "sweep", inspect.currentframe()
    while frame is not None and frame.f_globals.get("__name__", "").partition(".")[0] == __name__.partition(".")[0]:
        name, frame = frame.f_code.co_qualname, frame.f_back
    return name


def main_guard_message() -> str:
    """Why the workers could not start: the study was called where the main script's import runs it again."""
    script = getattr(sys.modules.get("__main__"), "__file__", None)
    where = f"the script {script}" if script else "the main script"
    return (f"{called_function()}() was called at the top level of {where}: its worker processes are spawned and "
            f"each imports that script again, so call it under 'if __name__ == \"__main__\":' (or pass workers=0)")


class InProcess:
    """Points one after the other in this process (no containment, no timeout)."""

    name = "in-process"

    def __init__(self, timeout=None):
        if timeout is not None:
            raise ValueError("timeout: needs worker processes (workers >= 1 or a dask scheduler)")

    def run(self, points, quantities, done):
        for k, point in enumerate(points):
            done(k, run_point(point, quantities))


def _serve(conn, quantities, reports):
    """A worker process: say it is ready (imports done), then run points from ``conn`` until None;
    with ``reports``, send ``("progress", t, t_end)`` about once a second while a point runs."""
    from .._solve import solve  # noqa: F401 -- what run_point needs, before "ready", so a point's time is its own

    report = (lambda t, t_end: conn.send(("progress", float(t), float(t_end)))) if reports else None
    try:
        conn.send("ready")
        while True:
            point = conn.recv()
            if point is None:
                return
            conn.send(run_point(point, quantities, report))
    except (EOFError, BrokenPipeError, ConnectionResetError):  # the sweep's process is gone
        return


def timeout_message(timeout, reports) -> str:
    """Why a point was stopped, with the time it reached and, at its recent pace, the time it needed.

    ``reports`` are ``(seconds, t, t_end)`` of the point's progress, oldest first.
    """
    message = f"stopped after {timeout:g} s (timeout)"
    if not reports:
        return message
    (e0, t0, _), (e1, t1, t_end) = reports[0], reports[-1]
    message += f" at t = {t1:.4g} of t_end = {t_end:g}"
    pace = (t1 - t0) / (e1 - e0) if e1 > e0 else math.nan
    if pace > 0:
        return message + f"; at its pace over the last {e1 - e0:.0f} s, about {(t_end - t1) / pace:.2g} s more"
    if e1 > e0:
        return message + f"; no progress over the last {e1 - e0:.0f} s"
    return message


class _Worker:
    def __init__(self, context, quantities, reports):
        self.conn, child = context.Pipe()
        self.process = context.Process(target=_serve, args=(child, quantities, reports), daemon=True)
        self.process.start()
        child.close()
        self.task = None
        self.started = 0.0
        self.ready = False
        self.reports = deque(maxlen=REPORTS_KEPT)

    def give(self, k, point):
        self.conn.send(point)
        self.task, self.started = k, time.perf_counter()
        self.reports.clear()

    def stop(self, kill=False):
        if kill:
            self.process.kill()
        else:
            try:
                self.conn.send(None)
            except (BrokenPipeError, OSError):
                pass
        self.process.join(5)
        if self.process.is_alive():
            self.process.kill()
            self.process.join()
        self.conn.close()


class Processes:
    """``workers`` local processes (spawned, so JAX's threads are never forked)."""

    name = "processes"

    def __init__(self, workers=None, timeout=None, fresh=False):
        self.workers = workers or os.cpu_count() or 1
        self.timeout = math.inf if timeout is None else float(timeout)
        self.fresh = fresh

    def run(self, points, quantities, done):
        context = multiprocessing.get_context("spawn")
        pending = deque(enumerate(points))
        reports = math.isfinite(self.timeout)
        pool = [_Worker(context, quantities, reports) for _ in range(min(self.workers, len(points)))]
        try:
            while pending or any(w.task is not None for w in pool):
                for w in pool:
                    if w.ready and w.task is None and pending:
                        w.give(*pending.popleft())
                ready = wait([w.conn for w in pool] + [w.process.sentinel for w in pool], timeout=POLL)
                for i, w in enumerate(pool):
                    if not w.ready:
                        self._start_up(w, ready)
                        continue
                    if w.task is None:
                        continue
                    record = self._outcome(w, ready)
                    if record is None:
                        continue
                    k, w.task = w.task, None
                    if record["status"] in ("crashed", "timeout") or self.fresh:
                        w.stop(kill=record["status"] in ("crashed", "timeout"))
                        pool[i] = _Worker(context, quantities, reports)
                    done(k, record)
        finally:
            for w in pool:
                w.stop(kill=w.task is not None)

    @staticmethod
    def _start_up(w, ready):
        """Mark ``w`` ready once it says so; a worker that dies starting stops the sweep."""
        if w.conn in ready:
            try:
                w.ready = w.conn.recv() == "ready"
                return
            except (EOFError, OSError):
                pass
        if w.conn in ready or w.process.sentinel in ready:
            w.process.join(5)
            if w.process.exitcode == MAIN_GUARD_EXIT:
                raise RuntimeError(main_guard_message()) from None
            raise RuntimeError(f"a sweep worker process failed to start (exit status {w.process.exitcode}): "
                               "workers are spawned and import the main script, so a script must call "
                               f"{called_function()} under 'if __name__ == \"__main__\":'; or use workers=0")

    def _outcome(self, w, ready):
        """The record of ``w``'s point if it ended (result, crash or timeout), else None."""
        elapsed = time.perf_counter() - w.started
        if w.conn in ready:
            try:
                message = w.conn.recv()
                if not (isinstance(message, tuple) and message[0] == "progress"):
                    return message
                w.reports.append((elapsed, *message[1:]))
                ready = ()
            except (EOFError, OSError):
                pass
        if w.conn in ready or w.process.sentinel in ready:
            w.process.join(1)
            code = w.process.exitcode
            return failed("crashed", f"the worker process died with exit status {code} during this point",
                          elapsed)
        if elapsed > self.timeout:
            return failed("timeout", timeout_message(self.timeout, w.reports), elapsed)
        return None


class Dask:
    """A dask.distributed cluster: ``"local"`` starts a LocalCluster, else the scheduler's address.

    A task whose worker dies is not retried (``allowed-failures = 0``) and is
    recorded as ``crashed``; one past ``timeout`` is recorded as ``timeout``
    and cancelled (a running task cannot be interrupted inside its worker).
    """

    name = "dask"

    def __init__(self, scheduler, workers=None, timeout=None):
        self.scheduler = scheduler
        self.requested = workers
        self.timeout = math.inf if timeout is None else float(timeout)

    def _client(self):
        dask, distributed = dask_modules()
        Client, LocalCluster = distributed.Client, distributed.LocalCluster

        dask.config.set({"distributed.scheduler.allowed-failures": 0})
        if self.scheduler == "local":
            cluster = LocalCluster(n_workers=self.requested or os.cpu_count() or 1, threads_per_worker=1,
                                   processes=True, dashboard_address=None)
            return Client(cluster), cluster
        try:
            return Client(self.scheduler, timeout=30), None
        except OSError as exc:
            raise ValueError(f"scheduler: cannot reach the dask scheduler at {self.scheduler!r}: {exc}") from None

    def run(self, points, quantities, done):
        client, cluster = self._client()
        limit = self.requested or max(1, len(client.scheduler_info()["workers"]))
        pending = deque(enumerate(points))
        running = {}  # at most one point per worker in flight, so that a timeout counts run time
        try:
            while pending or running:
                while pending and len(running) < limit:
                    k, point = pending.popleft()
                    running[client.submit(run_point, point, quantities, pure=False)] = (k, time.perf_counter())
                time.sleep(POLL)
                for f, (k, started) in list(running.items()):
                    elapsed = time.perf_counter() - started
                    if f.done():
                        del running[f]
                        done(k, self._record(f, elapsed))
                    elif elapsed > self.timeout:
                        f.cancel()
                        del running[f]
                        done(k, failed("timeout", f"stopped after {self.timeout:g} s (timeout)", elapsed))
        finally:
            client.close()
            if cluster is not None:
                cluster.close()

    @staticmethod
    def _record(future, elapsed):
        from distributed import KilledWorker

        try:
            return future.result()
        except KilledWorker:
            return failed("crashed", "the dask worker died during this point", elapsed)
        except Exception as exc:  # noqa: BLE001 -- a task error is the point's record
            return failed("error", f"{type(exc).__name__}: {exc}", elapsed)


DASK_EXTRA = "pip install 'polyseg_mol[dask]'"


def dask_modules():
    """``(dask, distributed)``; without them a ValueError naming the extra that installs them.

    dask and distributed are the optional extra ``polyseg_mol[dask]``: only
    ``scheduler=`` needs them, so nothing else imports them.
    """
    try:
        import dask
        import distributed
    except ImportError as exc:
        raise ValueError(f"scheduler: running on dask needs dask and distributed, which are not installed "
                         f"({exc}); install the extra: {DASK_EXTRA}") from exc
    return dask, distributed


def executor(workers=None, scheduler=None, timeout=None, fresh=False):
    """The executor for ``workers`` (0: in this process; None: one process per core) and ``scheduler``."""
    if fresh and (scheduler is not None or workers == 0):
        raise ValueError("fresh: a new process per point needs local worker processes (workers >= 1)")
    if scheduler is None and workers != 0 and importing_main_in_worker():
        # a worker importing a script that calls a study at its top level: leave quietly, the parent
        # sees this exit status and raises one error naming the function and the __main__ guard
        raise SystemExit(MAIN_GUARD_EXIT)
    if scheduler is not None:
        if not isinstance(scheduler, str) or not scheduler:
            raise ValueError(f"scheduler: 'local' or a dask scheduler address, got {scheduler!r}")
        dask_modules()  # refused before any work when the extra is missing
        return Dask(scheduler, workers, timeout)
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 0):
        raise ValueError(f"workers: a number of worker processes >= 0, got {workers!r}")
    if workers == 0:
        return InProcess(timeout)
    return Processes(workers, timeout, fresh)
