"""The footprint tiers, the `shortest` planner, and the follower that slows where the path is tight."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planners.base import Observation, RobotLimits, Task
from planners.catalogue import planner_registry
from planners.geometry import Circle, GrownSet, GrownShape, Rectangle
from planners.pursuit import PathFollower
from planners.rrtstar import RrtStarParams, plan_rrtstar
from planners.shortest import PlanningError, Shortest, ShortestParams, choose_footprint

# The compact robot (Jackal-sized): circumscribed 0.34 m, footprint 0.508 x 0.43 m.
COMPACT = RobotLimits(0.34, 2.0, 4.0, half_extents_m=(0.254, 0.215), max_accel_m_s2=3.0, track_width_m=0.39)


def _wall_with_gap(gap_m: float) -> tuple[Rectangle, ...]:
    """A wall 0.2 m thick across x = 5, 40 m long each side of a gap of `gap_m` about y = 0."""
    half = 20.0
    return (Rectangle((5.0, gap_m / 2 + half), (0.1, half)), Rectangle((5.0, -gap_m / 2 - half), (0.1, half)))


def footprint_clearance(shapes, points: np.ndarray, headings: np.ndarray, limits: RobotLimits) -> np.ndarray:
    """The footprint's clearance to the shapes at each point, headed as given (what the follower measures)."""
    return GrownSet([GrownShape(s, 0.0) for s in shapes]).footprint_clearance(np.column_stack([points, headings]),
                                                                               limits)


def _task(obstacles, goal=(10.0, 0.0), seed: int = 0, robot: RobotLimits = COMPACT) -> Task:
    return Task((0.0, 0.0), goal, (-2.0, -6.0, 12.0, 6.0), 0.3, robot, seed, tuple(obstacles))


@pytest.mark.parametrize("gap_m, label", [(1.0, "disc 0.390 m"), (0.72, "disc 0.340 m")])
def test_the_tier_is_the_safest_geometry_that_fits_the_gap(gap_m, label):
    # 0.72 m fits the 0.68 m disc but not the 0.78 m one; 1.0 m fits both.
    footprint, optimum = choose_footprint(_task(_wall_with_gap(gap_m)), margin_m=0.05, within_bounds=True)
    assert footprint.label == label
    assert optimum.length_m == pytest.approx(10.0, abs=0.05)  # straight through the gap


def test_no_tier_fits_a_gap_narrower_than_the_disc():
    with pytest.raises(PlanningError, match="no path exists"):
        choose_footprint(_task(_wall_with_gap(0.6)), margin_m=0.05, within_bounds=True)


def test_rrtstar_plans_through_the_gap_only_the_bare_disc_fits_and_says_so():
    plan = plan_rrtstar(_task(_wall_with_gap(0.72)), RrtStarParams(iterations=200, range_m=1.0))
    assert plan.stats["footprint"] == "disc 0.340 m" and plan.stats["footprint_radius_m"] == 0.34
    # Every point of the path keeps the bare disc clear of the wall.
    dense = np.vstack([a + (b - a) * t for a, b in zip(plan.path[:-1], plan.path[1:]) for t in np.linspace(0, 1, 50)])
    assert np.all(footprint_clearance(_wall_with_gap(0.72), dense, np.zeros(len(dense)),
                                      RobotLimits(0.34, 2.0, 4.0)) > 0)


def test_iterations_go_on_past_the_minimum_until_the_first_solution_and_stop_there():
    task = _task(_wall_with_gap(0.72))
    plan = plan_rrtstar(task, RrtStarParams(iterations=20, range_m=1.0))
    first = plan.stats["first_solution_iteration"]
    assert plan.stats["solution"] == "exact" and first > 20  # 20 iterations are too few for this gap
    assert first <= plan.stats["iterations"] <= first + 1  # it stopped at the first solution
    with pytest.raises(PlanningError, match="no exact solution in 25 iterations"):
        plan_rrtstar(task, RrtStarParams(iterations=20, max_iterations=25, range_m=1.0))


def test_a_seeded_plan_is_reproducible_to_the_last_digit():
    task = _task(_wall_with_gap(0.72), seed=4)
    params = RrtStarParams(iterations=300, range_m=1.0)
    a, b = plan_rrtstar(task, params), plan_rrtstar(task, params)
    assert a.path.tobytes() == b.path.tobytes() and a.stats["iterations"] == b.stats["iterations"]
    other = plan_rrtstar(_task(_wall_with_gap(0.72), seed=5), params)
    assert other.path.tobytes() != a.path.tobytes()


