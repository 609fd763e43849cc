"""The dynamic window planner on hand-made inputs: its window, its admissible arcs, its navigation function."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planners import arcs
from planners.base import Observation, RobotLimits, Task
from planners.dwa import Dwa, DwaParams, dynamic_window, sample_window, standing_floor
from planners.freespace import PointIndex
from planners.geometry import footprint_clearance

# The compact robot's limits (testbed.scenario.robots), written out so the test needs no testbed.
COMPACT = RobotLimits(0.34, 2.0, 3.0, half_extents_m=(0.254, 0.215), max_accel_m_s2=3.0, max_yaw_accel_rad_s2=8.0,
                      track_width_m=0.39)


def _planner(goal=(10.0, 0.0), bounds=(-2.0, -4.0, 12.0, 4.0), period_s=0.05, **params) -> Dwa:
    planner = Dwa(DwaParams(**params))
    planner.reset(Task(start_m=(0.0, 0.0), goal_m=goal, bounds=bounds, goal_tolerance_m=0.3, robot=COMPACT, seed=0,
                       control_period_s=period_s))
    return planner


def _obs(pose, points, time_s=0.0) -> Observation:
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    near = arcs.near_points(points, np.asarray(pose[:2]), 6.0)
    return Observation(np.array(pose[:2], dtype=float), float(pose[2]), time_s, near[:1], near)


def _line(a, b, spacing=0.05) -> np.ndarray:
    n = int(math.ceil(np.linalg.norm(np.subtract(b, a)) / spacing)) + 1
    return np.linspace(a, b, n)


def _drive(planner: Dwa, pose, points, steps: int):
    """Follow the commands exactly (a perfect unicycle at 20 Hz); the poses visited and the commands."""
    poses, commands = [np.array(pose, dtype=float)], []
    for k in range(steps):
        command = planner.act(_obs(poses[-1], points, 0.05 * k))
        commands.append(command)
        poses.append(arcs.rollout(tuple(poses[-1]), np.array([command.linear_m_s]),
                                  np.array([command.angular_rad_s]), np.array([0.05]))[0, 0])
    return np.array(poses), commands


def test_the_window_is_what_one_period_of_acceleration_reaches():
    # From (0.5 m/s, 0.2 rad/s): v within 0.5 -+ 3 x 0.05 = [0.35, 0.65], w within 0.2 -+ 8 x 0.05 = [-0.2, 0.6].
    window = dynamic_window((0.5, 0.2), COMPACT, 0.05)
    assert window == pytest.approx((0.35, 0.65, -0.2, 0.6))
    v, w = sample_window(window, 7, 15)
    assert np.all(np.abs(v - 0.5) <= 0.15 + 1e-12) and np.all(np.abs(w - 0.2) <= 0.4 + 1e-12)
    assert 0.0 in w  # the straight arc is always a candidate where the window holds it
    # At the limits the window is cut: from top speed it only keeps or slows; from rest it may reverse a little.
    assert dynamic_window((2.0, 3.0), COMPACT, 0.05) == pytest.approx((1.85, 2.0, 2.6, 3.0))
    assert dynamic_window((0.0, 0.0), COMPACT, 0.05, reverse_m_s=0.2)[:2] == pytest.approx((-0.15, 0.15))


def test_the_window_spans_the_tasks_control_period():
    """The period comes from the task: at 10 Hz one step reaches twice as far as at 20 Hz (from rest, in the
    open: v up to 3 m/s^2 x 0.1 s = 0.3 m/s, against 0.15)."""
    for period_s, reach in ((0.05, 0.15), (0.1, 0.3)):
        planner = _planner(period_s=period_s)
        scored = planner.evaluate(_obs((0.0, 0.0, 0.0), np.zeros((0, 2))))
        assert scored["window"][1] == pytest.approx(reach)


def test_every_command_the_planner_gives_is_within_the_window_of_the_last():
    planner = _planner()
    points = np.vstack([_line((2.0, -1.0), (2.0, 1.0)), _line((4.0, 0.5), (4.0, 3.0))])
    _, commands = _drive(planner, (0.0, 0.0, 0.0), points, 60)
    last = (0.0, 0.0)
    for command in commands:
        assert abs(command.angular_rad_s - last[1]) <= 8.0 * 0.05 + 1e-9
        # The linear speed only moves by more where the rim-speed cap takes it down (|v| + |w| 0.195 <= 2).
        assert command.linear_m_s - last[0] <= 3.0 * 0.05 + 1e-9
        assert command.linear_m_s >= last[0] - 3.0 * 0.05 - 1e-9 or \
            abs(command.linear_m_s) + abs(command.angular_rad_s) * 0.195 >= 2.0 - 1e-9
        last = (command.linear_m_s, command.angular_rad_s)


def test_an_arc_into_a_wall_it_cannot_stop_for_is_inadmissible():
    # At 1 m/s the robot needs 1 / (2 x 3) = 0.167 m to stop. A wall 0.4 m ahead of the centre leaves
    # 0.4 - 0.254 (half length) - 0.03 (margin) = 0.116 m: straight on is inadmissible. With the wall 1.5 m
    # ahead (1.216 m of room) it is admissible.
    params = dict(latency_s=0.0, speed_margin_s=0.0, margin_m=0.03, reverse_m_s=0.0)
    for wall_x, expected in ((0.4, False), (1.5, True)):
        planner = _planner(**params)
        planner._last = (1.0, 0.0)
        obs = _obs((0.0, 0.0, 0.0), _line((wall_x, -1.0), (wall_x, 1.0)))
        planner.update_map(obs)
        scored = planner.evaluate(obs)
        straight = np.flatnonzero((scored["w"] == 0.0) & (scored["v"] > 0.8))
        assert len(straight) > 0 and bool(np.all(scored["admissible"][straight])) is expected


def test_a_wall_ahead_makes_the_robot_turn_and_never_touch_it():
    # The goal lies behind a 3 m wall; driving straight at it is the shortest way, but the planner turns off.
    planner = _planner(goal=(5.0, 0.0))
    wall = _line((2.0, -1.5), (2.0, 1.5))
    poses, commands = _drive(planner, (0.0, 0.0, 0.0), wall, 160)
    clearance = footprint_clearance(poses, wall, COMPACT)
    assert clearance.min() > 0.0
    assert np.max(np.abs(poses[:, 2])) > 0.6  # it turned to pass an end of the wall
    assert any(abs(c.angular_rad_s) > 0.3 for c in commands if c.info["mode"] == "arc")
    assert np.max(poses[:, 0]) > 2.3  # and got past it


def test_in_open_space_it_accelerates_to_top_speed_toward_the_goal():
    # From rest at 3 m/s^2, top speed (1.0 m/s by default) is 1.0 / 0.15 = 6.7, so 7 periods away.
    planner = _planner(goal=(20.0, 0.0))
    poses, commands = _drive(planner, (0.0, 0.0, 0.0), np.zeros((0, 2)), 12)
    speeds = [c.linear_m_s for c in commands]
    assert speeds[:6] == pytest.approx([0.15 * (k + 1) for k in range(6)])
    assert speeds[7:] == pytest.approx([1.0] * 5)
    # Straight on: the navigation function's grid may tip the first, slowest step by a few hundredths of a rad/s.
    assert all(abs(c.angular_rad_s) < 0.1 for c in commands) and all(c.angular_rad_s == 0.0 for c in commands[2:])
    # Distance: 0.05 s x (0.15 + 0.30 + ... + 0.90 + 6 x 1.0) = 0.4575 m, along the x axis.
    assert abs(poses[-1][1]) < 0.01 and abs(poses[-1][2]) < 0.01 and poses[-1][0] == pytest.approx(0.4575, abs=1e-3)


def test_it_does_not_drive_into_a_dead_end():
    # A U open toward the robot, closed toward the goal: the navigation function leads round it.
    u = np.vstack([_line((1.0, -0.8), (2.5, -0.8)), _line((2.5, -0.8), (2.5, 0.8)), _line((2.5, 0.8), (1.0, 0.8))])
    planner = _planner(goal=(5.0, 0.0))
    poses, _ = _drive(planner, (0.0, 0.0, 0.0), u, 160)
    inside = (poses[:, 0] > 1.0) & (poses[:, 0] < 2.5) & (np.abs(poses[:, 1]) < 0.8)
    assert not inside.any()
    assert footprint_clearance(poses, u, COMPACT).min() > 0.0
    assert np.linalg.norm(poses[-1, :2] - [5.0, 0.0]) < 1.5  # and it made its way round to the goal


def test_inside_the_margin_an_arc_may_lose_a_little_clearance_but_never_below_the_floor():
    """An allowance taken afresh at every step let the base creep into a contact at walking pace (BARN world
    248, t = 10.7 s); the floor holds it."""
    p = DwaParams()
    assert standing_floor(0.04, p) == pytest.approx(0.035)  # here - the noise allowance (0.005)
    assert standing_floor(0.022, p) == pytest.approx(0.02)  # not below inside_floor_m (0.02)
    assert standing_floor(0.015, p) == pytest.approx(0.015)  # inside it: no closer at all


def test_the_fast_clearance_is_exact_beside_a_wall():
    """The k-d tree's k nearest points miss the nearest to a long side: the exact formula must still hold."""
    rng = np.random.default_rng(3)
    wall = _line((-3.0, 0.3), (3.0, 0.3))
    poses = np.column_stack([rng.uniform(-1, 1, 200), rng.uniform(-0.2, 0.05, 200), rng.uniform(-0.3, 0.3, 200)])
    fast = PointIndex(wall, COMPACT, cap_m=0.5).clearance(poses)
    exact = np.minimum(footprint_clearance(poses, wall, COMPACT), 0.5)
    assert fast == pytest.approx(exact, abs=1e-9)


def test_the_rim_speed_limit_is_one_function_for_one_command_and_for_many():
    """|v| + |w| track/2 <= top speed, by hand: at w = 3 rad/s the compact base has 2 - 3 x 0.195 = 1.415 m/s."""
    assert arcs.rim_limited(2.0, 3.0, COMPACT) == pytest.approx(1.415)
    assert arcs.rim_limited(-2.0, -3.0, COMPACT) == pytest.approx(-1.415)
    assert arcs.rim_limited(1.0, 3.0, COMPACT) == 1.0
    rng = np.random.default_rng(20)
    v, w = rng.uniform(-2.5, 2.5, 500), rng.uniform(-12, 12, 500)
    many = arcs.rim_limited(v, w, COMPACT)
    assert isinstance(many, np.ndarray)
    assert [float(x) for x in many] == [arcs.rim_limited(float(a), float(b), COMPACT) for a, b in zip(v, w)]


def test_turn_in_place_poses_by_hand():
    poses = arcs.turn_in_place_poses((1.0, 2.0, 0.5), -1.0, 0.6, 4)
    assert np.allclose(poses, [[1.0, 2.0, 0.3], [1.0, 2.0, 0.1], [1.0, 2.0, -0.1]], atol=1e-12)
