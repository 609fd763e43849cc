"""`testbed compare`: every planner on a suite of worlds, into a database and a report.

Episodes run in spawned worker processes (testbed.pool); only this parent process writes
the results database, one committed row per episode, so a run that is stopped at any
moment and started again does just the episodes that are missing.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

from testbed import __version__
from testbed.db import ResultsDB
from testbed.episode import EpisodeResult, build_params, resolve_planner, run_episode
from testbed.errors import UsageError
from testbed.pool import run_jobs
from testbed.robots import get_robot
from testbed.shapes import check_placement
from testbed.world import PAPER_SCENES, World, bundled_worlds, load_world, resolve_world

DEFAULT_PLANNERS = ("apf", "apf-improved", "apf-tangential", "rrtstar")
DEFAULT_SEEDS = 3
VIDEO_MODES = ("all", "failures", "none")
EPISODE_WALL_LIMIT_S = 900.0


@dataclass(frozen=True)
class EpisodeJob:
    key: str
    world_file: str
    world_name: str
    world_sha256: str
    planner: str
    params: tuple[str, ...]
    robot: str
    seed: int
    model: str
    out_dir: str
    video: str | None = None  # path of the episode's video, relative to out_dir


def library_versions() -> dict[str, str]:
    from importlib.metadata import version

    return {"project_version": __version__, "pybullet_version": version("pybullet"), "ompl_version": version("ompl")}


def episode_key(world: World, planner: str, params: dict[str, Any], robot: str, seed: int, model: str) -> str:
    """Identity of an episode: world content, planner and its parameters, robot, seed, model, version."""
    identity = [world.content_sha256, planner, params, robot, seed, model, __version__]
    return hashlib.sha256(json.dumps(identity, sort_keys=True).encode()).hexdigest()[:32]


def make_jobs(worlds: Sequence[World], planners: Sequence[str], params: dict[str, tuple[str, ...]], robot: str,
              seeds: Sequence[int], model: str, out_dir: Path, video: str) -> list[EpisodeJob]:
    from planners.base import params_dict

    jobs: list[EpisodeJob] = []
    seen: set[str] = set()
    for world in worlds:
        for planner in planners:
            assignments = params.get(planner, ())
            resolved = params_dict(build_params(resolve_planner(planner), assignments))
            for seed in seeds:
                key = episode_key(world, planner, resolved, robot, seed, model)
                if key in seen:  # the same world named twice: one episode, once
                    continue
                seen.add(key)
                filmed = model == "pybullet" and (video == "all" or (video == "failures" and seed == 0))
                jobs.append(EpisodeJob(
                    key=key, world_file=str(world.source.resolve()), world_name=world.name,
                    world_sha256=world.content_sha256, planner=planner, params=assignments, robot=robot, seed=seed,
                    model=model, out_dir=str(out_dir.resolve()), video=video_name(world.name, planner, seed, key)
                    if filmed else None))
    return jobs


def video_name(world: str, planner: str, seed: int, key: str) -> str:
    """Unique per episode key: runs with other robots or parameters into one folder never collide."""
    return f"videos/{world}__{planner}__s{seed}__{key[:8]}.webm"


def execute(job: EpisodeJob) -> dict[str, Any]:
    """Run one job (in a worker process). Returns the result with its arrays."""
    world = load_world(job.world_file)
    if world.content_sha256 != job.world_sha256:
        raise RuntimeError(f"{job.world_file} changed while the run was going on")
    video_path = Path(job.out_dir) / job.video if job.video else None
    if video_path is not None:
        video_path.unlink(missing_ok=True)
    result = run_episode(world, job.planner, robot=job.robot, seed=job.seed, model=job.model, params=job.params,
                         max_wall_time_s=EPISODE_WALL_LIMIT_S - 30, video_path=video_path)
    return result_row(result)


def result_row(result: EpisodeResult) -> dict[str, Any]:
    row = result.to_dict()
    row["trajectory"] = result.trajectory
    row["global_path"] = result.global_path
    return row


def error_row(job: EpisodeJob, message: str) -> dict[str, Any]:
    """A result for an episode that never returned one (its worker died or ran out of time)."""
    from planners.base import params_dict

    params = params_dict(build_params(resolve_planner(job.planner), job.params))
    return {"world": job.world_name, "planner": job.planner, "robot": job.robot, "seed": job.seed,
            "model": job.model, "outcome": "error", "success": False, "message": message, "params": params,
            "planner_stats": {}, "collisions": 0, "steps": 0}


class Progress:
    """A bar with counts and ETA on a terminal; plain lines in a log otherwise."""

    def __init__(self, total: int, stream: Any = None) -> None:
        self.total = total
        self.done = 0
        self.errors = 0
        self.started = time.monotonic()
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())

    def update(self, job: EpisodeJob, row: dict[str, Any]) -> None:
        self.done += 1
        self.errors += row.get("outcome") == "error"
        elapsed = time.monotonic() - self.started
        eta = elapsed / self.done * (self.total - self.done)
        if self.tty:
            width = 30
            filled = int(width * self.done / max(self.total, 1))
            self.stream.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} episodes, "
                              f"{self.errors} errors, ETA {_duration(eta)}   ")
            if self.done == self.total:
                self.stream.write("\n")
        else:
            self.stream.write(f"[{self.done}/{self.total}] {job.world_name} {job.planner} seed {job.seed}: "
                              f"{row.get('outcome')} ({row.get('wall_time_s') or 0:.1f} s wall; ETA {_duration(eta)})\n")
        self.stream.flush()


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    return f"{seconds // 60}m{seconds % 60:02d}s"


def run_suite(jobs: Sequence[EpisodeJob], db: ResultsDB, *, workers: int, progress: Progress | None = None,
              wall_limit_s: float = EPISODE_WALL_LIMIT_S,
              function: Callable[[EpisodeJob], dict[str, Any]] = execute) -> list[EpisodeJob]:
    """Run the jobs whose keys the database lacks; returns the jobs that were run."""
    done = db.keys()
    todo = [j for j in jobs if j.key not in done]
    versions = library_versions()
    if progress is not None:
        progress.total = len(todo)
    for outcome in run_jobs(function, todo, workers=workers, wall_limit_s=wall_limit_s):
        job: EpisodeJob = outcome.job
        row = outcome.value if outcome.ok else error_row(job, str(outcome.value).strip().splitlines()[0])
        filmed = outcome.ok and bool(row.get("video_frames"))
        extra = {"world_file": job.world_file, "world_sha256": job.world_sha256,
                 "video": job.video if filmed else None, **versions}
        db.insert(job.key, row, extra)
        if progress is not None:
            progress.update(job, row)
    return todo


def film_failures(jobs: Sequence[EpisodeJob], db: ResultsDB, workers: int) -> int:
    """Re-run failed, unfilmed PyBullet episodes with a camera: seeded episodes repeat exactly.

    A stored row is replaced only by a filmed re-run that reproduced its outcome; anything
    else (the re-run failed, or differed) leaves the stored result as it was.
    """
    rows = {r["key"]: r for r in db.rows()}
    again = [replace(j, video=video_name(j.world_name, j.planner, j.seed, j.key)) for j in jobs
             if j.key in rows and not rows[j.key]["success"] and not rows[j.key]["video"] and j.model == "pybullet"
             and rows[j.key]["outcome"] != "error"]
    if not again:
        return 0
    print(f"filming {len(again)} failed episodes again", file=sys.stderr)
    versions = library_versions()
    filmed = 0
    progress = Progress(len(again))
    for outcome in run_jobs(execute, again, workers=workers, wall_limit_s=EPISODE_WALL_LIMIT_S):
        job: EpisodeJob = outcome.job
        stored = rows[job.key]
        progress.update(job, outcome.value if outcome.ok else error_row(job, str(outcome.value).splitlines()[0]))
        if not outcome.ok or not outcome.value.get("video_frames") or outcome.value["outcome"] != stored["outcome"]:
            got = outcome.value["outcome"] if outcome.ok else str(outcome.value).splitlines()[0]
            print(f"  {job.world_name} {job.planner} seed {job.seed}: not filmed (stored {stored['outcome']}, "
                  f"re-run {got})", file=sys.stderr)
            continue
        db.insert(job.key, outcome.value, {"world_file": job.world_file, "world_sha256": job.world_sha256,
                                           "video": job.video, **versions})
        filmed += 1
    return filmed


def run_compare(args: argparse.Namespace) -> int:
    from testbed.report import write_report

    names = [n.strip() for n in args.planners.split(",")] if args.planners else list(DEFAULT_PLANNERS)
    for name in names:
        resolve_planner(name)
    if args.seeds < 1:
        raise UsageError(f"--seeds must be at least 1, got {args.seeds}")
    if args.workers < 1:
        raise UsageError(f"--workers must be at least 1, got {args.workers}")
    if args.video not in VIDEO_MODES:
        raise UsageError(f"--video must be one of {', '.join(VIDEO_MODES)}")
    spec = get_robot(args.robot)
    paths = [resolve_world(w) for w in args.worlds] if args.worlds else [bundled_worlds()[s] for s in PAPER_SCENES]
    worlds = [load_world(p) for p in paths]
    for world in worlds:
        check_placement(world, spec.footprint_radius_m, spec.name)
    params = _planner_params(args.param, names)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    jobs = make_jobs(worlds, names, params, spec.name, range(args.seeds), args.model, out, args.video)
    started = time.monotonic()
    with ResultsDB(out / "results.sqlite") as db:
        before = len(db.keys() & {j.key for j in jobs})
        print(f"{len(jobs)} episodes ({len(worlds)} worlds x {len(names)} planners x {args.seeds} seeds), "
              f"{before} already in {out / 'results.sqlite'}; {args.workers} workers", file=sys.stderr)
        ran = run_suite(jobs, db, workers=args.workers, progress=Progress(len(jobs)))
        filmed = film_failures(jobs, db, args.workers) if args.video == "failures" else 0
        print("writing the report" + (" and the side-by-side videos" if args.video != "none" else ""), file=sys.stderr)
        index = write_report(out, db, jobs, worlds, names, spec, args.model, video=args.video != "none")
    wall = time.monotonic() - started
    print(f"ran {len(ran)} episodes (+{filmed} filmed again) in {wall:.0f} s; report: {index}")
    return 0


def _planner_params(assignments: Iterable[str], planners: Sequence[str]) -> dict[str, tuple[str, ...]]:
    """`--param planner:name=value` for one planner, or `--param name=value` for every planner that has it."""
    from dataclasses import fields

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


def cmd_export(args: argparse.Namespace) -> int:
    from testbed.db import export_csv

    db_path = Path(args.dir) / "results.sqlite"
    if not db_path.is_file():
        raise UsageError(f"{db_path}: no results database there (run `testbed compare --out {args.dir}` first)")
    if not Path(args.csv).resolve().parent.is_dir():
        raise UsageError(f"--csv {args.csv}: the folder {Path(args.csv).resolve().parent} does not exist")
    count = export_csv(db_path, Path(args.csv))
    print(f"{count} episodes written to {args.csv}")
    return 0


def wilson_interval(successes: int, trials: int, z: float = 1.959964) -> tuple[float, float]:
    """95% Wilson score interval for a binomial proportion."""
    if trials == 0:
        return 0.0, 1.0
    p = successes / trials
    denom = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)

