"""Moving obstacles in the world file: positions against values computed by hand, velocities against the
positions' finite differences, and one-line errors for every bad motion."""

from __future__ import annotations

import math

import numpy as np
import pytest

from testbed.cli import main
from testbed.scenario.motion import ConstantVelocity, Keyframes, Waypoints
from testbed.scenario.shapes import check_placement, grown_shapes, mapped_shapes, shapes_at, world_shapes
from testbed.scenario.world import load_world

HEAD = """\
name: m
bounds: [-5, -5, 5, 5]
start: [-4, 0]
goal: [4, 0]
obstacles:
  - {type: cylinder, xy: [0, 0], radius: 0.5}
"""


def mover(text: str) -> str:
    return HEAD + f"  - {text}\n"


def test_an_open_spline_is_gazebos_catmull_rom_hermite_at_the_segments_fraction():
    # P = (0,0), (1,0), (1,1) at 0, 1, 3 s. Open ends: T0 = (P1 - P0)/2 = (.5, 0), T1 = (P2 - P0)/2 = (.5, .5),
    # T2 = (P2 - P1)/2 = (0, .5). At f = 1/2: h00 = h01 = 1/2, h10 = 1/8, h11 = -1/8.
    k = Keyframes(times_s=(0.0, 1.0, 3.0), points=((0.0, 0.0), (1.0, 0.0), (1.0, 1.0)), interpolation="spline")
    assert k.position(2.0) == pytest.approx((0.5 + 0.0625 + 0.5, 0.0625 + 0.5 - 0.0625))
    assert k.position(0.5) == pytest.approx((0.0625 + 0.5 - 0.0625, -0.0625))
    assert k.position(1.0) == (1.0, 0.0)  # through every keyframe
    # Loop: after the last keyframe's time, from the first again (Gazebo: fmod of the animation's length).
    assert k.position(3.5) == pytest.approx(k.position(0.5))
    assert k.position(3.0) == (0.0, 0.0)
    # d/dt at f = 1/2 of segment 0 (1 s long): h00' = -3/2, h10' = -1/4, h01' = 3/2, h11' = -1/4.
    assert k.velocity(0.5) == pytest.approx((-0.25 * 0.5 + 1.5 - 0.25 * 0.5, -0.25 * 0.5))


