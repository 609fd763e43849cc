"""A pool of spawned worker processes that survives its workers.

Each worker runs one episode at a time in its own process (and so its own physics client).
A worker that dies, or an episode that passes its wall-time limit, becomes an `error`
result for that episode; the worker is replaced and the run goes on.
"""

from __future__ import annotations

import multiprocessing
import os
import time
import traceback
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from typing import Any

# An episode is single-threaded work: a worker's BLAS (numpy's OpenBLAS) must not start one thread per
# core beside the other workers (as Ray does for its workers; on this machine's small arrays the effect
# was within the run-to-run noise of `testbed bench --scaling`).
SINGLE_THREADED = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def worker_environment() -> dict[str, str]:
    """The variables a worker starts with: SINGLE_THREADED, except where the user has set them."""
    return {k: v for k, v in SINGLE_THREADED.items() if k not in os.environ}


@dataclass(frozen=True)
class Outcome:
    job: Any
    ok: bool
    value: Any  # the function's return value, or an error message


_STARTED = "started"  # a worker's word that it has the job and begins it


def _watch_parent(parent_pid: int) -> None:
    """End this worker when its parent is gone (killed with SIGKILL, say): no orphaned episodes."""
    while True:
        time.sleep(1.0)
        if os.getppid() != parent_pid:
            os._exit(1)


def _worker_main(conn: Connection, function: Callable[[Any], Any], parent_pid: int) -> None:
    import signal
    import threading

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole group: the parent stops the workers

    threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True).start()
    while True:
        try:
            job = conn.recv()
        except EOFError:
            return
        if job is None:
            return
        conn.send(_STARTED)  # the episode's wall-time limit counts from here, not from the worker's own start-up
        try:
            conn.send((True, function(job)))
        except Exception as exc:  # noqa: BLE001 - everything the episode raised goes back as a message
            conn.send((False, f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=5)}"))


class _Worker:
    def __init__(self, context: Any, function: Callable[[Any], Any]) -> None:
        self.conn, child = context.Pipe()
        self.process = context.Process(target=_worker_main, args=(child, function, os.getpid()), daemon=True)
        added = worker_environment()
        os.environ.update(added)  # a spawned child takes the environment as it is at start(), and only then
        try:
            self.process.start()
        finally:
            for key in added:
                del os.environ[key]
        child.close()
        self.job: Any = None
        self.started: float | None = None  # when the worker began its job (its word, after its imports)

    def give(self, job: Any) -> None:
        self.job = job
        self.started = None
        self.conn.send(job)

    def over(self, wall_limit_s: float | None) -> bool:
        return wall_limit_s is not None and self.started is not None and time.monotonic() - self.started > wall_limit_s

    def stop(self, force: bool = False) -> None:
        try:
            if force:
                self.process.kill()
            else:
                self.conn.send(None)
        except (OSError, ValueError):
            pass
        self.process.join(timeout=5)
        if self.process.is_alive():
            self.process.kill()
            self.process.join(timeout=5)
        self.conn.close()


def run_jobs(function: Callable[[Any], Any], jobs: Iterable[Any], *, workers: int,
             wall_limit_s: float | None = None) -> Iterator[Outcome]:
    """Yield an Outcome per job as each finishes (in completion order).

    `function` must be importable by name (the spawn start method pickles it by reference).
    """
    context = multiprocessing.get_context("spawn")
    pending = list(jobs)
    pending.reverse()
    pool = [_Worker(context, function) for _ in range(max(1, min(workers, len(pending))))] if pending else []
    try:
        while pending or any(w.job is not None for w in pool):
            for i, w in enumerate(pool):
                if w.job is None and pending:
                    if not w.process.is_alive():  # died while idle: replace it before handing out work
                        w.stop(force=True)
                        pool[i] = w = _Worker(context, function)
                    job = pending.pop()
                    try:
                        w.give(job)
                    except OSError:
                        w.job = None
                        pending.append(job)
                        w.stop(force=True)
                        pool[i] = _Worker(context, function)
            busy = [w for w in pool if w.job is not None]
            ready = wait([w.conn for w in busy] + [w.process.sentinel for w in busy], timeout=0.5)
            for i, w in enumerate(pool):
                if w.job is None:
                    continue
                outcome: Outcome | None = None
                replace = False
                if w.conn in ready:
                    try:
                        while outcome is None and w.conn.poll():  # its word that it started, then perhaps its result
                            message = w.conn.recv()
                            if message == _STARTED:
                                w.started = time.monotonic()
                            else:
                                outcome = Outcome(w.job, *message)
                    except (EOFError, OSError):
                        pass  # died mid-send: handled as a dead worker below
                if outcome is None and not w.process.is_alive():
                    w.process.join(timeout=1)
                    outcome = Outcome(w.job, False, f"the worker process died (exit code {w.process.exitcode})")
                    replace = True
                elif outcome is None and w.over(wall_limit_s):
                    outcome = Outcome(w.job, False, f"wall-time limit of {wall_limit_s:g} s passed; worker stopped")
                    replace = True
                if outcome is None:
                    continue
                if replace:
                    w.stop(force=True)
                    pool[i] = _Worker(context, function)
                else:
                    w.job = None
                yield outcome
    finally:
        for w in pool:
            w.stop(force=w.job is not None)
