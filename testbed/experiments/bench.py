"""`testbed bench`: what an episode costs, against the bare physics of the same scene.

`overhead_ratio` = (episode wall time - its one-off costs) / the wall time of the same number of
physics steps with no sensing, estimation, planning or metrics: 1.0 would be a control loop that
costs nothing beside the physics. One-off costs are reported apart: building the simulation,
global planning (`planning_s`) and the optimum (`optimal_length_s`, computed here without caches).
"""

from __future__ import annotations

import math
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from testbed.episode.envs import COST_PARTS
from testbed.episode.runner import run_episode
from testbed.evaluation.shortest_path import optimal_path, shortest_path
from testbed.reporting.video import VideoSpec
from testbed.scenario.robots import get_robot
from testbed.scenario.shapes import grown_shapes
from testbed.scenario.world import World
from testbed.sim.simulation import CONTROL_DT_S, PHYSICS_DT_S, Simulation


class _Costs:
    """An observer that keeps the env's own cost accounting at the end of the episode."""

    def __init__(self) -> None:
        self.cost_s: dict[str, float] = {}
        self.observations = 0
        self.final_at = 0.0  # when the loop ended: what follows is the end-of-episode evaluation
        self.commands: list[tuple[float, float]] = []  # every drive command, for the bare replay
        self._sim: Any = None

    def on_step(self, env: Any, planner: Any, status: str = "", *, final: bool = False) -> None:
        sim = getattr(env, "sim", None)
        if sim is not None and sim is not self._sim:  # record the commands this simulation is driven with
            self._sim, drive = sim, sim.drive

            def recording_drive(linear_m_s: float, angular_rad_s: float) -> None:
                self.commands.append((linear_m_s, angular_rad_s))
                drive(linear_m_s, angular_rad_s)

            sim.drive = recording_drive
        if final:
            self.final_at = time.perf_counter()
            self.cost_s = dict(getattr(env, "cost_s", {}))
            self.observations = len(env.trajectory())

    def close(self) -> dict[str, Any]:
        return {}


def render_ms_per_frame(world: World, robot: str, spec: Any = None, frames: int = 20) -> float:
    """A still frame of an episode video (drawing, overlays, VP8 encoding), the first scan's, written over
    and over: per frame written (each call writes the held last frames too), the encoder's flush included."""
    from planners.base import Planner
    from testbed.episode.envs import PhysicsEnv
    from testbed.reporting.video import EpisodeVideo, VideoSpec

    env = PhysicsEnv(world, get_robot(robot))
    try:
        env.reset(0)
        with tempfile.TemporaryDirectory() as folder:
            video = EpisodeVideo(Path(folder) / "bench.webm", world, spec or VideoSpec())
            planner = Planner(None)
            for _ in range(frames):
                video.on_step(env, planner, final=True)
            filmed = video.close()  # its render_s includes the encoder's flush
    finally:
        env.close()
    return filmed["render_s"] / max(video.frames, 1) * 1e3


def filmed_ms_per_frame(world: World, planner: str, robot: str, seed: int, spec: Any = None) -> float:
    """Rendering cost per frame over the bench's own episode filmed (drawing, overlays and encoding of
    frames whose content changes, as in a report's videos), from the video's own accounting."""
    from testbed.reporting.video import EpisodeVideo

    with tempfile.TemporaryDirectory() as folder:
        video = EpisodeVideo(Path(folder) / "bench.webm", world, spec or VideoSpec(), title=world.name)
        run_episode(world, planner, robot=robot, seed=seed, observers=[video])
        filmed = video.close()  # its render_s includes the encoder's flush
    return filmed["render_s"] / max(video.frames, 1) * 1e3


def bare_physics_s(world: World, spec: Any, commands: list[tuple[float, float]], repeats: int = 3) -> float:
    """The physics alone: the same world driven with the episode's own commands, one control period
    each, with no contact queries, sensing, estimation, planning or metrics. The least of `repeats`
    runs, as the least noisy figure on a shared machine."""
    substeps = round(CONTROL_DT_S / PHYSICS_DT_S)
    best = float("inf")
    for _ in range(repeats):
        with Simulation(world, spec) as sim:
            started = time.perf_counter()
            for linear_m_s, angular_rad_s in commands:
                sim.drive(linear_m_s, angular_rad_s)
                sim.step(substeps, check_contacts=False)
            best = min(best, time.perf_counter() - started)
    return best


