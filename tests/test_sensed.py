"""Planning on a sensed map: the costmap from the lidar, when a planner plans again, and what it was told."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from planners.base import Movers, Observation, Rays, RobotLimits, Task
from planners.geometry import footprint_clearance
from planners.params import ParamError, parse_params
from planners.pursuit import PathFollower
from planners.safety import SafetyLayer, SafetyParams
from planners.sensed import GridFreeSpace, PlanRecord, SensedMap, follow_behind, grid_path
from planners.shortest import Shortest, ShortestParams
from testbed.episode.runner import resolve_planner, run_episode
from testbed.scenario.library import resolve_world
from testbed.scenario.world import load_world

LIMITS = RobotLimits(0.3, 1.0, 2.0)
TASK = Task((0.0, 0.0), (8.0, 0.0), (-2.0, -4.0, 10.0, 4.0), 0.3, LIMITS, seed=0)


def _wall_scan(origin, wall_x, half_height, rays=181):
    """A lidar at `origin` facing +x, 180 deg: rays that meet the wall x = wall_x (|y| <= half_height) hit it."""
    angles = np.linspace(-math.pi / 2, math.pi / 2, rays)
    d = np.column_stack([np.cos(angles), np.sin(angles)])
    with np.errstate(divide="ignore"):
        t = np.where(d[:, 0] > 1e-9, (wall_x - origin[0]) / d[:, 0], np.inf)
    hit = np.isfinite(t) & (np.abs(origin[1] + t * d[:, 1]) <= half_height) & (t <= 6.0)
    reach = np.where(hit, t, 6.0)
    return Rays(np.asarray(origin, dtype=float), np.asarray(origin) + reach[:, None] * d, hit)


def _obs(position, rays, time_s=0.0):
    return Observation(np.asarray(position, dtype=float), 0.0, time_s, np.zeros((0, 2)), rays.ends_m[rays.hit],
                       rays)


def test_an_empty_sensed_map_gives_the_straight_line():
    sensed = SensedMap(TASK, 0.05)
    sensed.update(_obs((0, 0), _wall_scan((0, 0), 100.0, 0.0)))  # nothing hit
    space = sensed.free_space(0.3, np.array(TASK.goal_m))
    path = grid_path(space, sensed.costmap, np.array(TASK.start_m), np.array(TASK.goal_m))
    assert np.array_equal(path, [[0.0, 0.0], [8.0, 0.0]])


def test_a_wall_seen_on_the_path_blocks_it_and_the_new_path_goes_round_with_the_footprints_clearance():
    sensed = SensedMap(TASK, 0.05)
    sensed.update(_obs((0, 0), _wall_scan((0, 0), 100.0, 0.0)))
    straight = np.column_stack([np.linspace(0, 8, 161), np.zeros(161)])
    sensed.watch(straight, straight[:, 0], 0.3)
    assert not sensed.blocked(0.0)
    sensed.update(_obs((0, 0), _wall_scan((0, 0), 4.0, 1.0)))  # a wall 2 m wide across the way, 4 m ahead
    assert len(sensed.fresh_m) > 10 and np.allclose(sensed.fresh_m[:, 0], 4.0)
    assert sensed.blocked(0.0) and sensed.blocked(3.5)
    assert not sensed.blocked(4.5)  # the part of the path beyond the wall is not in its way
    sensed.update(_obs((0, 0), _wall_scan((0, 0), 4.0, 1.0)))  # seen again: nothing new, nothing blocked
    assert len(sensed.fresh_m) == 0 and not sensed.blocked(0.0)
    space = sensed.free_space(0.3, np.array(TASK.goal_m))
    path = grid_path(space, sensed.costmap, np.array(TASK.start_m), np.array(TASK.goal_m))
    assert np.array_equal(path[0], TASK.start_m) and np.array_equal(path[-1], TASK.goal_m)
    dense = np.vstack([a + np.linspace(0, 1, 50)[:, None] * (b - a) for a, b in zip(path[:-1], path[1:])])
    wall = sensed.occupied_points()
    gap = np.min(np.linalg.norm(dense[:, None] - wall[None], axis=2))
    assert gap >= 0.3 - 0.05 * math.sqrt(2)  # the grid's slack: half a cell diagonal each side
    # Round one end of the wall, not far beyond it: within 10% of the shortest way round (by hand: 2 tangents).
    length = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
    by_hand = 2 * math.hypot(4.0, 1.0 + 0.3)
    assert by_hand - 0.1 < length < 1.1 * by_hand


def test_free_space_along_rays_clears_an_obstacle_that_is_no_longer_there():
    sensed = SensedMap(TASK, 0.05)
    sensed.update(_obs((0, 0), _wall_scan((0, 0), 4.0, 1.0)))
    assert sensed.costmap.occupied.sum() > 0
    sensed.update(_obs((0, 0), _wall_scan((0, 0), 100.0, 0.0, rays=1801)))  # the rays pass where the wall was
    assert sensed.costmap.occupied.sum() == 0  # (rays 7 mm apart there: every 5 cm cell of the wall crossed)


def test_hits_on_a_mover_are_no_part_of_the_map_but_its_rays_clear_the_space_before_it():
    # A wall 2 m wide at x = 4 seen once; then a mover (a disc of 0.3 m at (3, 0), seen moving) stands in front
    # of the wall's middle: the rays that hit it mark nothing and clear the cells before it, the wall's other
    # rays mark the wall. A blocked check sees no news from the mover's hits.
    sensed = SensedMap(TASK, 0.05)
    wall = _wall_scan((0, 0), 4.0, 1.0)
    on_mover = np.abs(wall.ends_m[:, 1]) < 0.3 * 4.0 / 3.0  # the rays that pass within the disc's shadow
    ends = wall.ends_m.copy()
    ends[on_mover] *= (3.0 - 0.3) / 4.0  # cut short at about the disc's near side
    scan = Rays(wall.origin_m, ends, wall.hit)
    movers = Movers(ends[on_mover], np.zeros((int(on_mover.sum()), 2)), np.array([[3.0, 0.0]]),
                    np.array([[0.0, 1.0]]), np.array([0.3]))
    straight = np.column_stack([np.linspace(0, 8, 161), np.zeros(161)])
    sensed.watch(straight, straight[:, 0], 0.3)
    obs = Observation(np.zeros(2), 0.0, 0.0, np.zeros((0, 2)), ends[wall.hit], scan, movers=movers)
    sensed.update(obs)
    marked = sensed.occupied_points()
    assert len(marked) and np.allclose(marked[:, 0], 4.0, atol=0.05)  # the wall's ends only
    assert np.all(np.abs(marked[:, 1]) >= 0.3)
    # The news is the wall's, not the mover's: the straight path passes 0.4 m from the wall's seen part, and
    # what stands on it is the mover, which the map does not hold (the safety layer minds it).
    assert np.allclose(sensed.fresh_m[:, 0], 4.0) and not sensed.blocked(0.0)
    grid = sensed.costmap
    grid.add_points(np.array([[2.0, 0.0]]))  # a cell the mover left behind, on its rays' way: cleared
    sensed.update(obs)
    assert not grid.occupied_at(np.array([[2.0, 0.0]]))[0] and len(sensed.fresh_m) == 0


def test_the_grids_single_segment_check_answers_as_its_batch_check():
    sensed = SensedMap(TASK, 0.05)
    sensed.update(_obs((0, 0), _wall_scan((0, 0), 4.0, 1.0)))
    space = sensed.free_space(0.3, np.array(TASK.goal_m))
    rng = np.random.default_rng(5)
    a, b = rng.uniform([-2, -4], [10, 4], (400, 2)), rng.uniform([-2, -4], [10, 4], (400, 2))
    batch = space.segments_free(a, b)
    assert 0.2 < batch.mean() < 0.95
    assert [space.segment_free(p, q) for p, q in zip(a, b)] == batch.tolist()
    assert isinstance(space, GridFreeSpace)


def test_plan_record_counts_plans_by_reason():
    record = PlanRecord()
    record.add("first", 0.5, failed=False)
    record.add("blocked", 0.25, failed=False)
    record.add("blocked", 1.0, failed=True)
    record.add("off_path", 0.25, failed=False)
    assert record.stats() == {"plans": 4, "replans": 3, "plan_failures": 1, "replans_blocked": 2,
                              "replans_off_path": 1, "replans_no_progress": 0, "replan_time_s": 2.0,
                              "max_plan_time_s": 1.0}


def test_plan_record_counts_rrtstars_plans_that_took_the_grids_path():
    record = PlanRecord()
    record.add("first", 0.5, failed=False, stats={"solution": "exact"})
    record.add("blocked", 0.25, failed=False, stats={"solution": "grid"})
    record.add("blocked", 0.25, failed=True)
    assert record.stats()["grid_paths"] == 1
    shortest = PlanRecord()  # plans that are not RRT*'s (no solution reported): no such count
    shortest.add("first", 0.5, failed=False, stats={"path_cost_m": 8.0})
    assert "grid_paths" not in shortest.stats()


def test_where_rrtstar_finds_no_path_within_its_sensed_cap_it_takes_the_grids_own():
    """A wall 2.4 m wide across the way: RRT* held to 30 iterations does not get round it to the goal 8 m off in
    1 m edges, so the plan is the grid's path, each segment free as RRT*'s motions are checked; with its
    default cap it finds its own (exact) path."""
    from planners.rrtstar import RrtStarParams, plan_rrtstar_sensed
    from planners.shortest import footprint_tiers

    task = TASK
    sensed = SensedMap(task, 0.05)
    sensed.update(_obs((0, 0), _wall_scan((0, 0), 4.0, 1.2)))
    plan = plan_rrtstar_sensed(task, RrtStarParams(iterations=20, sensed_max_iterations=30), sensed)
    assert plan.stats["solution"] == "grid" and plan.stats["iterations"] == 30
    path = plan.path
    assert np.array_equal(path[0], task.start_m) and np.array_equal(path[-1], task.goal_m)
    radius = plan.stats["footprint_radius_m"]
    assert radius in [f.radius_m for f in footprint_tiers(task.robot, 0.05)]
    space = sensed.free_space(radius, np.array(task.goal_m))
    assert all(space.segment_free(a, b) for a, b in zip(path[:-1], path[1:]))
    assert abs(plan.stats["path_cost_m"] - float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))) < 1e-12
    assert np.max(np.abs(path[:, 1])) > 1.2  # round the end of the wall
    exact = plan_rrtstar_sensed(task, RrtStarParams(), sensed)
    assert exact.stats["solution"] == "exact" and exact.stats["iterations"] <= 20000


def test_rrtstars_sensed_cap_must_be_positive():
    from planners.rrtstar import RrtStarParams

    with pytest.raises(ValueError, match="sensed_max_iterations"):
        RrtStarParams(sensed_max_iterations=0)


def test_an_unknown_map_mode_is_refused_with_the_modes_listed():
    with pytest.raises(ParamError, match="map must be one of known, sensed"):
        parse_params(ShortestParams, ["map=prior"], "shortest")


@pytest.mark.parametrize("planner, mode", [("shortest", "known"), ("shortest@map=sensed", "sensed"),
                                           ("rrtstar@map=sensed", "sensed"), ("apf-guided@map=sensed", "sensed"),
                                           ("dwa", "sensed"), ("apf-tangential", "none")])
def test_each_planners_map_mode(planner, mode):
    from testbed.episode.runner import build_params

    entry = resolve_planner(planner)
    assert entry.map_mode(build_params(entry, [])) == mode


def test_a_sensed_map_planner_is_told_nothing_of_the_obstacles_and_plans_after_the_first_scan(monkeypatch):
    told = []
    original = Shortest.reset

    def reset(self, task):
        told.append(task.known_obstacles)
        original(self, task)
        told.append(self.follower)  # no path before the first scan

    monkeypatch.setattr(Shortest, "reset", reset)
    world = load_world(resolve_world("trap"))
    result = run_episode(world, "shortest@map=sensed", robot="husky", seed=0)
    assert told == [None, None]
    assert result.map == "sensed" and result.to_dict()["map"] == "sensed"
    assert result.outcome == "goal", result.message
    stats = result.planner_stats
    # The trap is seen from the start; its far side and the walls' ends as the robot drives: every replan is a
    # blocked path, never a lack of progress (no going back and forth between dead ends).
    assert stats["plans"] >= 2 and stats["replans_no_progress"] == 0 and stats["replans_off_path"] == 0
    assert stats["replans_blocked"] == stats["replans"]
    assert result.length_ratio < 1.6  # the known map's shortest is the optimum: round the trap, not into it

    known = run_episode(world, "shortest", robot="husky", seed=0)
    assert known.map == "known" and known.outcome == "goal"
    # Both round the trap on the same side: what was not known cost little here; neither beats the optimum.
    assert min(known.path_length_m, result.path_length_m) >= known.optimal_length_m - 0.05


def test_deadline_misses_count_the_steps_slower_than_the_control_period():
    from testbed.evaluation.metrics import EpisodeRecord, compute_metrics

    trajectory = np.array([[0.0, 0, 0, 0], [1.0, 1, 0, 0]])
    record = EpisodeRecord(outcome="goal", trajectory=trajectory, time_s=1.0, collisions=0, min_clearance_m=1.0,
                           optimal_length_m=1.0, step_ms=[10.0, 60.0, 50.0, 1000.0], control_period_s=0.05,
                           estimate_ms=[], estimation={}, planning_time_s=0.0, wall_time_s=0.0)
    metrics = compute_metrics(record)
    assert metrics["deadline_misses"] == 2  # 60 and 1000 ms; 50 ms is on time
    assert metrics["p95_step_ms"] == pytest.approx(np.percentile([10.0, 60.0, 50.0, 1000.0], 95))


# --- maps out of date: obstacles marked in_map: false -----------------------------------------------------------

TRAP_UNMAPPED_WALL = """name: trap-unmapped
description: the trap world with a wall across the way round it that the map leaves out
bounds: [-4, -7, 14, 7]
start: [0, 0]
goal: [10, 0]
obstacles:
  - {type: box, xy: [5.0, 0.0], size: [0.4, 5.4]}
  - {type: box, xy: [3.5, 2.5], size: [3.4, 0.4]}
  - {type: box, xy: [3.5, -2.5], size: [3.4, 0.4]}
  - {type: box, xy: [5.0, 4.6], size: [0.4, 4.8], in_map: false}