def test_a_closed_spline_wraps_its_tangents():
    # First and last points equal: T0 = T3 = (P1 - P2)/2 = ((2,0) - (2,2))/2 = (0, -1), T1 = (P2 - P0)/2 = (1, 1).
    k = Keyframes(times_s=(0.0, 1.0, 2.0, 3.0), points=((0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (0.0, 0.0)),
                  interpolation="spline")
    assert k.tangents[0] == (0.0, -1.0) and k.tangents[3] == (0.0, -1.0) and k.tangents[1] == (1.0, 1.0)
    # f = 1/2 of segment 0: 0.5 P0 + 0.125 T0 + 0.5 P1 - 0.125 T1
    assert k.position(0.5) == pytest.approx((1.0 - 0.125, -0.125 - 0.125))


def test_linear_keyframes_and_the_three_repeats():
    points = ((0.0, 0.0), (2.0, 0.0), (2.0, 4.0))
    times = (0.0, 1.0, 3.0)
    loop = Keyframes(times, points, "linear", "loop")
    back = Keyframes(times, points, "linear", "reverse")
    stay = Keyframes(times, points, "linear", "none")
    assert loop.position(2.0) == (2.0, 2.0) and loop.velocity(2.0) == (0.0, 2.0)
    assert loop.position(3.5) == (1.0, 0.0) and loop.velocity(3.5) == (2.0, 0.0)
    assert back.position(3.5) == (2.0, 3.0) and back.velocity(3.5) == (-0.0, -2.0)  # played backwards
    assert back.position(5.5) == (1.0, 0.0) and back.velocity(5.5) == (-2.0, -0.0)
    assert back.position(6.5) == (1.0, 0.0) and back.velocity(6.5) == (2.0, 0.0)  # forwards again
    assert stay.position(10.0) == (2.0, 4.0) and stay.velocity(10.0) == (0.0, 0.0)


def test_a_velocity_bounces_its_footprint_off_the_bounds():
    world = load_world_text(mover("{type: box, xy: [2, 2], size: [0.5, 1], motion: {velocity: [1, 0.5]}}"))
    m = world.motions[1]
    assert isinstance(m, ConstantVelocity)
    # The box's half extents (0.25, 0.5): its xy stays in [-4.75, 4.75] x [-4.5, 4.5].
    assert m.box == (-4.75, -4.5, 4.75, 4.5)
    assert world.obstacle_xy(1, 2.0) == (4.0, 3.0)
    assert world.obstacle_xy(1, 3.0) == (4.5, 3.5) and m.velocity(3.0) == (-1.0, 0.5)  # off x = 4.75 at 2.75 s
    assert world.obstacle_xy(1, 5.0) == (2.5, 4.5 - 0.0) or world.obstacle_xy(1, 5.0) == pytest.approx((2.5, 4.5))
    assert m.velocity(5.5) == (-1.0, -0.5)  # off y = 4.5 at 5 s


def test_waypoints_go_back_and_forth_at_constant_speed():
    w = Waypoints(points=((2.0, -3.0), (2.0, 3.0), (3.0, 3.0)), speed_m_s=1.2)
    assert w.position(5.0) == pytest.approx((2.0, 3.0))
    assert w.position(5.5) == pytest.approx((2.6, 3.0)) and w.velocity(5.5) == pytest.approx((1.2, 0.0))
    assert w.position(9.7) == pytest.approx((2.0, -0.64)) and w.velocity(9.7) == pytest.approx((0.0, -1.2))
    assert w.position(14.0 / 1.2) == pytest.approx((2.0, -3.0))


@pytest.mark.parametrize("motion", [
    Keyframes((0.0, 1.3, 2.0, 4.1), ((0.0, 0.0), (1.0, 2.0), (3.0, 1.0), (-1.0, 0.5)), "spline", "reverse"),
    Keyframes((0.0, 1.3, 2.0, 4.1), ((0.0, 0.0), (1.0, 2.0), (3.0, 1.0), (-1.0, 0.5)), "linear", "loop"),
    ConstantVelocity((0.1, 0.2), (1.3, -0.7), True, (-2.0, -1.0, 2.5, 1.5)),
    Waypoints(((0.0, 0.0), (1.0, 2.0), (3.0, 1.0)), 1.1),
], ids=["spline-reverse", "linear-loop", "bounce", "waypoints"])
def test_velocity_is_the_derivative_of_position(motion):
    rng = np.random.default_rng(3)
    h = 1e-6
    for t in rng.uniform(0.0, 30.0, 200):
        a, b = np.array(motion.position(t - h)), np.array(motion.position(t + h))
        if np.linalg.norm(b - a) > 0.1:
            continue  # a loop's restart or a bounce within the step
        assert np.allclose((b - a) / (2 * h), motion.velocity(t), atol=1e-4), t


SCHEDULED = [
    Keyframes((0.0, 1.3, 2.0, 4.1), ((0.0, 0.0), (1.0, 2.0), (3.0, 1.0), (-1.0, 0.5)), "spline", "reverse"),
    Keyframes((0.0, 1.3, 2.0, 4.1), ((0.0, 0.0), (1.0, 2.0), (3.0, 1.0), (0.0, 0.0)), "spline", "loop"),
    Keyframes((0.0, 1.3, 2.0, 4.1), ((0.0, 0.0), (1.0, 2.0), (3.0, 1.0), (-1.0, 0.5)), "linear", "loop"),
    Keyframes((0.0, 1.3, 2.0, 4.1), ((0.0, 0.0), (1.0, 2.0), (3.0, 1.0), (-1.0, 0.5)), "spline", "none"),
    ConstantVelocity((0.1, 0.2), (1.3, -0.7), True, (-2.0, -1.0, 2.5, 1.5)),
    ConstantVelocity((0.1, 0.2), (1.3, 0.0), True, (-2.0, -1.0, 2.5, 1.5)),
    ConstantVelocity((0.1, 0.2), (1.3, -0.7), False),
    Waypoints(((0.0, 0.0), (1.0, 2.0), (3.0, 1.0)), 1.1),
]


@pytest.mark.parametrize("motion", SCHEDULED, ids=["spline-reverse", "spline-closed-loop", "linear-loop",
                                                   "spline-none", "bounce", "bounce-one-axis", "straight",
                                                   "waypoints"])
def test_positions_over_an_array_are_position_at_each_time_to_the_bit(motion):
    # The physics places movers from these (a second of steps at a time): they must be position()'s own floats.
    times = np.concatenate([np.arange(0, 7200) / 240, [-1.0, -0.0, 1e-12, 4.1, 8.2, 1e6]])
    expected = np.array([motion.position(float(t)) for t in times])
    assert np.array_equal(motion.positions(times), expected)


def test_the_physics_places_movers_where_their_motions_say_at_every_step():
    from testbed.scenario.robots import get_robot
    from testbed.sim.simulation import MOVER_CHUNK_STEPS, Simulation

    world = load_world_text(mover("{type: cylinder, xy: [0, 3], radius: 0.3, motion: {velocity: [1.3, -0.4]}}")
                            + "  - {type: box, xy: [2, -3], size: [0.4, 0.4], motion: {waypoints: [[2, -3], "
                            "[-3, -3]], speed_m_s: 0.9}}\n")
    with Simulation(world, get_robot("husky")) as sim:
        for step in range(1, 2 * MOVER_CHUNK_STEPS + 30):  # across two chunks' ends
            sim.step(1, check_contacts=False)
            placed = [sim._client.getBasePositionAndOrientation(sim._obstacle_ids[i])[0][:2] for i in (1, 2)]
            for (x, y), i in zip(placed, (1, 2)):
                assert (x, y) == pytest.approx(world.motions[i].position(step * sim.physics_dt_s), abs=1e-12)
            assert np.array_equal(sim.movers_xy(sim.time_s), [world.motions[i].position(sim.time_s) for i in (1, 2)])


def load_world_text(text: str, tmp_path_factory=None):
    import tempfile
    from pathlib import Path

    folder = Path(tempfile.mkdtemp())
    path = folder / "w.yaml"
    path.write_text(text)
    return load_world(path)


def test_xy_may_be_left_out_of_a_path_and_movers_are_in_no_map():
    world = load_world_text(mover(
        "{type: cylinder, radius: 0.3, in_map: true, motion: {waypoints: [[2, -3], [2, 3]], speed_m_s: 1}}"))
    assert world.obstacles[1].xy == (2.0, -3.0)
    assert world.movers == (1,)
    assert len(world_shapes(world)) == 2
    assert len(mapped_shapes(world)) == 1 and len(grown_shapes(world, 0.3)) == 1  # the static part only
    assert shapes_at(world, 1.5)[1].centre == (2.0, -1.5)
    assert shapes_at(world, 1.5)[0] == world_shapes(world)[0]


def test_a_static_world_has_no_motions():
    world = load_world_text(HEAD)
    assert world.motions == () and world.movers == ()


BAD = [
    ("times-not-rising", "{type: cylinder, radius: 0.3, motion: {keyframes: [[0, 1, 1], [2, 1, 2], [2, 2, 2]]}}",
     "obstacles[1].motion.keyframes[2]", "is not after the one before"),
    ("first-time", "{type: cylinder, radius: 0.3, motion: {keyframes: [[1, 1, 1], [2, 1, 2]]}}",
     "obstacles[1].motion.keyframes[0]", "must start at t = 0 s"),
    ("one-keyframe", "{type: cylinder, radius: 0.3, motion: {keyframes: [[0, 1, 1]]}}",
     "obstacles[1].motion.keyframes", "at least 2"),
    ("nan", "{type: cylinder, radius: 0.3, motion: {keyframes: [[0, 1, 1], [2, .nan, 2]]}}",
     "obstacles[1].motion.keyframes[1][1]", "finite"),
    ("too-fast", "{type: cylinder, radius: 0.3, motion: {keyframes: [[0, 1, 1], [0.02, 1, 4]]}}",
     "obstacles[1].motion.keyframes[1]", "moves at 150.00 m/s, over the 100 m/s a mover may"),
    ("too-fast-velocity", "{type: cylinder, xy: [1, 1], radius: 0.3, motion: {velocity: [120, 0]}}",
     "obstacles[1].motion.velocity", "over the 100 m/s"),
    ("leaves-bounds", "{type: cylinder, radius: 0.3, motion: {keyframes: [[0, 1, 1], [2, 1, 4.9]]}}",
     "obstacles[1].motion", "outside the bounds"),
    ("spline-overshoots-bounds", "{type: cylinder, radius: 0.3, motion: {interpolation: spline, "
     "keyframes: [[0, 0, 2], [3, 4.69, 2], [6, 4.69, -2]]}}", "obstacles[1].motion", "outside the bounds"),
    ("velocity-leaves", "{type: cylinder, xy: [1, 1], radius: 0.3, motion: {velocity: [0.1, 0], bounce: false}}",
     "obstacles[1].motion", "before the time limit"),
    ("velocity-needs-xy", "{type: cylinder, radius: 0.3, motion: {velocity: [0.1, 0]}}",
     "obstacles[1].xy", "required key is missing"),
    ("xy-disagrees", "{type: cylinder, xy: [1, 1], radius: 0.3, motion: {waypoints: [[2, 1], [2, 3]], speed_m_s: 1}}",
     "obstacles[1].xy", "not where its motion starts"),
    ("on-start", "{type: cylinder, radius: 0.3, motion: {waypoints: [[-4, 0.1], [-4, 3]], speed_m_s: 1}}",
     "obstacles[1].motion", "on the start"),
    ("onto-start", "{type: cylinder, radius: 0.3, motion: {waypoints: [[-4, 3], [-4, -3]], speed_m_s: 1}}",
     "obstacles[1].motion", "comes onto the start"),
    ("two-forms", "{type: cylinder, xy: [1, 1], radius: 0.3, motion: {velocity: [0.1, 0], "
     "waypoints: [[1, 1], [2, 2]]}}", "obstacles[1].motion", "exactly one of"),
    ("no-form", "{type: cylinder, xy: [1, 1], radius: 0.3, motion: {speed: 1}}", "obstacles[1].motion",
     "exactly one of: keyframes, velocity, waypoints"),
    ("unknown-key", "{type: cylinder, radius: 0.3, motion: {keyframes: [[0, 1, 1], [2, 1, 2]], repaet: loop}}",
     "obstacles[1].motion.repaet", "did you mean 'repeat'"),
    ("bad-interpolation", "{type: cylinder, radius: 0.3, motion: {keyframes: [[0, 1, 1], [2, 1, 2]], "
     "interpolation: cubic}}", "obstacles[1].motion.interpolation", "linear, spline"),
    ("bounce-not-bool", "{type: cylinder, xy: [1, 1], radius: 0.3, motion: {velocity: [0.1, 0], bounce: 1}}",
     "obstacles[1].motion.bounce", "true or false"),
    ("repeated-waypoint", "{type: cylinder, radius: 0.3, motion: {waypoints: [[1, 1], [1, 1]], speed_m_s: 1}}",
     "obstacles[1].motion.waypoints[1]", "same point"),
    ("waypoint-too-near", "{type: cylinder, radius: 0.3, motion: {waypoints: [[0, 0], [1, 0], [1, 1.0e-17]], "
     "speed_m_s: 1}}", "obstacles[1].motion.waypoints[2]", "too near the one before"),
    ("motion-not-mapping", "{type: cylinder, xy: [1, 1], radius: 0.3, motion: [1, 2]}", "obstacles[1].motion",
     "must be a mapping"),
    ("too-large-to-bounce", "{type: box, xy: [0, 2], size: [11, 1], motion: {velocity: [0.1, 0]}}",
     "obstacles[1].motion", "too large to move inside"),
]


@pytest.mark.parametrize("case, obstacle, field, message", BAD, ids=[b[0] for b in BAD])
def test_bad_motion_exits_2_with_file_field_and_problem(case, obstacle, field, message, write_world, capsys):
    path = write_world(mover(obstacle))
    status = main(["run", str(path), "--planner", "apf", "--model", "pointmass"])
    err = capsys.readouterr().err
    assert status == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert f"{path}: {field}: " in lines[0], lines[0]
    assert message in lines[0], lines[0]


def test_placement_covers_the_first_seconds_for_the_robots_footprint():
    # Crosses the start line 1.2 m above it: clear of the point at t = 0, not of a 0.5 m robot at t = 1.2 s..
    world = load_world_text(mover("{type: cylinder, radius: 0.3, motion: {waypoints: [[-1, 1.2], [-4, 1.2]], "
                                  "speed_m_s: 1}}"))
    check_placement(world, 0.5, "small")  # 0.3 + 0.5 < 1.2
    with pytest.raises(Exception, match=r"obstacles\[1\].motion: comes onto the start .* at t = "):
        check_placement(world, 1.0, "large")
    # Grown by 1.05: the centre (-1 - t, 1.2) is within 1.35 m of the start (-4, 0) once |3 - t| < 0.6185, from
    # t = 2.3815 s; the first instant checked after it is 2.40 s, by 1.35 - sqrt(0.6^2 + 1.2^2) = 0.0084 m.
    with pytest.raises(Exception, match=r"at t = 2\.40 s \(within larger's footprint radius 1\.05 m, by 0\.008 m\)"):
        check_placement(world, 1.05, "larger")


def test_motion_writes_back_as_the_same_data():
    from testbed.scenario.writer import dump_world

    text = mover("{type: cylinder, radius: 0.3, motion: {keyframes: [[0, 1, 1], [2, 1, 2.5]], "
                 "interpolation: spline, repeat: reverse}}")
    world = load_world_text(text)
    data = {"name": "m", "bounds": [-5, -5, 5, 5], "start": [-4, 0], "goal": [4, 0],
            "obstacles": [o.to_data() | ({"motion": m.to_data()} if m else {})
                          for o, m in zip(world.obstacles, world.motions)]}
    again = load_world_text(dump_world(data))
    assert again.motions == world.motions
    assert again.obstacle_xy(1, 3.3) == pytest.approx(world.obstacle_xy(1, 3.3))


def test_every_jump_of_a_looping_path_is_flagged_for_the_contact_checks():
    """Brute force: over eight periods in control-step windows, any window in which the position jumps is one
    `jumps_between` flags (it may flag a neighbour too: that only costs a check)."""
    k = Keyframes((0.0, 1.3, 2.9), ((0.0, 0.0), (2.0, 0.0), (2.0, 2.0)), "linear", "loop")
    dt = 1.0 / 240.0
    for start in range(0, int(8 * 2.9 / dt), 12):
        times = [(start + j) * dt for j in range(13)]
        steps = [math.dist(k.position(a), k.position(b)) for a, b in zip(times, times[1:])]
        if max(steps) > 0.5:  # a restart from the first keyframe
            assert k.jumps_between(times[0], times[-1]), times[0]


def test_a_traced_path_is_cut_at_each_restart_and_nowhere_else():
    from testbed.scenario.motion import traced

    k = Keyframes((0.0, 1.0, 2.0), ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0)), "linear", "loop")
    pieces = traced(k, 0.0, 5.0, 0.05)
    assert len(pieces) == 3  # restarts at 2 s and 4 s
    for piece in pieces:
        assert np.max(np.linalg.norm(np.diff(piece, axis=0), axis=1)) <= 0.05 + 1e-9  # 1 m/s at 0.05 s steps
    # 101 samples, less the one at each restart's instant (2 s, 4 s: the windows either side of it are both cut)
    assert sum(len(p) for p in pieces) == 99 and pieces[0][0].tolist() == [0.0, 0.0]
    assert not k.jumps_between(0.0, 0.05)  # the first window is no restart
    assert len(traced(Waypoints(((0.0, 0.0), (1.0, 0.0)), 1.0), 0.0, 5.0)) == 1  # back and forth: no jump
