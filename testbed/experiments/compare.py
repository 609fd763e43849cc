"""`testbed compare`: every planner on a suite of worlds, into a database and a report.

Episodes run in spawned worker processes (testbed.experiments.pool); only this parent process writes
the results database, one committed row per episode, so a run that is stopped at any
moment and started again does just the episodes that are missing.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

from planners.registry import Registry, unknown_name_message
from testbed.episode.envs import in_pybullet
from testbed.episode.runner import check_model, resolve_planner
from testbed.errors import UsageError
from testbed.experiments.jobs import (
    EPISODE_WALL_LIMIT_S,
    EpisodeJob,
    error_row,
    execute,
    library_versions,
    make_jobs,
    video_name,
)
from testbed.experiments.pool import run_jobs
from testbed.results.store import ResultsDB, folder_lock
from testbed.scenario.library import PAPER_SCENES, bundled_worlds, resolve_world
from testbed.scenario.robots import get_robot
from testbed.scenario.shapes import check_placement
from testbed.scenario.world import load_world

DEFAULT_PLANNERS = ("apf", "apf-improved", "apf-tangential", "rrtstar")
DEFAULT_SEEDS = 3
VIDEO_MODES = ("all", "failures", "none")


@dataclass(frozen=True)
class CompareRequest:
    """What `testbed compare` was asked to do (the command line's options, typed)."""

    worlds: tuple[str, ...] = ()  # names or files; empty: the paper suite
    planners: tuple[str, ...] = DEFAULT_PLANNERS
    robot: str = "husky"
    seeds: int = DEFAULT_SEEDS
    workers: int = 1
    model: str = "pybullet"
    params: tuple[str, ...] = ()  # [PLANNER:]NAME=VALUE
    out: Path = Path("reports/compare")
    video: str = "failures"
    backend: str = "local"
    address: str | None = None


class Progress:
    """A bar with counts and ETA on a terminal; plain lines in a log otherwise."""

    def __init__(self, total: int, stream: Any = None) -> None:
        self.total = total
        self.done = 0
        self.errors = 0
        self.started = time.monotonic()
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        if self.tty and total:  # at once: a long first episode must not look like a hang
            self._draw(0.0)

    def update(self, job: EpisodeJob, row: dict[str, Any]) -> None:
        self.done += 1
        self.errors += row.get("outcome") == "error"
        elapsed = time.monotonic() - self.started
        rate = self.done / elapsed if elapsed > 0 else 0.0
        if self.tty:
            self._draw(rate)
            if self.done == self.total:
                self.stream.write("\n")
        else:
            self.stream.write(f"[{self.done}/{self.total}] {job.world_name} {job.planner} seed {job.seed}: "
                              f"{row.get('outcome')} ({row.get('wall_time_s') or 0:.1f} s wall; "
                              f"{rate:.2f} episodes/s, ETA {self._eta(rate)})\n")
        self.stream.flush()

    def _eta(self, rate: float) -> str:
        return _duration((self.total - self.done) / rate) if rate > 0 else "-"

    def _draw(self, rate: float) -> None:
        width = 30
        filled = int(width * self.done / max(self.total, 1))
        self.stream.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} episodes, "
                          f"{rate:.2f}/s, {self.errors} errors, ETA {self._eta(rate)}   ")
        self.stream.flush()


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    return f"{seconds // 60}m{seconds % 60:02d}s"


@dataclass(frozen=True)
class Backend:
    """Where episodes run: `local` (worker processes on this machine) or `ray` (actors on a Ray cluster)."""

    name: str = "local"
    address: str | None = None  # ray: a cluster address, 'auto' for the one `ray start` made here; None: start one

    def run(self, function: Callable[[Any], Any], jobs: Sequence[Any], *, workers: int,
            wall_limit_s: float | None) -> Iterable[Any]:
        runner = backend_registry().get(self.name)
        return runner(function, jobs, workers=workers, wall_limit_s=wall_limit_s, address=self.address)


