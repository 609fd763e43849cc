"""Moving obstacles in the physics: kinematic bodies where their motion says, the lidar seeing them at the
scan's instant (closed form against Bullet's rays), contacts found whatever the contact-check skipping, and
who moved into whom."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from planners.base import Command
from testbed.episode.envs import PhysicsEnv, PointMassEnv
from testbed.scenario.robots import get_robot
from testbed.scenario.shapes import shapes_at, world_shapes
from testbed.scenario.world import load_world
from testbed.sim.simulation import Contact, ContactWatch, Simulation

STAND = Command(np.zeros(2), 0.0, 0.0)

CROSSING = (Path(__file__).parent / "data" / "crossing_movers.yaml").read_text()


def _world(tmp_path, text):
    path = tmp_path / "w.yaml"
    path.write_text(text)
    return load_world(path)


def test_movers_are_where_their_motion_says_at_every_step(tmp_path):
    world = _world(tmp_path, CROSSING)
    with Simulation(world, get_robot("compact")) as sim:
        for _ in range(5):
            sim.step(37, check_contacts=False)
            for i in world.movers:
                body = sim._obstacle_ids[i]
                position, _ = sim._client.getBasePositionAndOrientation(body)
                assert position[:2] == pytest.approx(world.obstacle_xy(i, sim.time_s), abs=1e-9)
        assert sim.time_s == pytest.approx(5 * 37 / 240)


@pytest.mark.parametrize("steps", [0, 50, 217, 480, 901])
def test_closed_form_rays_see_movers_where_bullets_rays_do(tmp_path, steps):
    world = _world(tmp_path, CROSSING)
    spec = get_robot("compact")
    spec = replace(spec, lidar=replace(spec.lidar, noise_std_m=0.0, ray_count=720))
    with Simulation(world, spec) as ours, Simulation(world, spec, engine_rays_only=True) as bullet:
        for sim in (ours, bullet):
            sim.step(steps, check_contacts=False)
        a, b = ours.scan(np.random.default_rng(0)), bullet.scan(np.random.default_rng(0))
        shapes = shapes_at(world, ours.time_s)
        hits = np.isfinite(a.ranges_m) | np.isfinite(b.ranges_m)
        assert hits.sum() > 20  # the movers and the box are in sight
        close = np.isclose(a.ranges_m, b.ranges_m, atol=0.01) | (np.isinf(a.ranges_m) & np.isinf(b.ranges_m))
        # Bullet's convex cast misses grazing rays now and then; never more than a few.
        assert (~close).sum() <= 3, np.flatnonzero(~close)
        # The closed-form hits lie on the shapes at this instant, not at t = 0.
        from planners.geometry import signed_distance

        points = a.hit_points()
        gaps = np.min([np.abs(signed_distance(s, points)) for s in shapes], axis=0)
        assert np.max(gaps) < 1e-6
        if steps:
            stale = np.min([np.abs(signed_distance(s, points)) for s in world_shapes(world)], axis=0)
            assert np.max(stale) > 0.05


FAST = """\
name: fast
bounds: [-4, -4, 12, 4]
start: [0, 0]
goal: [-3, 0]
start_yaw: 0
obstacles:
  - {type: cylinder, radius: 0.3, motion: {waypoints: [[11, 0], [-3.5, 0]], speed_m_s: 3}}
"""


def test_a_fast_mover_hits_a_robot_that_stands_still_and_is_at_fault(tmp_path):
    world = _world(tmp_path, FAST)
    env = PhysicsEnv(world, get_robot("compact"))
    env.reset(0)
    first_overlap = None
    while True:
        obs, terminated, truncated, info = env.step(STAND)
        clearance = env.sim.clearance_m()
        if first_overlap is None and clearance <= 0:
            first_overlap = env.time_s
        if terminated or truncated:
            break
    assert info["outcome"] == "collision"
    assert env.collision_by == "obstacle" and env.collision_robot_motion == "still"
    # Found at the first control step at which robot and mover touch: the skipped checks counted the mover's speed.
    assert first_overlap is not None and env.time_s <= first_overlap + 1e-9
    # By hand: the mover's front reaches the robot's front (x = half length) at (11 - 0.3 - x) / 3 s.
    half_length = get_robot("compact").half_extents_m[0]
    assert env.time_s == pytest.approx((11 - 0.3 - half_length) / 3, abs=0.1)
    env.close()


# One cylinder crossing slowly, then for 0.2 s at 40 m/s (8 m), then slowly again, in a loop.
BURST = """\
name: burst
bounds: [-10, -10, 10, 10]
start: [-4.5, 1]
goal: [-4.5, -3]
start_yaw: 0
obstacles:
  - {type: cylinder, radius: 0.3, motion: {keyframes: [[0, -6, 4], [4, -2, 4], [4.2, 6, 4], [8.2, 6, -6], [12, -6, 4]]}}
