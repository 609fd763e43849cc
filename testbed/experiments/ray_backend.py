"""Episodes as Ray tasks on warm worker processes: sweeps on more than one machine.

The same contract as `testbed.experiments.pool.run_jobs`: an `Outcome` per job, in completion
order, and the caller (the parent process) alone writes the results. Ray keeps each worker
process warm across the episodes it runs (imports, per-world caches). A task whose worker dies
(its process is killed, its node leaves the cluster) is run again elsewhere, up to
`max_retries` times; then the episode becomes an error outcome. An exception raised by the
episode itself is not retried: it is the episode's result.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from testbed.errors import UsageError
from testbed.experiments.pool import Outcome, worker_environment

DEFAULT_RETRIES = 2


def _ray() -> Any:
    try:
        import ray
    except ImportError:  # pragma: no cover - ray is installed by make setup
        raise UsageError("--backend ray needs the ray package (pip install 'ray>=2.9,<3')") from None
    return ray


def connect(address: str | None, workers: int) -> bool:
    """Join the cluster at `address` ('auto': the one `ray start` made here), or start a local one.

    Returns whether this call started Ray (and so should shut it down).
    """
    ray = _ray()
    if ray.is_initialized():
        return False
    options: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False, "logging_level": "ERROR",
                               "configure_logging": True}
    # The workers must import the project as this process does (a checkout on PYTHONPATH included).
    env = {"env_vars": {**worker_environment(),
                        **{k: os.environ[k] for k in ("PYTHONPATH", "TESTBED_PLANNER_MODULES") if k in os.environ}}}
    try:
        if address:
            ray.init(address=address, runtime_env=env, **options)
        else:
            ray.init(num_cpus=workers, runtime_env=env, **options)
    except (ConnectionError, ValueError, OSError) as exc:
        raise UsageError(f"--address {address}: cannot join a Ray cluster there ({exc})") from None
    return True


def run_jobs_ray(function: Callable[[Any], Any], jobs: Iterable[Any], *, workers: int,
                 wall_limit_s: float | None = None, address: str | None = None,
                 max_retries: int = DEFAULT_RETRIES) -> Iterator[Outcome]:
    """Yield an Outcome per job as each finishes; `workers` actors (each one CPU) run them."""
    ray = _ray()
    pending = list(jobs)
    if not pending:
        return
    started_here = connect(address, workers)
    try:
        yield from _run(ray, function, pending, workers, wall_limit_s, max_retries)
    finally:
        if started_here:
            ray.shutdown()


def _run_one(function: Callable[[Any], Any], job: Any) -> tuple[bool, Any]:
    import traceback

    try:
        return True, function(job)
    except Exception as exc:  # noqa: BLE001 - everything the episode raised goes back as a message
        return False, f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=5)}"


def _run(ray: Any, function: Callable[[Any], Any], pending: list[Any], workers: int, wall_limit_s: float | None,
         max_retries: int) -> Iterator[Outcome]:
    """One task per episode, at most `workers` (and never more than the cluster's CPUs) in flight.

    Ray keeps each worker process, with its imports and per-world caches, across the tasks it runs;
    a task whose worker or node dies is run again by Ray up to `max_retries` times.
    """
    remote = ray.remote(num_cpus=1, max_retries=max_retries, retry_exceptions=False)(_run_one)
    # No more in flight than the cluster can run: a queued task would count against its wall-time limit.
    workers = max(1, min(workers, int(ray.cluster_resources().get("CPU", workers))))
    queue = list(reversed(pending))
    running: dict[Any, tuple[Any, float]] = {}  # ref -> (job, submitted)
    try:
        while queue or running:
            while queue and len(running) < workers:
                job = queue.pop()
                running[remote.remote(function, job)] = (job, time.monotonic())
            ready, _ = ray.wait(list(running), num_returns=1, timeout=0.5)
            for ref in ready:
                job, _ = running.pop(ref)
                try:
                    ok, value = ray.get(ref)
                except ray.exceptions.TaskCancelledError:
                    continue  # cancelled for its wall-time limit below: reported there
                except ray.exceptions.RayError as exc:  # its worker or node died, more than max_retries times
                    yield Outcome(job, False, f"the worker died running this episode ({max_retries} retries): "
                                              f"{type(exc).__name__}")
                    continue
                yield Outcome(job, ok, value)
            if wall_limit_s is not None:
                now = time.monotonic()
                for ref, (job, submitted) in list(running.items()):
                    if now - submitted > wall_limit_s:
                        running.pop(ref)
                        ray.cancel(ref, force=True)  # ends the worker process; Ray starts another
                        yield Outcome(job, False, f"wall-time limit of {wall_limit_s:g} s passed; worker stopped")
    finally:
        for ref in running:
            ray.cancel(ref, force=True)
