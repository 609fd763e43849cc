"""One episode: a world, a planner, a robot, a seed and a model in; an honest result out."""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np

from planners.base import Command, Planner, PlannerEntry, Task
from planners.catalogue import PluginError, planner_registry
from planners.params import ParamError, params_dict, parse_params
from testbed.episode.envs import Env, model_registry
from testbed.episode.wrappers import StuckLimit, WallTimeLimit
from testbed.errors import UsageError
from testbed.evaluation.metrics import EpisodeRecord, compute_metrics
from testbed.evaluation.result import EpisodeResult
from testbed.evaluation.shortest_path import optimal_path
from testbed.scenario.robots import RobotSpec, get_robot
from testbed.scenario.shapes import check_placement, mapped_shapes
from testbed.scenario.world import World

MAX_SEED = 2**31 - 2  # OMPL's seed is a 32-bit value


class EpisodeObserver(Protocol):
    """Watches an episode without changing it (a video camera, say)."""

    def on_step(self, env: Env, planner: Planner, status: str = "", *, final: bool = False) -> None: ...
    def close(self) -> dict[str, Any]: ...  # figures for the record: video_frames, render_s; may add "message"


VARIANT_SEPARATOR = "@"


def resolve_planner(name: str) -> PlannerEntry:
    """A planner by name; `NAME@P=V@Q=W` is a variant: the planner with those parameters preset,
    compared under that name beside the plain one (e.g. `apf-tangential@safety=off`)."""
    base, *presets = name.split(VARIANT_SEPARATOR)
    try:
        entry = planner_registry().get(base)
    except KeyError as exc:
        raise UsageError(str(exc.args[0])) from None
    except PluginError as exc:
        raise UsageError(str(exc)) from None
    if not presets:
        return entry
    variant = dataclasses.replace(entry, name=name, presets=tuple(presets))
    build_params(variant, ())  # a bad preset is named now, not in a worker
    return variant


def build_params(entry: PlannerEntry, assignments: Sequence[str]) -> Any:
    try:
        return parse_params(entry.params_type, (*entry.presets, *assignments), entry.name)
    except ParamError as exc:
        raise UsageError(str(exc)) from None


def check_model(model: str) -> None:
    if model not in model_registry():
        raise UsageError(f"unknown model {model!r}; known: {', '.join(model_registry())}")


def make_env(world: World, robot: RobotSpec, model: str) -> Env:
    check_model(model)
    return model_registry().get(model)(world, robot)


def check_command(command: Any, time_s: float) -> None:
    """A planner's command must be a Command of finite numbers: anything else ends the episode as an
    error, and never reaches the physics engine."""
    if not isinstance(command, Command):
        raise TypeError(f"the planner returned {type(command).__name__}, not a Command, at t={time_s:.2f} s")
    values = (command.linear_m_s, command.angular_rad_s, *np.asarray(command.direction, dtype=float).ravel())
    if not all(math.isfinite(float(v)) for v in values):
        raise ValueError(f"the planner returned a non-finite command at t={time_s:.2f} s (linear "
                         f"{command.linear_m_s}, angular {command.angular_rad_s}, direction "
                         f"{np.asarray(command.direction).tolist()})")


def check_seed(seed: int, label: str = "seed") -> None:
    if not 0 <= seed <= MAX_SEED:
        raise UsageError(f"{label} must be an integer from 0 to {MAX_SEED}, got {seed}")