"""


def test_the_contact_checks_count_each_movers_own_speed_over_the_period(tmp_path):
    """A mover 4 m off in its slow stretch cannot touch the robot this control period (a global bound over its
    40 m/s stretch would have checked); at its fast stretch, or 0.2 m off, it could; a wall 0.2 m off always could;
    before anything is measured, the checks run. Each is what the bounds give by hand."""
    world = _world(tmp_path, BURST)
    period_s = 0.05
    with Simulation(world, get_robot("compact")) as sim:
        assert sim.contacts_possible(period_s)  # nothing measured yet
        sim.step(12, check_contacts=False)
        sim.clearances_m()
        motion = world.motions[0]
        assert motion.max_speed_between(sim.time_s, sim.time_s + period_s) == pytest.approx(1.0)
        assert motion.max_speed_between(0.0, 100.0) == pytest.approx(40.0)
        gap = sim._measured[3][world.movers[0]]
        robot_reach = sim.contact_free_m(period_s) - 2.0 * 40.0 * period_s
        assert robot_reach < gap < sim.contact_free_m(period_s)  # the one bound for all would check
        assert not sim.contacts_possible(period_s)
        sim.step(int(3.975 * 240) - 12, check_contacts=False)  # 3.975 s: the burst begins 0.025 s ahead
        sim.clearances_m()
        assert sim.contacts_possible(period_s)
    near = BURST.replace("start: [-4.5, 1]", "start: [-5.5, 3.3]")
    with Simulation(_world(tmp_path, near), get_robot("compact")) as sim:
        sim.clearances_m()
        assert sim.contacts_possible(period_s)
    walled = BURST + "  - {type: box, xy: [-4.5, 1.6], size: [2, 0.2]}\n"
    with Simulation(_world(tmp_path, walled), get_robot("compact")) as sim:
        sim.clearances_m()
        assert sim.contacts_possible(period_s)


@pytest.mark.parametrize("seed", range(6))
def test_watched_contact_checks_find_the_contact_every_check_finds(tmp_path, seed):
    """Twin simulations driven alike (queries do not change the physics): one checks every physics step against
    every obstacle, the other only where `contact_watch` says a contact could be. The first contact is the same
    to the bit, and the watch did narrow the checks (a later first step, one obstacle) on the way."""
    world = _world(tmp_path, CROSSING)
    rng = np.random.default_rng(seed)
    substeps = 12
    narrowed = later = 0
    with Simulation(world, get_robot("compact")) as every, Simulation(world, get_robot("compact")) as watched:
        for _ in range(400):
            command = (float(rng.uniform(-1.0, 2.0)), float(rng.uniform(-2.0, 2.0)))
            for sim in (every, watched):
                sim.drive(*command)
                sim.clearances_m()
            watch = watched.contact_watch(substeps)
            narrowed += watch is not None and watch.body is not None
            later += watch is not None and watch.first_step > 0
            expected = every.step(substeps, check_contacts=True)
            found = watched.step(substeps, check_contacts=False if watch is None else watch)
            assert found == expected
            if expected is not None:
                break
    assert expected is not None, "the drill should end in a contact"
    assert narrowed and later
    with pytest.raises(ValueError, match="a contact watch for 12 physics steps used for 6"):
        watched.step(6, check_contacts=ContactWatch(12))


def test_a_keyframe_motions_top_speed_over_a_window_is_its_segments(tmp_path):
    from testbed.scenario.motion import Keyframes

    points = ((0.0, 0.0), (1.0, 0.0), (1.0, 5.0), (0.0, 0.0))  # 1 m in 1 s, 5 m in 2 s, |(-1, -5)| in 1 s
    speeds = (1.0, 2.5, math.hypot(1.0, 5.0))
    loop = Keyframes((0.0, 1.0, 3.0, 4.0), points, "linear", "loop")
    assert loop.max_speed_between(0.1, 0.2) == speeds[0] and loop.max_speed_between(0.9, 1.1) == speeds[1]
    assert loop.max_speed_between(1.5, 3.5) == speeds[2] and loop.max_speed_between(4.1, 4.2) == speeds[0]
    assert loop.max_speed_between(3.9, 4.1) == max(speeds)  # round the loop's end: any segment
    reverse = Keyframes((0.0, 1.0, 3.0, 4.0), points, "linear", "reverse")
    assert reverse.max_speed_between(4.5, 4.6) == speeds[2]  # played backwards through the last segment
    assert reverse.max_speed_between(6.0, 6.5) == speeds[1]
    assert reverse.max_speed_between(3.9, 4.1) == max(speeds)  # turning back
    # A window of a period or more holds every segment, wherever its ends fall (found in review: a 0.05 s loop).
    short = Keyframes((0.0, 0.015, 0.02, 0.025), ((0.0, 0.0), (0.0, 0.0), (0.4, 0.0), (0.0, 0.0)), "linear", "loop")
    assert short.max_speed_between(0.0, 0.05 + 1e-9) == pytest.approx(80.0)
    assert Keyframes(short.times_s, short.points, "linear", "reverse").max_speed_between(0.0, 0.05 + 1e-9) == \
        pytest.approx(80.0)
    assert loop.max_speed_between(0.1, 4.2) == max(speeds)
    still = Keyframes((0.0, 1.0, 3.0, 4.0), points, "linear", "none")
    assert still.max_speed_between(0.2, 0.3) == speeds[0] and still.max_speed_between(3.9, 4.1) == max(speeds)


def test_both_clearances_at_once_are_each_querys_own(tmp_path):
    """The static part and the movers queried once each give clearance_m() and mover_clearance_m() to the bit,
    near (exact queries) and far (bounding circles) alike."""
    world = _world(tmp_path, CROSSING)
    seen = set()
    with Simulation(world, get_robot("compact")) as sim:
        sim.drive(0.6, 0.3)
        for _ in range(120):
            sim.step(6, check_contacts=False)
            both, movers = sim.clearances_m()
            assert (both, movers) == (sim.clearance_m(), sim.mover_clearance_m())
            seen.add((movers < 2.0, both < movers))
    assert seen >= {(True, False), (False, True)}  # a mover near; the static box the nearer


def test_who_moved_into_whom():
    def contact(robot, obstacle, moving=True):
        return Contact(obstacle=0, time_s=1.0, robot_velocity_m_s=robot, obstacle_velocity_m_s=obstacle,
                       normal=(1.0, 0.0), moving_obstacle=moving)

    assert contact((0.0, 0.0), (0.0, 0.0), moving=False).by == "robot"  # a static obstacle never moves into anyone
    assert contact((0.8, 0.0), (0.0, 0.0), moving=False).by == "robot"
    assert contact((0.01, 0.0), (-1.0, 0.0)).by == "obstacle"  # standing still: never at fault
    assert contact((-0.5, 0.0), (-1.0, 0.0)).by == "obstacle"  # backing away, caught up
    assert contact((0.8, 0.0), (-0.2, 0.0)).by == "robot"  # drove into a slow mover
    assert contact((0.5, 0.0), (-0.9, 0.3)).by == "obstacle"  # closing faster than the robot
    assert contact((0.8, 0.0), (0.5, 0.0)).by == "robot"  # ran into the back of a mover going its way
    assert contact((0.5, 0.0), (-0.5, 0.0)).by == "robot"  # a tie is the robot's


def test_what_the_robot_was_doing_at_a_contact():
    def motion(robot):  # the normal points from the robot at the obstacle, along +x
        return Contact(obstacle=0, time_s=1.0, robot_velocity_m_s=robot, obstacle_velocity_m_s=(-1.0, 0.0),
                       normal=(1.0, 0.0), moving_obstacle=True).robot_motion

    assert motion((0.0, 0.0)) == "still"
    assert motion((0.03, 0.03)) == "still"  # 0.042 m/s: under the 0.05 m/s of standing still
    assert motion((-0.5, 0.0)) == "away"  # backing away
    assert motion((-0.1, 0.9)) == "away"  # turning away: the gap opens, however slowly
    assert motion((0.0, 0.9)) == "towards"  # across the normal: the gap does not open
    assert motion((0.5, 0.0)) == "towards"


def test_a_static_world_simulates_as_before(tmp_path):
    """No mover: no body is moved and the contact bound is the robot's alone (rows stay those of before)."""
    world = _world(tmp_path, CROSSING.split("  - {type: cylinder, radius: 0.4")[0])
    assert world.movers == ()
    with Simulation(world, get_robot("compact")) as sim:
        r = sim.robot
        assert sim.contact_free_m(0.05) == 2.0 * (r.max_speed_m_s + r.max_yaw_rate_rad_s * r.footprint_radius_m) \
            * 0.05 + 0.05
        assert not sim.mover_jumps(100.0)


