"""`testbed bench`: what an episode costs, against the bare physics of the same scene."""

from __future__ import annotations

import time
from typing import Any

from testbed.episode.runner import run_episode
from testbed.scenario.robots import get_robot
from testbed.scenario.world import World
from testbed.sim.simulation import PHYSICS_DT_S, Simulation


def run_bench(world: World, planner: str, robot: str, seed: int) -> dict[str, Any]:
    result = run_episode(world, planner, robot=robot, seed=seed)
    spec = get_robot(robot)
    steps = round(result.time_s / PHYSICS_DT_S)
    with Simulation(world, spec) as sim:
        sim.drive(0.3 * spec.max_speed_m_s, 0.1)
        started = time.perf_counter()
        sim.step(steps)
        bare_s = time.perf_counter() - started
    return {
        "simulated_s": result.time_s,
        "episode_wall_s": result.wall_time_s,
        "real_time_factor": result.time_s / result.wall_time_s,
        "bare_physics_wall_s": bare_s,
        "bare_physics_us_per_step": bare_s / max(steps, 1) * 1e6,
        "control_steps": result.steps,
        "mean_planner_ms": result.mean_step_ms,
        "mean_estimate_ms": result.mean_estimate_ms,
        "outcome": result.outcome,
    }
