"""One episode: a world, a planner, a robot, a seed and a model in; an honest result out."""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from planners.base import PlannerEntry, RobotLimits, Task, params_dict, parse_params, planner_registry
from testbed.envs import Env, PhysicsEnv, PointMassEnv
from testbed.errors import UsageError
from testbed.metrics import path_length_m, smoothness
from testbed.robots import RobotSpec, get_robot
from testbed.shapes import check_placement, grown_shapes, world_shapes
from testbed.shortest_path import ShortestPath, shortest_path
from testbed.video import EpisodeVideo, VideoError, VideoSpec
from testbed.world import World

MODELS = ("pybullet", "pointmass")
TIMING_FIELDS = ("mean_step_ms", "max_step_ms", "planning_time_s", "wall_time_s", "mean_estimate_ms", "render_s")


@dataclass
class EpisodeResult:
    world: str
    planner: str
    robot: str
    seed: int
    model: str
    outcome: str  # goal | collision | timeout | stuck | out_of_bounds | error
    success: bool
    message: str
    time_s: float  # simulated
    steps: int
    path_length_m: float
    optimal_length_m: float | None
    length_ratio: float | None
    min_clearance_m: float | None
    collisions: int
    mean_speed_m_s: float
    mean_abs_curvature_per_m: float
    heading_change_rad_per_m: float
    mean_step_ms: float  # planner compute per control step (wall clock, not reproducible)
    max_step_ms: float
    mean_estimate_ms: float  # obstacle estimation per scan (wall clock)
    estimation_error_mean_m: float | None
    estimation_error_max_m: float | None
    obstacles_seen: int
    planning_time_s: float  # time in the planner's reset (global planning), wall clock
    wall_time_s: float
    params: dict[str, Any]
    planner_stats: dict[str, Any]
    trajectory: np.ndarray = field(repr=False)  # (T, 4): time_s, x, y, yaw
    global_path: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 2)))  # a global planner's
    video_frames: int = 0
    render_s: float = 0.0  # wall time spent rendering video frames

    def to_dict(self, *, with_trajectory: bool = False) -> dict[str, Any]:
        out = {k: _jsonable(v) for k, v in asdict(self).items() if k not in ("trajectory", "global_path")}
        if with_trajectory:
            out["trajectory"] = [[float(v) for v in row] for row in self.trajectory]
            out["global_path"] = [[float(v) for v in row] for row in self.global_path]
        return out

    def reproducible_dict(self) -> dict[str, Any]:
        """Everything that must be equal between two runs with one seed."""
        out = self.to_dict(with_trajectory=True)
        for key in (*TIMING_FIELDS, "planner_stats"):
            out.pop(key, None)
        out["planner_stats"] = {k: v for k, v in self.planner_stats.items() if not k.endswith("_s")}
        return out


def _jsonable(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, (np.floating, np.integer)):
        return _jsonable(value.item())
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return value


@lru_cache(maxsize=128)
def _optimal(world: World, radius_m: float) -> ShortestPath:
    return shortest_path(world.start, world.goal, grown_shapes(world, radius_m))


def optimal_path(world: World, robot: RobotSpec) -> ShortestPath:
    """Cached per world (its content hash is part of it) and robot radius."""
    return _optimal(world, robot.footprint_radius_m)


def resolve_planner(name: str) -> PlannerEntry:
    try:
        return planner_registry().get(name)
    except KeyError as exc:
        raise UsageError(str(exc.args[0])) from None


def build_params(entry: PlannerEntry, assignments: Sequence[str]) -> Any:
    from planners.base import ParamError

    try:
        return parse_params(entry.params_type, assignments, entry.name)
    except ParamError as exc:
        raise UsageError(str(exc)) from None


def make_env(world: World, robot: RobotSpec, seed: int, model: str) -> Env:
    if model == "pybullet":
        return PhysicsEnv(world, robot, np.random.default_rng(seed))
    if model == "pointmass":
        return PointMassEnv(world, robot)
    raise UsageError(f"unknown model {model!r}; known: {', '.join(MODELS)}")