def test_shortest_planner_follows_the_hand_computed_optimum():
    # A disc of radius 1 midway between start and goal; the robot's disc (0.4) plus the margin (0.1) grows it
    # to 1.5: two tangents of sqrt(5^2 - 1.5^2) and an arc of 1.5 (pi - 2 acos(1.5 / 5)).
    robot = RobotLimits(0.4, 1.0, 2.0)
    planner = Shortest(ShortestParams(margin_m=0.1, to_goal_disc=False, goal_overshoot_m=0.0))
    planner.reset(_task([Circle((5.0, 0.0), 1.0)], robot=robot))
    expected = 2 * math.sqrt(25 - 1.5**2) + 1.5 * (math.pi - 2 * math.acos(1.5 / 5))
    stats = planner.stats()
    assert stats["path_cost_m"] == pytest.approx(expected, rel=1e-9)
    assert stats["footprint"] == "disc 0.500 m"
    path = planner.overlay()["global_path"]
    assert np.allclose(path[0], (0, 0)) and np.allclose(path[-1], (10, 0))
    assert np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)) == pytest.approx(expected, rel=1e-3)  # arc chords


def test_shortest_is_in_the_catalogue():
    entry = planner_registry().get("shortest")
    assert entry.uses_map and entry.description


def test_the_follower_slows_and_shortens_its_lookahead_beside_an_obstacle():
    # A straight path along y = 0; a post beside it at x = 5 leaves the rectangle 0.5 - 0.1 - 0.215 = 0.185 m.
    path = np.array([[0.0, 0.0], [10.0, 0.0]])
    post = Circle((5.0, 0.5), 0.1)
    follower = PathFollower(path, COMPACT, obstacles=[post])
    at = lambda x: int(np.argmin(np.abs(follower.path[:, 0] - x)))  # noqa: E731
    assert follower.clearance_m[at(5.0)] == pytest.approx(0.185, abs=1e-9)
    assert follower.speed_cap_m_s[at(5.0)] < 0.6 * COMPACT.max_speed_m_s
    assert follower.speed_cap_m_s[at(0.5)] == pytest.approx(COMPACT.max_speed_m_s)  # far from it: full speed
    # It brakes before the post, not at it.
    assert follower.speed_cap_m_s[at(4.5)] < follower.speed_cap_m_s[at(2.5)] < COMPACT.max_speed_m_s

    def speed_at(x: float) -> float:
        f = PathFollower(path, COMPACT, obstacles=[post])
        f.act(Observation(np.array([0.0, 0.0]), 0.0, 0.0, np.zeros((0, 2))), 2.0)  # the start turn is done
        return f.act(Observation(np.array([x, 0.0]), 0.0, 0.0, np.zeros((0, 2))), 2.0).linear_m_s

    assert speed_at(5.0) < 0.6 * speed_at(1.0)
    plain = PathFollower(path, COMPACT)  # without obstacles: no tight places at all
    assert np.all(plain.speed_cap_m_s == COMPACT.max_speed_m_s)


def test_footprint_clearance_of_the_rectangle_is_exact_against_discs_and_boxes():
    # Headed along x, the rectangle's side is 0.215 m from its centre, its front 0.254 m.
    side = footprint_clearance([Circle((0.0, 1.0), 0.1)], np.zeros((1, 2)), np.zeros(1), COMPACT)[0]
    front = footprint_clearance([Circle((1.0, 0.0), 0.1)], np.zeros((1, 2)), np.zeros(1), COMPACT)[0]
    turned = footprint_clearance([Circle((1.0, 0.0), 0.1)], np.zeros((1, 2)), np.array([math.pi / 2]), COMPACT)[0]
    box = footprint_clearance([Rectangle((0.0, 1.0), (0.5, 0.1))], np.zeros((1, 2)), np.zeros(1), COMPACT)[0]
    assert side == pytest.approx(1.0 - 0.1 - 0.215)
    assert front == pytest.approx(1.0 - 0.1 - 0.254)
    assert turned == pytest.approx(side)
    assert box == pytest.approx(1.0 - 0.1 - 0.215, abs=1e-9)
