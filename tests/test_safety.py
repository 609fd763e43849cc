"""The safety layer and the arc geometry under it, on hand-made surfaces."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planners.apf import TangentialApf, TangentialParams
from planners.arcs import rim_limited, rollout
from planners.base import Command, Observation, RobotLimits, Task
from planners.geometry import footprint_clearance
from planners.safety import SafetyLayer, SafetyParams

COMPACT = RobotLimits(0.34, 2.0, 3.0, half_extents_m=(0.254, 0.215), max_accel_m_s2=3.0, track_width_m=0.39)


def wall(x_m: float, half_length_m: float = 2.0) -> np.ndarray:
    """Points 1 cm apart on the line x = x_m."""
    y = np.arange(-half_length_m, half_length_m + 1e-9, 0.01)
    return np.column_stack([np.full(len(y), x_m), y])


def obs(points: np.ndarray, position=(0.0, 0.0), yaw=0.0, time_s=0.0) -> Observation:
    return Observation(np.array(position, dtype=float), yaw, time_s, np.zeros((0, 2)), np.asarray(points, float))


def ahead(v: float = 2.0, w: float = 0.0) -> Command:
    return Command(np.array([1.0, 0.0]), v, w)


def test_rollout_is_the_closed_form_arc():
    poses = rollout((1.0, 2.0, 0.0), np.array([1.0, 2.0]), np.array([0.0, 1.0]), np.array([0.5, math.pi / 2]))
    assert poses[0, 0] == pytest.approx([1.5, 2.0, 0.0])
    # v = 2, w = 1: a circle of radius 2 about (1, 4); a quarter turn reaches (3, 4) heading +y.
    assert poses[1, 1] == pytest.approx([3.0, 4.0, math.pi / 2])


def test_footprint_clearance_of_the_rectangle_by_hand():
    limits = COMPACT
    pose = np.array([0.0, 0.0, 0.0])
    assert footprint_clearance(pose, np.array([[1.0, 0.0]]), limits) == pytest.approx(1.0 - 0.254)
    assert footprint_clearance(pose, np.array([[0.0, -1.0]]), limits) == pytest.approx(1.0 - 0.215)
    assert footprint_clearance(pose, np.array([[0.554, 0.615]]), limits) == pytest.approx(0.5)  # off a corner
    assert footprint_clearance(pose, np.array([[0.1, 0.0]]), limits) == pytest.approx(-0.154)  # inside
    turned = np.array([0.0, 0.0, math.pi / 2])
    assert footprint_clearance(turned, np.array([[1.0, 0.0]]), limits) == pytest.approx(1.0 - 0.215)
    disc = RobotLimits(0.3, 1.0, 1.0)
    assert footprint_clearance(pose, np.array([[1.0, 0.0], [0.0, 2.0]]), disc) == pytest.approx(0.7)


def test_rim_speed_limit_gives_up_forward_speed():
    assert rim_limited(2.0, 2.0, COMPACT) == pytest.approx(2.0 - 2.0 * 0.195)
    assert rim_limited(0.5, 1.0, COMPACT) == 0.5


def test_open_space_passes_the_command_through():
    layer = SafetyLayer(COMPACT)
    out = layer.filter(obs(np.zeros((0, 2))), ahead(1.7, 0.3))
    assert (out.linear_m_s, out.angular_rad_s) == (1.7, 0.3)
    assert out.info["safety"] == "clear"


def test_proximity_regulation_by_hand():
    """A wall beside the path (not ahead): speed = v_max (c - margin) / (slow - margin)."""
    p = SafetyParams()
    side = np.column_stack([np.arange(-3, 3, 0.01), np.full(600, 0.215 + 0.3)])  # 0.3 m off the side
    out = SafetyLayer(COMPACT, p).filter(obs(side), ahead(2.0))
    expected = 2.0 * (0.3 - p.safety_margin_m) / (p.safety_slow_clearance_m - p.safety_margin_m)
    assert out.linear_m_s == pytest.approx(expected)
    assert out.info["safety"] == "slowed"


def test_stops_before_a_wall_in_closed_loop():
    """A unicycle that does exactly what it is told, driven at a wall: it halts short by the margin."""
    p = SafetyParams()
    layer = SafetyLayer(COMPACT, p)
    points = wall(2.0)
    x, t, closest = 0.0, 0.0, math.inf
    for _ in range(200):
        out = layer.filter(obs(points, (x, 0.0), 0.0, t), ahead(2.0))
        x += out.linear_m_s * 0.05
        t += 0.05
        closest = min(closest, 2.0 - (x + 0.254))
    assert closest >= p.safety_margin_m - 1e-9
    assert closest < p.safety_margin_m + 0.15  # and it did get there, not stop a metre short


def test_blocked_ahead_turns_in_place_then_backs_up_then_stops():
    post = np.array([[0.30, 0.15]])  # 4.6 cm ahead of the front edge, near its left corner
    out = SafetyLayer(COMPACT).filter(obs(post), Command(np.array([0.0, 1.0]), 1.0, 0.0))  # the method wants left
    assert out.linear_m_s == 0.0 and out.angular_rad_s > 0 and out.info["safety"] == "turning"
    # Turning right would sweep the front-left corner into the post: back up for room instead.
    out = SafetyLayer(COMPACT).filter(obs(post), Command(np.array([0.0, -1.0]), 1.0, -2.0))
    assert out.info["safety"] == "reversing" and out.linear_m_s < 0
    behind = np.vstack([post, -post])  # and with no room behind (a post by the rear right), it turns the free way
    out = SafetyLayer(COMPACT).filter(obs(behind), Command(np.array([0.0, -1.0]), 1.0, -2.0))
    assert out.linear_m_s == 0.0 and out.angular_rad_s > 0 and out.info["safety"] == "turning"
    front = wall(0.254 + 0.06, 0.5)  # 6 cm ahead of the nose: outside the margin, but no room to go on
    # Sides too close to turn (a turning corner would sweep into them), the way back clear.
    sides = np.vstack([front, np.column_stack([np.linspace(-0.2, 0.25, 50), np.full(50, 0.215 + 0.06)]),
                       np.column_stack([np.linspace(-0.2, 0.25, 50), np.full(50, -0.215 - 0.06)])])
    out = SafetyLayer(COMPACT).filter(obs(sides), ahead(1.0))
    assert out.info["safety"] == "reversing" and out.linear_m_s < 0 and out.angular_rad_s == 0.0
    boxed = np.vstack([sides, wall(-0.254 - 0.06, 0.5)])
    out = SafetyLayer(COMPACT).filter(obs(boxed), ahead(1.0))
    assert (out.linear_m_s, out.angular_rad_s, out.info["safety"]) == (0.0, 0.0, "stopped")


def test_inside_the_margin_only_a_move_that_gains_clearance():
    """3 cm from a surface (the margin is 5 cm): a move must gain clearance, and come no closer than 2 cm."""
    p = SafetyParams()
    front = wall(0.254 + 0.03)  # 3 cm ahead of the nose: turning would swing a front corner into it
    out = SafetyLayer(COMPACT, p).filter(obs(front), ahead(1.0))
    assert out.info["safety"] == "reversing" and out.linear_m_s < 0 and out.angular_rad_s == 0.0
    left = np.column_stack([np.arange(-3, 3, 0.01), np.full(600, 0.215 + 0.03)])  # 3 cm beside the left side
    # Along the wall keeps 3 cm (no gain); any turn swings a corner to within 2 cm: it stops rather than creep.
    for command in (ahead(1.0), Command(np.array([1.0, -1.0]), 0.5, -1.0), Command(np.array([0.0, -1.0]), 0.0, -1.0)):
        out = SafetyLayer(COMPACT, p).filter(obs(left), command)
        assert (out.linear_m_s, out.angular_rad_s, out.info["safety"]) == (0.0, 0.0, "stopped")
    # Headed 30 deg away from it, going on gains clearance at once: taken, at the proximity cap.
    out = SafetyLayer(COMPACT, p).filter(obs(left, yaw=-math.pi / 6), Command(np.array([1.0, -0.6]), 1.0, 0.0))
    assert out.info["safety"] == "recovering" and out.linear_m_s == pytest.approx(p.safety_min_speed_m_s)


def test_a_base_that_drifts_sideways_is_stopped_before_it_touches():
    """The plant slips 0.5 mm a step towards the wall whenever it moves (as a skid-steer base turning in place
    does); the method keeps asking to go along the wall and into it. Taking moves that only keep the clearance
    would creep into a contact (as it did on BARN world 126, seed 1: 9 cm in 13 s); the layer must end up
    stopped with clearance left."""
    layer = SafetyLayer(COMPACT)
    wall_y = 0.215 + 0.08
    points = np.column_stack([np.arange(-3, 8, 0.01), np.full(1100, wall_y)])
    x = y = yaw = t = 0.0
    closest = math.inf
    for step in range(600):
        wants = Command(np.array([1.0, 0.3 if step % 2 else -0.1]), 0.6, 0.8 if step % 2 else -0.8)
        out = layer.filter(obs(points, (x, y), yaw, t), wants)
        v, w = out.linear_m_s, out.angular_rad_s
        x += v * math.cos(yaw) * 0.05
        y += v * math.sin(yaw) * 0.05 + (0.0005 if (v or w) else 0.0)
        yaw += w * 0.05
        t += 0.05
        closest = min(closest, float(footprint_clearance(np.array([x, y, yaw]), points, COMPACT)))
    assert closest > 0.0
    assert out.info["safety"] == "stopped"


def test_turns_are_held_to_the_lateral_grip():
    side = np.array([[5.0, 5.0]])  # something within reach, far away
    out = SafetyLayer(COMPACT).filter(obs(side), ahead(2.0, 3.0))
    assert out.linear_m_s * abs(out.angular_rad_s) <= COMPACT.max_lateral_accel_m_s2 + 1e-9
    assert out.angular_rad_s == pytest.approx(3.0)  # the turn is kept, the speed given up


def test_measured_speed_brakes_before_turning():
    """Moving at 1.5 m/s (two poses 7.5 cm apart) towards a close wall: brake straight first."""
    layer = SafetyLayer(COMPACT)
    points = wall(0.254 + 0.12, 0.5)
    layer.filter(obs(points, (-0.075, 0.0), 0.0, 0.0), ahead(1.5))
    out = layer.filter(obs(points, (0.0, 0.0), 0.0, 0.05), Command(np.array([0.0, 1.0]), 0.3, 2.0))
    assert out.info["measured_speed_m_s"] == pytest.approx(1.5)
    assert (out.linear_m_s, out.angular_rad_s, out.info["safety"]) == (0.0, 0.0, "braking")


def test_safety_off_is_the_raw_method():
    task = Task((0, 0), (10, 0), (-5, -5, 15, 5), 0.3, COMPACT, seed=0)
    points = wall(1.0, 0.3)
    results = []
    for mode in ("on", "off"):
        planner = TangentialApf(TangentialParams(safety=mode))
        planner.reset(task)
        results.append(planner.act(Observation(np.zeros(2), 0.0, 0.0, np.array([[1.0, 0.0]]), points)))
    on, off = results
    assert np.allclose(on.direction, off.direction)  # the method's direction is never changed
    assert "safety" not in off.info and off.linear_m_s > on.linear_m_s


def test_unknown_safety_mode_is_refused():
    with pytest.raises(ValueError, match="safety must be one of on, off"):
        TangentialParams(safety="maybe")


def test_a_variant_runs_the_raw_method_beside_the_plain_one(tmp_path):
    from testbed.episode.runner import resolve_planner, run_episode
    from testbed.errors import UsageError
    from testbed.scenario.library import bundled_worlds
    from testbed.scenario.world import load_world

    world = load_world(bundled_worlds()["fig5a"])
    raw = run_episode(world, "apf-tangential@safety=off", model="pointmass")
    assert raw.planner == "apf-tangential@safety=off" and raw.params["safety"] == "off"
    assert run_episode(world, "apf-tangential", model="pointmass").params["safety"] == "on"
    with pytest.raises(UsageError, match="unknown parameter .* known: .*safety"):
        resolve_planner("apf-tangential@safty=off")
    with pytest.raises(UsageError, match="unknown planner"):
        resolve_planner("apf-tangentail@safety=off")


def test_the_compiled_rollout_is_the_numpy_expressions_to_the_bit():
    """Command by command and time by time: the poses the numpy expression gave, straight lines included."""
    rng = np.random.default_rng(12)
    for _ in range(300):
        pose = tuple(rng.uniform(-10, 10, 3).tolist())
        v = rng.uniform(-2, 2, 10)
        w = np.where(rng.random(10) < 0.3, rng.choice([0.0, 1e-10, -2e-9]), rng.uniform(-3, 3, 10))
        t = np.linspace(0.0, 2.0, 21)
        x, y, yaw = pose
        vv, ww, tt = v.reshape(-1, 1), w.reshape(-1, 1), t.reshape(1, -1)
        heading = yaw + ww * tt
        straight = np.abs(ww) < 1e-9
        safe_w = np.where(straight, 1.0, ww)
        dx = np.where(straight, vv * tt * np.cos(yaw), vv / safe_w * (np.sin(heading) - np.sin(yaw)))
        dy = np.where(straight, vv * tt * np.sin(yaw), -vv / safe_w * (np.cos(heading) - np.cos(yaw)))
        expected = np.stack([x + dx, y + dy, np.broadcast_to(heading, dx.shape)], axis=-1)
        assert np.array_equal(rollout(pose, v, w, t), expected)
    assert rollout((0.0, 0.0, 0.0), 1.0, 0.0, [0.5]).tolist() == [[[0.5, 0.0, 0.0]]]


def test_the_compiled_near_points_are_the_numpy_expressions():
    """near_points: the points whose offset's einsum is within the reach squared, in their order."""
    from planners.arcs import near_points

    rng = np.random.default_rng(13)
    for _ in range(300):
        points = rng.uniform(-5, 5, (int(rng.integers(0, 400)), 2))
        centre, reach = rng.uniform(-3, 3, 2), float(rng.uniform(0.0, 4.0))
        offset = points - centre
        expected = points[np.einsum("ij,ij->i", offset, offset) <= reach * reach]
        ours = near_points(points, centre, reach)
        assert ours.shape == expected.shape and np.array_equal(ours, expected)