def _local(function: Callable[[Any], Any], jobs: Sequence[Any], *, workers: int, wall_limit_s: float | None,
           address: str | None) -> Iterable[Any]:
    return run_jobs(function, jobs, workers=workers, wall_limit_s=wall_limit_s)


def _ray(function: Callable[[Any], Any], jobs: Sequence[Any], *, workers: int, wall_limit_s: float | None,
         address: str | None) -> Iterable[Any]:
    from testbed.experiments.ray_backend import run_jobs_ray

    return run_jobs_ray(function, jobs, workers=workers, wall_limit_s=wall_limit_s, address=address)


def backend_registry() -> Registry[Callable[..., Iterable[Any]]]:
    backends: Registry[Callable[..., Iterable[Any]]] = Registry("backend")
    backends.add("local", _local)
    backends.add("ray", _ray)
    return backends



def run_suite(jobs: Sequence[EpisodeJob], db: ResultsDB, *, workers: int, progress: Progress | None = None,
              wall_limit_s: float = EPISODE_WALL_LIMIT_S,
              function: Callable[[EpisodeJob], dict[str, Any]] = execute,
              backend: Backend = Backend()) -> list[EpisodeJob]:
    """Run the jobs whose keys the database lacks; returns the jobs that were run."""
    done = db.keys()
    todo = [j for j in jobs if j.key not in done]
    versions = library_versions()
    if progress is not None:
        progress.total = len(todo)
    for outcome in backend.run(function, todo, workers=workers, wall_limit_s=wall_limit_s):
        job: EpisodeJob = outcome.job
        row = outcome.value if outcome.ok else error_row(job, str(outcome.value).strip().splitlines()[0])
        filmed = outcome.ok and bool(row.get("video_frames"))
        extra = {"world_file": job.world_file, "world_sha256": job.world_sha256,
                 "video": job.video if filmed else None, **versions, **_ran_on(row)}
        db.insert(job.key, row, extra)
        if progress is not None:
            progress.update(job, row)
    return todo


def _ran_on(row: dict[str, Any]) -> dict[str, Any]:
    """What the worker that ran the episode said of its machine (NumPy's SIMD extensions), over the driver's."""
    return {"numpy_simd": row["numpy_simd"]} if "numpy_simd" in row else {}


def film_again(jobs: Sequence[EpisodeJob], db: ResultsDB, workers: int, backend: Backend = Backend(), *,
               successes: bool = False) -> int:
    """Re-run stored, unfilmed PyBullet episodes with a camera: the failed ones (`--video failures`), or every one
    (`--video all`, `successes`), so that a run asking for videos gets them whatever the store held already.
    Seeded episodes repeat exactly.

    A stored row is replaced only by a filmed re-run that reproduced its outcome; anything
    else (the re-run failed, or differed) leaves the stored result as it was.
    """
    rows = {r["key"]: r for r in db.rows()}
    again = [replace(j, video=video_name(j.world_name, j.planner, j.seed, j.key)) for j in jobs
             if j.key in rows and (successes or not rows[j.key]["success"]) and not rows[j.key]["video"]
             and in_pybullet(j.model) and rows[j.key]["outcome"] != "error"]
    if not again:
        return 0
    print(f"filming {len(again)} {'stored' if successes else 'failed'} episodes again", file=sys.stderr)
    versions = library_versions()
    filmed = 0
    progress = Progress(len(again))
    for outcome in backend.run(execute, again, workers=workers, wall_limit_s=EPISODE_WALL_LIMIT_S):
        job: EpisodeJob = outcome.job
        stored = rows[job.key]
        progress.update(job, outcome.value if outcome.ok else error_row(job, str(outcome.value).splitlines()[0]))
        if not outcome.ok or not outcome.value.get("video_frames") or outcome.value["outcome"] != stored["outcome"]:
            got = outcome.value["outcome"] if outcome.ok else str(outcome.value).splitlines()[0]
            print(f"  {job.world_name} {job.planner} seed {job.seed}: not filmed (stored {stored['outcome']}, "
                  f"re-run {got})", file=sys.stderr)
            continue
        db.insert(job.key, outcome.value, {"world_file": job.world_file, "world_sha256": job.world_sha256,
                                           "video": job.video, **versions, **_ran_on(outcome.value)})
        filmed += 1
    return filmed