def run_episode(world: World, planner: str, *, robot: str = "husky", seed: int = 0, model: str = "pybullet",
                params: Sequence[str] = (), max_wall_time_s: float | None = None,
                observers: Sequence[EpisodeObserver] = ()) -> EpisodeResult:
    """Run one episode to its end. Planner exceptions become outcome 'error', never a crash."""
    started = time.perf_counter()
    entry = resolve_planner(planner)
    planner_params = build_params(entry, params)
    spec = get_robot(robot)
    check_model(model)
    check_seed(seed)
    check_placement(world, spec.footprint_radius_m, spec.name)
    inner = make_env(world, spec, model)
    map_mode = entry.map_mode(planner_params)
    task = Task(
        start_m=world.start, goal_m=world.goal, bounds=world.bounds, goal_tolerance_m=world.goal_tolerance,
        robot=spec.limits(), seed=seed, known_obstacles=mapped_shapes(world) if map_mode == "known" else None,
        control_period_s=inner.control_period_s, prior_map=map_mode == "known" and bool(world.unmapped),
    )
    if map_mode == "known" and world.unmapped:
        map_mode = "prior"  # a map, but one without the obstacles marked in_map: false
    controller = entry.build(planner_params)
    step_ms: list[float] = []
    outcome, message = "error", ""
    planning_time_s = 0.0
    env = WallTimeLimit(StuckLimit(inner), max_wall_time_s, started)

    try:
        t0 = time.perf_counter()
        controller.reset(task)
        planning_time_s = time.perf_counter() - t0
        obs, _ = env.reset(seed)
        for observer in observers:
            observer.on_step(inner, controller)
        previous = Command(np.zeros(2), 0.0, 0.0, {"waiting": True})  # until the planner's first answer: stand
        while True:
            t0 = time.perf_counter()
            command = controller.act(obs)
            step_ms.append((time.perf_counter() - t0) * 1e3)
            check_command(command, inner.time_s)
            # Planning charged to simulated time (a planner's charge_* parameters): the last command holds meanwhile.
            held = [previous] * int(math.ceil(float(command.info.get("hold_s", 0.0)) / inner.control_period_s - 1e-9))
            for applied in (*held, command):
                obs, terminated, truncated, info = env.step(applied)
                if terminated or truncated:
                    break
                for observer in observers:
                    observer.on_step(inner, controller)
            if terminated or truncated:
                outcome, message = info["outcome"], info.get("message", "")
                break
            previous = command
    except Exception as exc:  # a planner's failure is a result, not a crash
        outcome, message = "error", f"{type(exc).__name__}: {exc}"
    finally:
        extra: dict[str, Any] = {}
        try:
            for observer in observers:
                try:
                    observer.on_step(inner, controller, outcome, final=True)
                except Exception:  # noqa: BLE001 - the episode's result matters more than its last frame
                    pass
                extra.update(observer.close())
            record = EpisodeRecord(
                outcome=outcome, trajectory=inner.trajectory(), time_s=inner.time_s, collisions=inner.collisions,
                collision_by=inner.collision_by, collision_robot_motion=inner.collision_robot_motion,
                mover_clearances_m=inner.mover_clearances_m(),
                top_speed_m_s=spec.max_speed_m_s,
                min_clearance_m=inner.min_clearance_m(),
                optimal_length_m=optimal_path(world, spec.footprint_radius_m, inner.goal_radius_m).length_m,
                benchmark_optimal_time_s=world.benchmark.optimal_time_s if world.benchmark else None,
                step_ms=step_ms, control_period_s=inner.control_period_s, estimate_ms=inner.estimate_ms(),
                estimation=inner.estimation_figures(),
                planning_time_s=planning_time_s, wall_time_s=0.0, video_frames=int(extra.get("video_frames", 0)),
                render_s=float(extra.get("render_s", 0.0)))
        finally:
            inner.close()  # the physics client is released whatever happened above

    if extra.get("message"):
        message = f"{message}; {extra['message']}".lstrip("; ")
    metrics = compute_metrics(record)
    metrics["wall_time_s"] = time.perf_counter() - started
    overlay = controller.overlay()
    return EpisodeResult(
        world=world.name, planner=planner, robot=spec.name, seed=seed, model=model, map=map_mode, outcome=outcome,
        success=outcome == "goal", message=message, metrics=metrics, params=params_dict(planner_params),
        planner_stats=dict(controller.stats()), trajectory=record.trajectory,
        global_path=np.asarray(overlay.get("global_path", np.zeros((0, 2)))),
    )