def run_episode(world: World, planner: str, *, robot: str = "husky", seed: int = 0, model: str = "pybullet",
                params: Sequence[str] = (), max_wall_time_s: float | None = None,
                video_path: Path | None = None, video_spec: VideoSpec | None = None) -> EpisodeResult:
    """Run one episode to its end. Planner exceptions become outcome 'error', never a crash.

    With `video_path` (PyBullet model only) the episode is filmed to that WebM file.
    """
    started = time.perf_counter()
    entry = resolve_planner(planner)
    planner_params = build_params(entry, params)
    spec = get_robot(robot)
    if model not in MODELS:
        raise UsageError(f"unknown model {model!r}; known: {', '.join(MODELS)}")
    if not 0 <= seed < 2**31 - 1:  # OMPL's seed is a 32-bit value
        raise UsageError(f"seed must be an integer from 0 to {2**31 - 2}, got {seed}")
    check_placement(world, spec.footprint_radius_m, spec.name)
    task = Task(
        start_m=world.start, goal_m=world.goal, bounds=world.bounds, goal_tolerance_m=world.goal_tolerance,
        robot=RobotLimits(spec.footprint_radius_m, spec.max_speed_m_s, spec.max_yaw_rate_rad_s), seed=seed,
        known_obstacles=world_shapes(world) if entry.uses_map else None,
    )
    controller = entry.build(planner_params)
    step_ms: list[float] = []
    outcome, message = "error", ""
    planning_time_s = 0.0
    if video_path is not None and model != "pybullet":
        raise UsageError("video is filmed in the pybullet model only")
    env = make_env(world, spec, seed, model)
    video: EpisodeVideo | None = None

    def film(status: str = "", force: bool = False) -> None:
        if video is not None and (force or video.due(env.time_s)):
            rows = env.trajectory()
            video.capture(env.time_s, rows[:, 1:3], env.last_hits, env.map.circles(),
                          controller.overlay().get("global_path"), status)

    try:
        if video_path is not None:
            assert isinstance(env, PhysicsEnv)
            video = EpisodeVideo(video_path, env.sim.camera_image, world, video_spec or VideoSpec(),
                                 title=f"{world.name} {planner} s{seed}")
        t0 = time.perf_counter()
        controller.reset(task)
        planning_time_s = time.perf_counter() - t0
        obs = env.reset()
        film()
        best_distance = math.dist(world.start, world.goal)
        last_progress_s = 0.0
        while True:
            t0 = time.perf_counter()
            command = controller.act(obs)
            step_ms.append((time.perf_counter() - t0) * 1e3)
            if not np.any(command.direction) and command.linear_m_s == 0 and command.angular_rad_s == 0:
                outcome, message = "stuck", "the planner gave no direction (vanishing force)"
                break
            step = env.step(command)
            obs = step.observation
            film()
            if step.outcome is not None:
                outcome = step.outcome
                break
            distance = float(np.linalg.norm(np.asarray(world.goal) - obs.position_m))
            if distance < best_distance - env.stuck_progress_m:
                best_distance, last_progress_s = distance, env.time_s
            elif env.time_s - last_progress_s > env.stuck_window_s:
                outcome = "stuck"
                message = f"no progress of {env.stuck_progress_m} m towards the goal in {env.stuck_window_s:g} s"
                break
            if max_wall_time_s is not None and time.perf_counter() - started > max_wall_time_s:
                outcome, message = "error", f"wall-time limit of {max_wall_time_s:g} s passed"
                break
    except Exception as exc:  # a planner's failure is a result, not a crash
        outcome, message = "error", f"{type(exc).__name__}: {exc}"
    finally:
        if video is not None:
            try:
                film(outcome, force=True)
            except Exception:  # noqa: BLE001 - the episode's result matters more than its last frame
                pass
        trajectory = env.trajectory()
        clearance = env.min_clearance_m()
        errors = env.estimation_errors_m()
        estimate_ms = getattr(env, "estimate_ms", [])
        time_s = env.time_s
        collisions = env.collisions
        env.close()

    video_frames = 0
    if video is not None:
        try:
            video_frames = video.close()
        except VideoError as exc:  # the episode's result stands without its video
            message = f"{message}; video: {exc}".lstrip("; ")
    xy = trajectory[:, 1:3] if len(trajectory) else np.zeros((0, 2))
    length = path_length_m(xy)
    optimal = optimal_path(world, spec).length_m
    curvature, heading_change = smoothness(xy)
    stats = getattr(controller, "stats", lambda: {})()
    return EpisodeResult(
        world=world.name, planner=planner, robot=spec.name, seed=seed, model=model, outcome=outcome,
        success=outcome == "goal", message=message, time_s=time_s, steps=max(len(trajectory) - 1, 0),
        path_length_m=length, optimal_length_m=optimal if math.isfinite(optimal) else None,
        length_ratio=length / optimal if math.isfinite(optimal) and optimal > 0 and outcome == "goal" else None,
        min_clearance_m=clearance if math.isfinite(clearance) else None, collisions=collisions,
        mean_speed_m_s=length / time_s if time_s > 0 else 0.0,
        mean_abs_curvature_per_m=curvature, heading_change_rad_per_m=heading_change,
        mean_step_ms=float(np.mean(step_ms)) if step_ms else 0.0, max_step_ms=float(np.max(step_ms)) if step_ms else 0.0,
        mean_estimate_ms=float(np.mean(estimate_ms)) if len(estimate_ms) else 0.0,
        estimation_error_mean_m=float(np.mean(errors)) if errors else None,
        estimation_error_max_m=float(np.max(errors)) if errors else None, obstacles_seen=len(errors),
        planning_time_s=planning_time_s, wall_time_s=time.perf_counter() - started,
        params=params_dict(planner_params), planner_stats=dict(stats), trajectory=trajectory,
        global_path=np.asarray(controller.overlay().get("global_path", np.zeros((0, 2)))),
        video_frames=video_frames, render_s=video.render_s if video is not None else 0.0,
    )