"""


def test_in_map_false_leaves_an_obstacle_out_of_the_map_and_bad_values_name_the_field(tmp_path):
    from testbed.errors import WorldError
    from testbed.scenario.shapes import mapped_shapes, world_shapes

    path = tmp_path / "w.yaml"
    path.write_text(TRAP_UNMAPPED_WALL)
    world = load_world(path)
    assert world.unmapped == {3}
    assert len(world_shapes(world)) == 4 and mapped_shapes(world) == world_shapes(world)[:3]
    path.write_text(TRAP_UNMAPPED_WALL.replace("in_map: false", "in_map: 'no'"))
    with pytest.raises(WorldError, match=r"obstacles\[3\]\.in_map.*must be true or false"):
        load_world(path)


def test_a_planner_given_an_out_of_date_map_is_labelled_prior_and_replans_round_what_it_left_out(tmp_path, monkeypatch):
    path = tmp_path / "trap-unmapped.yaml"
    path.write_text(TRAP_UNMAPPED_WALL)
    world = load_world(path)
    told = []
    original = Shortest.reset

    def reset(self, task):
        told.append((len(task.known_obstacles), task.prior_map))
        original(self, task)

    monkeypatch.setattr(Shortest, "reset", reset)
    result = run_episode(world, "shortest", robot="husky", seed=0)
    assert told == [(3, True)]  # the map without the unmapped wall, and word that it may be out of date
    assert result.map == "prior"
    assert result.outcome == "goal" and result.collisions == 0, result.message
    # The map's shortest way round the trap's top is walled off: seen, then planned round (below the trap).
    assert result.planner_stats["replans_blocked"] >= 1
    assert float(np.min(result.trajectory[:, 2])) < -2.5


def test_generated_worlds_with_unmapped_obstacles_are_the_same_worlds_with_some_marked(tmp_path):
    from testbed.scenario.generators import generate

    (plain,) = generate("traps", 1, 4, "compact", tmp_path / "plain")
    (marked,) = generate("traps", 1, 4, "compact", tmp_path / "marked", unmapped=0.3)
    (again,) = generate("traps", 1, 4, "compact", tmp_path / "again", unmapped=0.3)
    assert marked.name == "traps-4-000-u30.yaml" and marked.read_bytes() == again.read_bytes()
    a, b = load_world(plain), load_world(marked)
    assert a.obstacles == b.obstacles and not a.unmapped
    assert len(b.unmapped) == round(0.3 * len(b.obstacles)) == 3


def test_planning_charged_to_simulated_time_holds_the_last_command_and_is_reproducible():
    world = load_world(resolve_world("fig5a"))
    free = run_episode(world, "shortest@map=sensed", robot="husky", seed=0)
    params = ["charge_per_plan_s=0.5"]
    charged = run_episode(world, "shortest@map=sensed", robot="husky", seed=0, params=params)
    again = run_episode(world, "shortest@map=sensed", robot="husky", seed=0, params=params)
    assert np.array_equal(charged.trajectory, again.trajectory)
    # The first plan comes after the first scan and costs 0.5 s: the robot stands still (no command before it)
    # for the ten control steps up to t = 0.5 s, where without the charge it is already on its way.
    start = charged.trajectory[0, 1:3]
    rows = charged.trajectory[:, 0] <= 0.5 + 1e-9
    assert rows.sum() == 11 and np.allclose(charged.trajectory[rows, 1:3], start, atol=1e-3)
    assert np.linalg.norm(free.trajectory[10, 1:3] - start) > 0.05
    assert charged.outcome == free.outcome == "goal"
    assert charged.time_s >= free.time_s + 0.5 - 1e-9


def _segment_points(a, b, spacing=0.02):
    n = int(math.ceil(np.linalg.norm(np.subtract(b, a)) / spacing)) + 1
    return np.linspace(a, b, n)


def test_a_sensed_map_planner_does_not_go_back_and_forth_between_two_dead_ends():
    """Two pockets side by side, open towards the start, their ends not seen yet. The plan goes into one; once its
    end is seen, into the other; once that end is seen too, round the outside, never back into the first."""
    task = Task((0.0, 0.0), (17.0, 0.0), (-3.0, -9.0, 20.0, 9.0), 0.3, RobotLimits(0.67, 1.0, 2.0), seed=0)
    sensed = SensedMap(task, 0.05)
    arms = [_segment_points((3.0, y), (13.5, y)) for y in (3.0, 0.0, -3.0)]
    ends = {+1: _segment_points((13.5, 0.0), (13.5, 3.0)), -1: _segment_points((13.5, 0.0), (13.5, -3.0))}

    def plan_after_seeing(*points):
        for p in points:
            sensed.costmap.add_points(p)
        space = sensed.free_space(0.72, np.array(task.goal_m))
        return grid_path(space, sensed.costmap, np.array(task.start_m), np.array(task.goal_m))

    def pocket_of(path):
        dense = np.vstack([a + np.linspace(0, 1, 40)[:, None] * (b - a) for a, b in zip(path[:-1], path[1:])])
        inside = (dense[:, 0] > 4.0) & (dense[:, 0] < 13.0) & (np.abs(dense[:, 1]) < 3.0)
        return int(np.sign(np.median(dense[inside, 1]))) if inside.any() else 0, float(np.abs(dense[:, 1]).max())

    first, _ = pocket_of(plan_after_seeing(*arms))
    assert first in (1, -1)  # straight through a pocket that looks open
    second, _ = pocket_of(plan_after_seeing(ends[first]))
    assert second == -first  # its end seen: the other pocket, not the first again
    third, widest = pocket_of(plan_after_seeing(ends[second]))
    assert third == 0 and widest > 3.0 + 0.67  # both ends seen: round the outside


def test_where_the_footprint_cannot_turn_in_place_the_follower_drives_its_arc_instead_of_standing():
    # A corridor 0.64 m wide (walls at x = +-0.32) for the compact rectangle (0.508 x 0.43 m, its turning disc
    # 0.334 m in radius: no room to turn), heading 0.3 rad left of the path along x = 0. The follower, its
    # allowance small, asks to turn in place; the layer refuses and, inside its margin, stands: stuck for good.
    # follow_behind drives the follower's arc instead, through the layer, and comes no closer to the walls.
    limits = RobotLimits(0.34, 2.0, 3.0, half_extents_m=(0.254, 0.215), max_accel_m_s2=3.0, track_width_m=0.39)
    y = np.arange(-2.0, 4.0, 0.01)
    walls = np.vstack([np.column_stack([np.full(len(y), -0.32), y]), np.column_stack([np.full(len(y), 0.32), y])])

    def drive(behind: bool) -> tuple[float, float]:
        follower = PathFollower(np.array([[0.0, -1.0], [0.0, 3.0]]), limits, surface_points=walls, under_way=True)
        layer = SafetyLayer(limits, SafetyParams(), 0.05)
        x, yy, yaw, speed = 0.0, 0.0, math.pi / 2 + 0.3, 0.0
        least = float(footprint_clearance(np.array([x, yy, yaw]), walls, limits))
        for k in range(60):  # 3 s, the unicycle integrated by hand
            o = Observation(np.array([x, yy]), yaw, 0.05 * k, np.zeros((0, 2)), walls)
            command = follow_behind(follower, layer, o, speed) if behind else layer.filter(o, follower.act(o, speed))
            if k == 0:
                assert command.info.get("turn_refused") is (True if behind else None)
            speed = command.linear_m_s
            x, yy = x + 0.05 * speed * math.cos(yaw), yy + 0.05 * speed * math.sin(yaw)
            yaw += 0.05 * command.angular_rad_s
            least = min(least, float(footprint_clearance(np.array([x, yy, yaw]), walls, limits)))
        return yy, least

    start = float(footprint_clearance(np.array([0.0, 0.0, math.pi / 2 + 0.3]), walls, limits))
    assert start < SafetyParams().safety_margin_m  # inside the margin already: the layer's strictest case
    assert drive(False) == (0.0, start)
    along, least = drive(True)
    assert along > 0.4 and least >= start - 0.002  # (the arc's first step may lose a millimetre, within the floor)


def test_a_complete_known_map_is_watched_for_what_it_does_not_hold():
    """Hits on a known shape (within 0.1 m: the lidar's noise) are its surface; a hit outside every known shape
    within the layer's reach is news (on such a map only a mover); one beyond the reach, or without rays, is not."""
    from planners.geometry import Rectangle
    from planners.sensed import UnmappedWatch

    wall = _wall_scan((0, 0), 2.0, 1.0)
    watch = UnmappedWatch([Rectangle((2.1, 0.0), (0.1, 1.0), 0.0)])  # the wall's near face at x = 2
    assert not watch.sees(_obs((0, 0), wall), 3.0)
    noisy = Rays(wall.origin_m, wall.ends_m - np.array([0.09, 0.0]), wall.hit)  # 9 cm short of it: still its own
    assert not watch.sees(_obs((0, 0), noisy), 3.0)
    short = Rays(wall.origin_m, wall.ends_m - np.array([0.11, 0.0]), wall.hit)  # 11 cm short: something else
    assert watch.sees(_obs((0, 0), short), 3.0)
    assert not watch.sees(_obs((0, 0), short), 1.5)  # ... but out of reach: nearest hit 2 - 0.11 m away
    assert UnmappedWatch([]).sees(_obs((0, 0), wall), 3.0)  # an empty map explains nothing
    no_rays = Observation(np.zeros(2), 0.0, 0.0, np.zeros((0, 2)), short.ends_m[short.hit])
    assert not watch.sees(no_rays, 3.0)


@pytest.mark.parametrize("planner", ["shortest", "rrtstar"])
def test_a_known_map_planner_stops_short_of_a_mover_it_has_not_seen_move(planner, tmp_path):
    """A pole on the straight path, moving 5 cm/s (too slow to be classed a mover): the map (empty) does not hold
    it, so the safety layer minds it from the first scan. Before, the layer waited for something to be seen to
    move and the robot drove into it at 1.1 s (collision_by robot)."""
    path = tmp_path / "pole.yaml"
    path.write_text("name: pole\nbounds: [-2, -4, 10, 4]\nstart: [0, 0]\ngoal: [8, 0]\ntime_limit_s: 6\nobstacles:\n"
                    "  - {type: cylinder, radius: 0.3, motion: {waypoints: [[2.5, -0.05], [2.5, 0.05]], "
                    "speed_m_s: 0.05}}\n")
    result = run_episode(load_world(path), planner, robot="compact", seed=0)
    assert result.outcome == "timeout" and result.metrics["collisions"] == 0
    assert result.metrics["min_clearance_m"] >= 0.05 - 0.02  # the margin, less the base's lag
    assert 1.5 <= float(result.trajectory[-1, 1]) < 2.5 - 0.3  # it went on, and stopped short of the pole


def test_a_complete_known_map_planner_evaded_off_its_path_plans_a_new_one_from_where_it_is():
    """Among movers, the robot farther than off_path_m (1 m) from its path plans again from where it stands (a
    path whose start is there); within 1 m of it, or with nothing seen to move, it follows the old one."""
    from planners.geometry import Rectangle

    task = replace(TASK, robot=RobotLimits(0.3, 1.0, 2.0, half_extents_m=(0.2, 0.2)),
                   known_obstacles=(Rectangle((4.0, 0.0), (0.5, 1.5), 0.0),))
    far = np.array([[9.0, 3.5]]) + 0.3 * np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
    movers = Movers(far, np.zeros_like(far), np.array([[9.0, 3.5]]), np.zeros((1, 2)), np.array([0.3]))

    def seen(position, with_movers=True):
        return Observation(np.asarray(position, dtype=float), 0.0, 1.0, far[:1], far,
                           movers=movers if with_movers else None)

    planner = Shortest(ShortestParams())
    planner.reset(task)
    first = planner.path.copy()
    planner.act(seen((1.0, -0.5)))  # within 1 m of the path
    planner.act(seen((2.0, -3.0), with_movers=False))  # off it, but nothing moves
    assert np.array_equal(planner.path, first) and "replans_off_path" not in planner.stats()
    command = planner.act(seen((2.0, -3.0)))
    assert not np.array_equal(planner.path, first) and np.allclose(planner.path[0], (2.0, -3.0))
    assert planner.stats()["replans_off_path"] == 1 and command.linear_m_s > 0
    assert np.linalg.norm(planner.path[-1] - task.goal_m) <= task.goal_tolerance_m