def test_a_looping_path_restarting_forces_the_contact_checks(tmp_path):
    text = FAST.replace("{waypoints: [[11, 0], [-3.5, 0]], speed_m_s: 3}",
                        "{keyframes: [[0, 11, 3], [4, 11, -3]]}")
    world = _world(tmp_path, text)
    with Simulation(world, get_robot("compact")) as sim:
        sim.step(int(3.9 * 240), check_contacts=False)
        assert sim.mover_jumps(0.2) and not sim.mover_jumps(0.05)


def test_the_particle_model_moves_the_obstacles_too(tmp_path):
    world = _world(tmp_path, FAST)
    env = PointMassEnv(world, get_robot("compact"))
    env.reset()
    while True:
        obs, terminated, truncated, info = env.step(Command(np.zeros(2), 0.0, 0.0))
        if terminated or truncated:
            break
    assert info["outcome"] == "collision" and env.collision_by == "obstacle"
    assert env.collision_robot_motion == "still"
    assert env.time_s == pytest.approx((11 - 0.3 - get_robot("compact").footprint_radius_m) / 3, abs=env.dt_s + 1e-9)
    assert math.isfinite(env.min_clearance_m())


def test_the_top_down_frame_draws_a_mover_where_it_is_and_the_map_without_it(tmp_path):
    from testbed.reporting.topdown import MOVER, OBSTACLE, TopDownRenderer

    world = _world(tmp_path, FAST)
    renderer = TopDownRenderer(world)

    def colour_at(frame, xy):
        column, row = renderer.pixels(np.array(xy))[0]
        return tuple(int(v) for v in frame[row, column])

    early, later = renderer.frame((0.0, 0.0, 0.0), 0.34, time_s=0.0), renderer.frame((0.0, 0.0, 0.0), 0.34, time_s=2.0)
    assert colour_at(early, (11.0, 0.0)) == MOVER and colour_at(later, (11.0, 0.0)) != MOVER
    assert colour_at(later, (5.0, 0.0)) == MOVER  # 3 m/s for 2 s from x = 11
    assert OBSTACLE not in {colour_at(renderer._static, (x, 0.0)) for x in (5.0, 11.0)}  # not baked into the map


