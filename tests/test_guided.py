"""apf-guided: the carrot on the RRT* path, the replanning rules, and the trap APF cannot leave."""

from __future__ import annotations

import numpy as np
import pytest

from planners.base import Observation, RobotLimits, Task
from planners.guided import GuidedApf, GuidedParams
from testbed.episode.runner import run_episode
from testbed.scenario.library import bundled_worlds
from testbed.scenario.world import load_world

LIMITS = RobotLimits(0.3, 1.0, 2.0)


def empty_task(**kwargs) -> Task:
    return Task((0.0, 0.0), (10.0, 0.0), (-2.0, -5.0, 12.0, 5.0), 0.3, LIMITS, seed=3, known_obstacles=(), **kwargs)


def at(x: float, y: float, time_s: float = 0.0) -> Observation:
    return Observation(np.array([x, y]), 0.0, time_s, np.zeros((0, 2)))


def test_the_carrot_leads_the_robot_along_the_path_by_carrot_m():
    planner = GuidedApf(GuidedParams(carrot_m=0.5))
    planner.reset(empty_task())
    assert planner.path[0] == pytest.approx([0.0, 0.0]) and planner.path[-1] == pytest.approx([10.0, 0.0], abs=0.06)
    for x in (0.0, 2.0, 2.4, 6.0):
        command = planner.act(at(x, 0.0))
        assert command.info["carrot"] == pytest.approx([x + 0.5, 0.0], abs=0.1)  # to within two 5 cm path steps
        assert command.direction @ np.array([1.0, 0.0]) > 0.99  # nothing repels: straight at the carrot
    assert planner.stats()["replans"] == 0


def test_replans_from_where_it_stands_when_off_the_path_and_at_most_max_replans():
    planner = GuidedApf(GuidedParams(off_path_m=1.0, max_replans=2))
    planner.reset(empty_task())
    planner.act(at(2.0, 0.5))  # 0.5 m off: no replan
    assert planner.stats()["replans"] == 0
    planner.act(at(2.0, 3.0))
    assert planner.stats()["replans"] == 1 and planner.path[0] == pytest.approx([2.0, 3.0])
    planner.act(at(2.0, -2.0))
    planner.act(at(2.0, 3.0))
    assert planner.stats()["replans"] == 2  # the cap


def test_replans_when_no_progress_for_replan_after_s():
    planner = GuidedApf(GuidedParams(replan_after_s=2.0))
    planner.reset(empty_task())
    planner.act(at(1.0, 0.0, 0.0))
    planner.act(at(1.0, 0.0, 1.9))
    assert planner.stats()["replans"] == 0
    planner.act(at(1.0, 0.0, 2.1))
    assert planner.stats()["replans"] == 1


@pytest.mark.parametrize("model", ["pointmass", "pybullet"])
def test_guided_leaves_the_trap_the_tangential_field_cannot(model):
    world = load_world(bundled_worlds()["trap"])
    raw = run_episode(world, "apf-tangential", model=model, seed=0)
    guided = run_episode(world, "apf-guided", model=model, seed=0)
    assert raw.outcome == "stuck"
    assert guided.outcome == "goal" and guided.metrics["collisions"] == 0
    assert guided.metrics["length_ratio"] < 1.25


def test_the_path_follower_takes_over_where_the_path_is_tight():
    """A corridor 0.72 m wide for the compact robot (0.43 m): the field gives way to the follower inside."""
    from planners.geometry import Rectangle

    compact = RobotLimits(0.34, 2.0, 3.0, half_extents_m=(0.254, 0.215), track_width_m=0.39)
    walls = (Rectangle((4.5, 1.0), (1.5, 0.64)), Rectangle((4.5, -1.0), (1.5, 0.64)))  # gap |y| < 0.36
    task = Task((0.0, 0.0), (9.0, 0.0), (-1.0, -1.5, 10.0, 1.5), 0.3, compact, seed=1, known_obstacles=walls)
    planner = GuidedApf(GuidedParams())
    planner.reset(task)
    assert planner.stats()["footprint"] == "disc 0.340 m"  # the disc plus margin does not fit the gap
    assert planner.act(at(0.3, 0.0)).info["mode"] == "field"
    assert planner.act(at(2.5, 0.0, 0.5)).info["mode"] == "path"  # the gap starts within a metre
    assert planner.act(at(4.5, 0.0, 1.0)).info["mode"] == "path"
    assert planner.act(at(7.5, 0.0, 1.5)).info["mode"] == "field"