def apf_step_ms(obstacles: int = 100, safety: str = "off", steps: int = 200) -> float:
    """One `apf-tangential` control step with `obstacles` tracked obstacles around the robot (their nearest
    points on a ring 1-4 m out, 20 surface samples each within reach), the mean of `steps` calls."""
    from planners.base import Observation, Task
    from testbed.episode.runner import build_params, resolve_planner

    rng = np.random.default_rng(0)
    angles = rng.uniform(-math.pi, math.pi, obstacles)
    distances = rng.uniform(1.0, 4.0, obstacles)
    nearest = np.column_stack([distances * np.cos(angles), distances * np.sin(angles)])
    surface = (nearest[:, None, :] + rng.normal(0.0, 0.1, (obstacles, 20, 2))).reshape(-1, 2)
    entry = resolve_planner("apf-tangential")
    planner = entry.build(build_params(entry, (f"safety={safety}",)))
    planner.reset(Task((0.0, 0.0), (20.0, 0.5), (-25.0, -25.0, 25.0, 25.0), 0.5, get_robot("husky").limits(), 0))
    observations = [Observation(np.array([0.01 * i, 0.0]), 0.0, 0.05 * i, nearest, surface) for i in range(steps)]
    started = time.perf_counter()
    for obs in observations:
        planner.act(obs)
    return (time.perf_counter() - started) / steps * 1e3


def _episode_costs(world: World, planner: str, robot: str, seed: int) -> dict[str, Any]:
    """One episode and its bare replay, broken down (the timings of `run_bench` that a repeat measures again)."""
    spec = get_robot(robot)
    costs = _Costs()
    result = run_episode(world, planner, robot=robot, seed=seed, observers=[costs])
    evaluation_s = max(0.0, time.perf_counter() - costs.final_at) if costs.final_at else 0.0
    steps = round(result.time_s / PHYSICS_DT_S)
    bare_s = bare_physics_s(world, spec, costs.commands)
    cost = {part: costs.cost_s.get(part, 0.0) for part in (*COST_PARTS, "setup")}
    one_off_s = result.planning_time_s + cost["setup"] + evaluation_s
    observations = max(costs.observations, 1)
    control_steps = max(result.steps, 1)
    return {
        "world": world.name, "planner": planner, "robot": robot, "seed": seed, "outcome": result.outcome,
        "simulated_s": result.time_s,
        "control_steps": result.steps,
        "episode_wall_s": result.wall_time_s,
        "real_time_factor": result.time_s / result.wall_time_s,
        "bare_physics_wall_s": bare_s,
        "bare_physics_us_per_step": bare_s / max(steps, 1) * 1e6,
        "overhead_ratio": (result.wall_time_s - one_off_s) / bare_s if bare_s > 0 else None,
        "setup_s": cost["setup"],
        "evaluation_s": evaluation_s,
        "planning_s": result.planning_time_s,
        "loop_physics_s": cost["physics"],
        "mean_scan_ms": cost["scan"] / observations * 1e3,
        "mean_estimate_ms": cost["estimate"] / observations * 1e3,
        "mean_planner_ms": result.mean_step_ms,
        "mean_metrics_ms": cost["metrics"] / observations * 1e3,
        "other_per_step_ms": max(0.0, result.wall_time_s - one_off_s - sum(cost[p] for p in COST_PARTS)
                                 - result.mean_step_ms * control_steps / 1e3) / control_steps * 1e3,
    }


