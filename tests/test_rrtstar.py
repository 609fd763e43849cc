"""RRT*: exact, valid, reproducible plans; and a path follower that keeps to its path."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from conftest import HANG_GUARD_S, REPO
from planners.base import Observation, RobotLimits, Task
from planners.geometry import GrownSet, GrownShape, signed_distance
from planners.pursuit import PathFollower
from planners.rrtstar import PlanningError, RrtStarParams, plan_rrtstar
from testbed.episode.runner import run_episode
from testbed.evaluation.shortest_path import optimal_path
from testbed.scenario.library import bundled_worlds
from testbed.scenario.robots import get_robot
from testbed.scenario.shapes import world_shapes
from testbed.scenario.world import load_world
from testbed.sim.simulation import CONTROL_DT_S, PHYSICS_DT_S, Simulation

HUSKY = get_robot("husky")
LIMITS = RobotLimits(HUSKY.footprint_radius_m, HUSKY.max_speed_m_s, HUSKY.max_yaw_rate_rad_s)


def _task(world, seed: int = 0) -> Task:
    return Task(world.start, world.goal, world.bounds, world.goal_tolerance, LIMITS, seed, world_shapes(world))


@pytest.mark.parametrize("name", sorted(bundled_worlds()))
def test_exact_solution_on_every_bundled_world_and_dense_recheck_is_valid(name):
    world = load_world(bundled_worlds()[name])
    params = RrtStarParams()
    plan = plan_rrtstar(_task(world), params)
    assert plan.stats["solution"] == "exact"
    assert plan.stats["iterations"] == max(params.iterations, plan.stats["first_solution_iteration"])
    radius = plan.stats["footprint_radius_m"]
    assert plan.stats["footprint"] == f"disc {radius:.3f} m"
    assert np.allclose(plan.path[0], world.start)
    assert np.linalg.norm(plan.path[-1] - np.asarray(world.goal)) <= params.goal_tolerance_m
    # Independent re-check: every 5 mm along the path, against each true shape one at a time.
    dense = np.vstack([a + (b - a) * t for a, b in zip(plan.path[:-1], plan.path[1:])
                       for t in np.linspace(0, 1, max(2, int(np.linalg.norm(b - a) / 0.005)))])
    for shape in world_shapes(world):
        assert np.all(signed_distance(shape, dense) > radius - 1e-9)


_PLAN_SNIPPET = """
import json, sys
from planners.base import Task, RobotLimits
from planners.rrtstar import plan_rrtstar, RrtStarParams
from testbed.scenario.robots import get_robot
from testbed.scenario.shapes import world_shapes
from testbed.scenario.world import load_world
from testbed.scenario.library import bundled_worlds
w = load_world(bundled_worlds()["fig67"]); r = get_robot("husky")
limits = RobotLimits(r.footprint_radius_m, r.max_speed_m_s, r.max_yaw_rate_rad_s)
out = []
for seed in map(int, sys.argv[1:]):
    p = plan_rrtstar(Task(w.start, w.goal, w.bounds, w.goal_tolerance, limits, seed, world_shapes(w)),
                     RrtStarParams(iterations=1500))
    out.append([repr(float(v)) for v in p.path.ravel()])
print(json.dumps(out))
"""


def test_same_seed_same_path_in_two_processes_and_after_other_seeds():
    def paths(*seeds):
        proc = subprocess.run([sys.executable, "-c", _PLAN_SNIPPET, *map(str, seeds)], capture_output=True,
                              text=True, cwd=REPO, timeout=HANG_GUARD_S)
        assert proc.returncode == 0, proc.stderr
        assert proc.stderr == ""  # OMPL is quiet unless asked, and leaks nothing at exit
        return json.loads(proc.stdout)

    first = paths(3)
    second = paths(5, 3, 3)  # a worker that ran another seed first, then the same one twice
    assert first[0] == second[1] == second[2]  # to the last digit
    assert first[0] != second[0]


# Measured (seeds 0-9, 5000 iterations): median 1.039, range 1.036-1.042 of the exact shortest
# path (the 0.05 m margin accounts for part of it). 1000 iterations: median 1.047.
MEDIAN_RATIO_BOUND = 1.06


def test_median_length_ratio_over_seeds_on_fig67():
    world = load_world(bundled_worlds()["fig67"])
    optimal = optimal_path(world, HUSKY.footprint_radius_m).length_m
    ratios = [plan_rrtstar(_task(world, seed), RrtStarParams()).stats["path_cost_m"] / optimal for seed in range(5)]
    assert np.median(ratios) < MEDIAN_RATIO_BOUND
    assert min(ratios) >= 1.0 - 0.05 / optimal  # never shorter than the optimum (goal tolerance aside)


def test_no_solution_is_an_error_outcome_not_a_crash(write_world):
    trap = write_world("""\