def run_compare(request: CompareRequest) -> int:
    from testbed.reporting.report import summary_table, write_report

    names = list(request.planners)
    for name in names:
        resolve_planner(name)
    if request.seeds < 1:
        raise UsageError(f"--seeds must be at least 1, got {request.seeds}")
    if request.workers < 1:
        raise UsageError(f"--workers must be at least 1, got {request.workers}")
    if request.video not in VIDEO_MODES:
        raise UsageError(f"--video must be one of {', '.join(VIDEO_MODES)}")
    check_model(request.model)
    if request.backend not in backend_registry():
        raise UsageError(unknown_name_message("backend", request.backend, backend_registry()))
    if request.address and request.backend != "ray":
        raise UsageError("--address goes with --backend ray")
    backend = Backend(request.backend, request.address)
    spec = get_robot(request.robot)
    paths = ([resolve_world(w) for w in request.worlds] if request.worlds
             else [bundled_worlds()[s] for s in PAPER_SCENES])
    worlds = [load_world(p) for p in paths]
    for world in worlds:
        check_placement(world, spec.footprint_radius_m, spec.name)
    params = planner_params(request.params, names)
    out = request.out
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"--out {out}: cannot be used as the output folder ({exc.strerror})") from None
    jobs = make_jobs(worlds, names, params, spec.name, range(request.seeds), request.model, out, request.video)
    started = time.monotonic()
    with folder_lock(out), ResultsDB(out / "results.sqlite") as db:
        before = len(db.keys() & {j.key for j in jobs})
        print(f"{len(jobs)} episodes ({len(worlds)} worlds x {len(names)} planners x {request.seeds} seeds), "
              f"{before} already in {out / 'results.sqlite'}; {request.workers} workers", file=sys.stderr)
        ran = run_suite(jobs, db, workers=request.workers, progress=Progress(len(jobs)), backend=backend)
        filmed = (film_again(jobs, db, request.workers, backend, successes=request.video == "all")
                  if request.video != "none" else 0)
        print("writing the report" + (" and the side-by-side videos" if request.video != "none" else ""),
              file=sys.stderr)
        keys = {j.key for j in jobs}
        index = write_report(out, db, keys, worlds, names, spec, request.model, video=request.video != "none",
                             workers=request.workers)
        table = summary_table([r for r in db.rows() if r["key"] in keys], names)
    wall = time.monotonic() - started
    print(table)
    print(f"ran {len(ran)} episodes (+{filmed} filmed again) in {wall:.0f} s; report: {index}")
    return 0


def planner_params(assignments: Iterable[str], planners: Sequence[str]) -> dict[str, tuple[str, ...]]:
    """`--param planner:name=value` for one planner, or `--param name=value` for every planner that has it."""
    out: dict[str, list[str]] = {p: [] for p in planners}
    for text in assignments:
        target, _, assignment = text.partition(":") if ":" in text.split("=", 1)[0] else ("", "", text)
        if target:
            if target not in out:
                raise UsageError(f"--param {text!r}: planner {target!r} is not in this comparison")
            out[target].append(assignment)
            continue
        name = assignment.split("=", 1)[0].strip()
        takers = [p for p in planners if name in {f.name for f in fields(resolve_planner(p).params_type)}]
        if not takers:
            raise UsageError(f"--param {text!r}: no planner in this comparison has a parameter {name!r}")
        for p in takers:
            out[p].append(assignment)
    return {p: tuple(v) for p, v in out.items()}