def run_bench(world: World, planner: str, robot: str, seed: int, repeats: int = 1) -> dict[str, Any]:
    """The episode's costs (`repeats` times: each timing the median of the runs, with the overhead ratio's and
    the estimate's least and greatest; one run's figures move by a quarter from run to run on a shared machine),
    then the one-off costs, the field's step and the video's, once."""
    from planners.arcs import load_kernels as load_rollout_kernels
    from planners.field import load_kernels as load_field_kernels
    from planners.geometry import load_kernels as load_footprint_kernels
    from planners.movers import load_kernels as load_gaps_kernels
    from planners.safety import load_kernels as load_safety_kernels
    from testbed.sensing.estimation import load_kernels as load_estimator_kernels
    from testbed.sensing.quality import load_kernels as load_quality_kernels
    from testbed.sensing.tracking import load_kernels as load_tracker_kernels
    from testbed.sim.raycast import load_kernels as load_caster_kernels

    spec = get_robot(robot)
    started = time.perf_counter()
    for load in (load_field_kernels, load_estimator_kernels, load_tracker_kernels, load_caster_kernels,
                 load_footprint_kernels, load_gaps_kernels, load_rollout_kernels, load_quality_kernels,
                 load_safety_kernels):
        load()  # a process's one-off cost, reported apart: never in a control step's figures
    kernels_load_s = time.perf_counter() - started
    started = time.perf_counter()
    shortest_path(world.start, world.goal, grown_shapes(world, spec.footprint_radius_m), world.goal_tolerance)
    optimal_length_s = time.perf_counter() - started
    optimal_path(world, spec.footprint_radius_m, world.goal_tolerance)  # warm: the episode's own look-up is free

    runs = [_episode_costs(world, planner, robot, seed) for _ in range(repeats)]
    figures = runs[0]
    if repeats > 1:  # each timing the median of the runs (the episode itself is the same every time)
        for key, value in runs[0].items():
            values = [run[key] for run in runs]
            if isinstance(value, float) and all(isinstance(v, float) for v in values):
                figures[key] = float(np.median(values))
        for key in ("overhead_ratio", "mean_estimate_ms"):
            known = [run[key] for run in runs if run[key] is not None]
            figures[f"{key}_range"] = [min(known), max(known)] if known else None
    return {
        **figures, "repeats": repeats, "optimal_length_s": optimal_length_s, "kernels_load_s": kernels_load_s,
        "apf_step_ms_100_obstacles": apf_step_ms(100, "off"),
        "apf_step_ms_100_obstacles_safety_on": apf_step_ms(100, "on"),
        "render_ms_per_frame": render_ms_per_frame(world, robot),
        "render_ms_per_frame_episode": filmed_ms_per_frame(world, planner, robot, seed),
        "render_ms_per_frame_1280x720": render_ms_per_frame(world, robot, VideoSpec(width=1280, height=720)),
        "render_ms_per_frame_camera": render_ms_per_frame(world, robot, VideoSpec(view="camera")),
        "physics_hz": 1 / PHYSICS_DT_S, "control_hz": 1 / CONTROL_DT_S,
    }


def rss_mb() -> float:
    """This process's resident memory now (Linux /proc), in MiB."""
    import os

    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def run_soak(world: World, planner: str, robot: str, episodes: int, warm_up: int = 10) -> dict[str, Any]:
    """`episodes` episodes (seeds 0..N-1) one after another in this one process: its memory after the first
    `warm_up` (imports, caches and allocator pools settled) and at the end."""
    import gc

    if episodes <= warm_up:
        raise ValueError(f"--soak needs more than {warm_up} episodes, got {episodes}")
    outcomes: dict[str, int] = {}
    start_mb = 0.0
    started = time.perf_counter()
    for seed in range(episodes):
        result = run_episode(world, planner, robot=robot, seed=seed)
        outcomes[result.outcome] = outcomes.get(result.outcome, 0) + 1
        if seed + 1 == warm_up:
            gc.collect()
            start_mb = rss_mb()
    gc.collect()
    end_mb = rss_mb()
    return {"world": world.name, "planner": planner, "robot": robot, "episodes": episodes, "warm_up": warm_up,
            "rss_mb_start": start_mb, "rss_mb_end": end_mb, "growth_pct": 100 * (end_mb - start_mb) / start_mb,
            "wall_s": time.perf_counter() - started, "outcomes": outcomes}


def run_scaling(world: World, planner: str, robot: str, episodes: int, workers: int = 2) -> dict[str, Any]:
    """Episodes per second with 1 worker and with `workers`, the same episodes (seeds 0..N-1) in one run."""
    from testbed.experiments.jobs import execute, make_jobs
    from testbed.experiments.pool import run_jobs

    with tempfile.TemporaryDirectory() as folder:
        jobs = make_jobs([world], [planner], {}, robot, range(episodes), "pybullet", Path(folder), "none")
        rates = {}
        for count in (1, workers):
            started = time.perf_counter()
            failed = [o for o in run_jobs(execute, jobs, workers=count) if not o.ok]
            if failed:
                raise RuntimeError(f"an episode failed in the scaling run: {failed[0].value}")
            rates[count] = episodes / (time.perf_counter() - started)
    return {"episodes": episodes, "workers": workers, "episodes_per_s_1": rates[1],
            f"episodes_per_s_{workers}": rates[workers], "speedup": rates[workers] / rates[1]}