def test_the_compiled_clearance_plan_is_the_python_it_replaced():
    """`_clearance_plan` (the bounding gaps, and per part the obstacles to query, least gap first) against
    `_bounding_gaps`' numpy and `_clearance_to`'s selection and stable sort, to the bit: random scenes, ties
    and gaps beyond the query distance included."""
    from testbed.sim.simulation import CLEARANCE_QUERY_M, _kernels

    rng = np.random.default_rng(4)
    for _ in range(300):
        n = int(rng.integers(0, 30))
        centres = np.round(rng.uniform(-4, 4, (n, 2)), int(rng.choice([1, 6])))  # rounded: equal gaps happen
        radii = rng.choice([0.3, 0.5], n)
        moving = rng.random(n) < 0.5
        x, y = (float(v) for v in np.round(rng.uniform(-1, 1, 2), 1))
        offsets = centres - (x, y)
        gaps = (np.sqrt(np.add.reduce(offsets * offsets, axis=1)) - radii - 0.34).tolist()
        got_gaps, *parts = _kernels().clearance(centres.reshape(-1, 2), radii, x, y, 0.34, moving, CLEARANCE_QUERY_M)
        assert got_gaps.tolist() == gaps
        for (near, bound), part in zip((parts[:2], parts[2:]), (True, False)):
            among = [k for k in range(n) if moving[k] == part]
            want = sorted((k for k in among if gaps[k] < CLEARANCE_QUERY_M), key=gaps.__getitem__)
            assert near.tolist() == want
            assert bound == min((gaps[k] for k in among if gaps[k] >= CLEARANCE_QUERY_M), default=math.inf)