def test_the_rim_limit_on_floats_is_numpys_to_the_bit():
    """rim_limited on floats (plain Python) as numpy's maximum and clip gave on floats: signed zeros and a turn
    with no room for speed included."""
    rng = np.random.default_rng(14)
    for track in (0.39, 1.0, 4.0):
        limits = RobotLimits(0.34, 2.0, 3.0, (0.25, 0.2), track_width_m=track)
        special = [0.0, -0.0, 1.0, -1.0, 2.0, -2.0, 2 * 2.0 / track, -2 * 2.0 / track]
        v = np.concatenate([np.repeat(special, len(special)), rng.uniform(-3, 3, 3000)])
        w = np.concatenate([np.tile(special, len(special)), rng.uniform(-12, 12, 3000)])
        room = np.maximum(0.0, limits.max_speed_m_s - np.abs(w) * limits.track_width_m / 2)
        for k in range(len(v)):
            on_floats = rim_limited(float(v[k]), float(w[k]), limits)
            expected = float(np.clip(float(v[k]), -float(room[k]), float(room[k])))
            assert type(on_floats) is float and np.float64(on_floats).tobytes() == np.float64(expected).tobytes()


def test_the_compiled_depth_inside_the_bounds_is_the_numpy_expressions():
    """depth_inside: the least over each arc's first poses of numpy's minimum of the four sides' depths."""
    from planners.arcs import depth_inside

    rng = np.random.default_rng(15)
    bounds, r = (-1.0, -2.0, 3.0, 4.0), 0.34
    for _ in range(200):
        poses = rng.uniform(-3, 5, (int(rng.integers(1, 16)), int(rng.integers(1, 41)), 3))
        count = int(rng.integers(1, poses.shape[1] + 1))
        x, y = poses[:, :count, 0], poses[:, :count, 1]
        xmin, ymin, xmax, ymax = bounds
        expected = np.minimum(np.minimum(x - xmin - r, xmax - r - x), np.minimum(y - ymin - r, ymax - r - y)).min(axis=1)
        assert np.array_equal(depth_inside(poses, count, bounds, r), expected)