name: walled
bounds: [-2, -4, 14, 4]
start: [0, 0]
goal: [10, 0]
obstacles:
  - {type: box, xy: [10, 2], size: [4, 0.4]}
  - {type: box, xy: [10, -2], size: [4, 0.4]}
  - {type: box, xy: [8, 0], size: [0.4, 4]}
  - {type: box, xy: [12, 0], size: [0.4, 4]}
""")
    world = load_world(trap)
    with pytest.raises(PlanningError):
        plan_rrtstar(_task(world), RrtStarParams(iterations=300))
    result = run_episode(world, "rrtstar", model="pointmass", params=["iterations=300"])
    assert result.outcome == "error" and "no path exists for the footprint" in result.message


def test_planner_stats_are_recorded():
    result = run_episode(load_world(bundled_worlds()["fig5a"]), "rrtstar", model="pointmass",
                         params=["iterations=800", "goal_bias=0.1"])
    stats = result.planner_stats
    assert result.success
    assert stats["iterations"] == 800 and stats["goal_bias"] == 0.1 and stats["solution"] == "exact"
    assert stats["footprint"] == "disc 0.670 m" and stats["footprint_tier"] == 1  # husky: 0.62 + 0.05
    assert 1 <= stats["first_solution_iteration"] <= 800 and stats["tree_states"] > 100
    assert stats["path_cost_m"] >= result.optimal_length_m - 0.05
    assert result.params["iterations"] == 800


def _follow(path: np.ndarray, world_text: str, write_world, robot: str = "husky", obstacles: bool = False):
    spec = get_robot(robot)
    limits = spec.limits() if obstacles else RobotLimits(spec.footprint_radius_m, spec.max_speed_m_s,
                                                          spec.max_yaw_rate_rad_s)
    world = load_world(write_world(world_text))
    follower = PathFollower(path, limits, obstacles=world_shapes(world) if obstacles else None)
    errors, poses = [], []
    with Simulation(world, spec) as sim:
        speed = spec.max_speed_m_s
        for step in range(int(60 / CONTROL_DT_S)):
            pose = sim.pose()
            obs = Observation(pose.xy, pose.yaw, step * CONTROL_DT_S, np.zeros((0, 2)))
            command = follower.act(obs, speed)
            speed = command.linear_m_s
            sim.drive(command.linear_m_s, command.angular_rad_s)
            sim.step(int(round(CONTROL_DT_S / PHYSICS_DT_S)))
            errors.append(follower.cross_track_error_m(sim.pose().xy))
            poses.append((sim.pose().x, sim.pose().y, sim.pose().yaw))
            if math.dist((sim.pose().x, sim.pose().y), path[-1]) < 0.3:
                return np.array(errors), True, np.array(poses)
    return np.array(errors), False, np.array(poses)


EMPTY = """\
name: empty
bounds: [-5, -8, 15, 8]
start: [0, 0]
start_yaw: 0.0
goal: [10, 0]
obstacles: []
"""


def test_follower_keeps_to_a_straight_path_and_arrives(write_world):
    errors, arrived, _ = _follow(np.array([[0.0, 0.0], [10.0, 0.0]]), EMPTY, write_world)
    assert arrived
    assert errors.max() < 0.02  # measured 0.003 m


# Measured: husky (1 m/s) max 0.058 m, median 0.016; compact (2 m/s) max 0.072 m, median 0.057 (0.20 m before the
# follower held v x w within the base's lateral grip).
# Pure pursuit cuts inside a curve by about L^2 / 8R: 0.04 m at 1 m/s, 0.06 m at 2 m/s (L = 1.2 m).
@pytest.mark.parametrize("robot, max_error_m, median_error_m", [("husky", 0.1, 0.04), ("compact", 0.3, 0.08)])
def test_follower_keeps_to_a_curved_path_and_arrives(robot, max_error_m, median_error_m, write_world):
    # A half circle of radius 3 m, started facing along it.
    t = np.linspace(-math.pi / 2, math.pi / 2, 60)
    path = np.column_stack([3 * np.cos(t), 3 + 3 * np.sin(t)])
    errors, arrived, _ = _follow(path, EMPTY.replace("goal: [10, 0]", "goal: [0, 6]"), write_world, robot)
    assert arrived
    assert errors.max() < max_error_m
    assert np.median(errors) < median_error_m


def test_follower_slows_beside_a_post_on_the_inside_of_a_curve_and_keeps_inside_the_margin(write_world):
    # The compact's half circle of radius 3 m, with a post inside it that leaves the rectangle 0.1 m.
    t = np.linspace(-math.pi / 2, math.pi / 2, 60)
    path = np.column_stack([3 * np.cos(t), 3 + 3 * np.sin(t)])
    text = EMPTY.replace("goal: [10, 0]", "goal: [0, 6]").replace(
        "obstacles: []", "obstacles:\n  - {type: cylinder, xy: [2.585, 3.0], radius: 0.1}")
    errors, arrived, poses = _follow(path, text, write_world, "compact", obstacles=True)
    assert arrived
    beside = np.hypot(poses[:, 0] - 2.585, poses[:, 1] - 3.0) < 1.0
    # Measured: 0.050 m off the path beside the post, all of it outwards (the skid-steer base turns at about
    # 0.8 of the command), at 0.26-0.9 m/s; the rectangle kept 0.1 m from the post throughout.
    assert beside.any() and errors[beside].max() < 0.075
    shapes = GrownSet([GrownShape(s, 0.0) for s in world_shapes(load_world(write_world(text)))])
    clearance = shapes.footprint_clearance(poses[:, :3], get_robot("compact").limits())
    assert clearance.min() > 0.1 - RrtStarParams().margin_m  # never nearer the post than the margin allows


@pytest.mark.parametrize("model", ["pointmass", "pybullet"])
def test_rrtstar_goes_round_a_concave_trap(model):
    result = run_episode(load_world(bundled_worlds()["trap"]), "rrtstar", model=model)
    assert result.outcome == "goal" and result.collisions == 0
    assert result.length_ratio < 1.1


def test_the_clearance_grid_answers_as_the_exact_test():
    """RRT*'s motion checks go through a grid prefilter; on 4000 random segments and points it answers exactly."""
    from planners.freespace import ClearanceGrid
    from testbed.scenario.library import resolve_world

    world = load_world(resolve_world("barn:60"))
    grown = GrownSet([GrownShape(s, 0.39) for s in world_shapes(world)])
    grid = ClearanceGrid(grown, world.bounds)
    rng = np.random.default_rng(7)
    xmin, ymin, xmax, ymax = world.bounds
    a = rng.uniform([xmin, ymin], [xmax, ymax], (4000, 2))
    b = a + rng.normal(0.0, 1.5, (4000, 2))  # some leave the grid: those go to the exact test
    exact = grown.segment_clearance(a, b) > 0.0
    fast = np.array([grid.segment_free(p, q) for p, q in zip(a, b)])
    assert np.array_equal(fast, exact) and 0.1 < exact.mean() < 0.9
    points_exact = grown.point_clearance(a) > 0.0
    assert np.array_equal(np.array([grid.point_free(p) for p in a]), points_exact)
