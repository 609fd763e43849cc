"""Episode jobs: what a worker is told to run, its identity in the store, and running it.

Shared by `compare`, the success-rate API and the report: a job names its world by file and
content hash, so a worker process can load it and check that it did not change.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

from planners.params import params_dict
from testbed import __version__
from testbed.episode.envs import in_pybullet
from testbed.episode.runner import build_params, resolve_planner, run_episode
from testbed.evaluation.result import EpisodeResult
from testbed.results.store import VERSIONED
from testbed.scenario.world import World, load_world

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
    world_ref: str = ""  # `barn:N` for a BARN world: a worker on another machine writes its own copy


def library_versions() -> dict[str, str]:
    from importlib.metadata import version

    return {"project_version": __version__, **{f"{name}_version": version(dist) for name, dist in VERSIONED},
            "numpy_simd": numpy_simd()}


@lru_cache(maxsize=1)
def numpy_simd() -> str:
    """The SIMD extensions NumPy dispatches its kernels to here ("X86_V3 X86_V4 AVX512_ICL"; "" where it does not
    say). The last bits of its transcendental functions depend on them, and a closed loop can carry a last bit into
    another ending: two machines' rows of one seed agree to the bit only where this does (README, "Comparisons").
    Fixed for a process (NumPy reads its variable at import): worked out once."""
    import importlib

    for name in ("numpy._core._multiarray_umath", "numpy.core._multiarray_umath"):  # NumPy 2, NumPy 1
        try:
            umath = importlib.import_module(name)
            break
        except ImportError:
            continue
    else:
        return ""
    dispatch = getattr(umath, "__cpu_dispatch__", [])
    found = getattr(umath, "__cpu_features__", {})
    return " ".join(name for name in dispatch if found.get(name))


def episode_key(world: World, planner: str, params: dict[str, Any], robot: str, seed: int, model: str) -> str:
    """Identity of an episode: world content, planner and its parameters, robot, seed, model, version."""
    identity = [world.content_sha256, planner, params, robot, seed, model, __version__]
    return hashlib.sha256(json.dumps(identity, sort_keys=True).encode()).hexdigest()[:32]


def make_jobs(worlds: Sequence[World], planners: Sequence[str], params: dict[str, tuple[str, ...]], robot: str,
              seeds: Sequence[int], model: str, out_dir: Path, video: str) -> list[EpisodeJob]:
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
                filmed = in_pybullet(model) and (video == "all" or (video == "failures" and seed == 0))
                jobs.append(EpisodeJob(
                    key=key, world_file=str(world.source.resolve()), world_name=world.name,
                    world_sha256=world.content_sha256, planner=planner, params=assignments, robot=robot, seed=seed,
                    model=model, out_dir=str(out_dir.resolve()), video=video_name(world.name, planner, seed, key)
                    if filmed else None, world_ref=_reference(world)))
    return jobs


def _reference(world: World) -> str:
    b = world.benchmark
    return f"barn:{b.index}" if b is not None and b.name == "barn" else ""


def video_name(world: str, planner: str, seed: int, key: str) -> str:
    """Unique per episode key: runs with other robots or parameters into one folder never collide."""
    return f"videos/{world}__{planner}__s{seed}__{key[:8]}.webm"


def execute(job: EpisodeJob) -> dict[str, Any]:
    """Run one job (in a worker process). Returns the result with its arrays."""
    path = Path(job.world_file)
    if job.world_ref.startswith("barn:") and not path.is_file():
        from testbed.scenario.library import resolve_world

        path = resolve_world(job.world_ref)
    world = load_world(path)
    if world.content_sha256 != job.world_sha256:
        raise RuntimeError(f"{job.world_file} changed while the run was going on")
    observers = []
    if job.video:
        from testbed.reporting.video import EpisodeVideo

        video_path = Path(job.out_dir) / job.video
        video_path.unlink(missing_ok=True)
        observers.append(EpisodeVideo(video_path, world, title=f"{world.name} {job.planner} s{job.seed}"))
    result = run_episode(world, job.planner, robot=job.robot, seed=job.seed, model=job.model, params=job.params,
                         max_wall_time_s=EPISODE_WALL_LIMIT_S - 30, observers=observers)
    return {**result_row(result), "numpy_simd": numpy_simd()}  # the worker's own (on a cluster, its machine's)


def result_row(result: EpisodeResult) -> dict[str, Any]:
    row = result.to_dict()
    row["trajectory"] = result.trajectory
    row["global_path"] = result.global_path
    return row


def error_row(job: EpisodeJob, message: str) -> dict[str, Any]:
    """A result for an episode that never returned one (its worker died or ran out of time)."""
    entry = resolve_planner(job.planner)
    built = build_params(entry, job.params)
    params = params_dict(built)
    return {"world": job.world_name, "planner": job.planner, "robot": job.robot, "seed": job.seed,
            "model": job.model, "map": entry.map_mode(built), "outcome": "error", "success": False,
            "message": message, "params": params, "planner_stats": {}, "collisions": 0, "steps": 0}