def _ways_out_in_numpy(gaps, margins, times, unseen, leaves, horizon_s):
    """Rule 6's scoring as the layer wrote it in numpy (0.3.0.dev16): the reference the compiled loop keeps to."""
    conflict = (gaps < margins) | (np.arange(len(times))[None, :] >= unseen[:, None])
    least = gaps.min(axis=1)
    first = conflict.argmax(axis=1)
    conflicts = conflict.any(axis=1)
    scores = np.where(conflicts, times[first], horizon_s + 1.0 + least)
    for rank, k in enumerate((len(gaps) - 2, len(gaps) - 1, 1)):
        if not conflicts[k]:
            scores[k] = horizon_s + 100.0 - rank
    ties = np.where(conflicts, gaps[np.arange(len(gaps)), first], least)
    scores = np.where(leaves & (np.arange(len(scores)) > 0), -np.inf, scores)
    return scores, ties, least, np.lexsort((-ties, -scores))


def test_the_compiled_ways_out_are_the_numpy_expressions_to_the_bit():
    """The ways out's scores, ties, least gaps and the order they are tried in, as numpy gave them: gaps drawn
    coarse (ties between options, gaps on the margin, a way out with no conflict, infinite gaps: no mover)."""
    from planners.safety import _kernels

    rng = np.random.default_rng(16)
    times = np.linspace(0.0, 2.0, 41)[1:]
    margins = 0.1 + 0.05 * times
    for case in range(3000):
        options = int(rng.integers(4, 16))
        gaps = rng.choice([0.1, 0.15, 0.2, 0.5, 1.0, 2.0, np.inf], (options, len(times))) + rng.choice(
            [0.0, 0.0, 0.001], (options, len(times)))
        if case % 3 == 0:
            gaps[rng.integers(0, options)] = np.inf
        if case % 7 == 0:  # a NaN gap (none comes from the movers' gaps): numpy's least and order, NaN last
            gaps[rng.integers(0, options), rng.integers(0, len(times))] = np.nan
        unseen = np.where(rng.uniform(size=options) < 0.3, rng.integers(0, len(times), options), len(times))
        leaves = rng.uniform(size=options) < (0.2 if case % 2 else 0.0)
        got = _kernels().ways_out(gaps, margins, times, unseen.astype(np.int64), leaves, 2.0)
        for a, b in zip(got, _ways_out_in_numpy(gaps, margins, times, unseen, leaves, 2.0)):
            assert a.shape == b.shape and a.tobytes() == np.asarray(b, dtype=a.dtype).tobytes()
