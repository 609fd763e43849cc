"""Planners among movers, with hand-made observations: prediction shifts only the movers' points, the safety
layer does not stand in the way of a mover coming at the robot, and DWA refuses arcs that meet one."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from planners.base import Command, Movers, Observation, Rays, RobotLimits, Task, Tracks, predicted
from planners.dwa import Dwa, DwaParams
from planners.movers import predicted_gaps
from planners.safety import SafetyLayer, SafetyParams
from planners.seen import RecentFreeSpace

LIMITS = RobotLimits(footprint_radius_m=0.34, max_speed_m_s=2.0, max_yaw_rate_rad_s=3.0,
                     half_extents_m=(0.255, 0.215), max_accel_m_s2=3.0, max_yaw_accel_rad_s2=6.0)


def _circle(centre, radius=0.3, count=24):
    angles = np.linspace(0, 2 * np.pi, count, endpoint=False)
    return np.asarray(centre) + radius * np.column_stack([np.cos(angles), np.sin(angles)])


def _obs(static: np.ndarray, mover_at, mover_velocity, time_s=1.0) -> Observation:
    surface = _circle(mover_at)
    velocity = np.tile(mover_velocity, (len(surface), 1))
    nearest = surface[np.argmin(np.linalg.norm(surface, axis=1))][None]
    movers = Movers(surface, velocity, np.array([mover_at], dtype=float), np.array([mover_velocity], dtype=float),
                    np.array([0.3]))
    return Observation(np.zeros(2), 0.0, time_s, np.vstack([static[:1], nearest]).reshape(-1, 2),
                       np.vstack([static, surface]), movers=movers)


def test_prediction_moves_the_movers_points_and_nothing_else():
    static = np.array([[0.0, 2.0], [0.1, 2.0]])
    obs = _obs(static, (3.0, 0.0), (-1.0, 0.5))
    ahead = predicted(obs, 0.5)
    assert np.array_equal(ahead.surface_points_m[:2], static)
    assert ahead.surface_points_m[2:] == pytest.approx(obs.surface_points_m[2:] + [-0.5, 0.25])
    assert ahead.obstacle_points_m[0] == pytest.approx(static[0])
    assert ahead.obstacle_points_m[1] == pytest.approx(obs.obstacle_points_m[1] + [-0.5, 0.25])
    assert ahead.movers.disc_centres_m[0] == pytest.approx((2.5, 0.25))
    assert np.array_equal(ahead.static_surface_m(), static)
    assert predicted(obs, 0.0) is obs


def test_predicted_gaps_by_hand():
    movers = Movers(np.zeros((0, 2)), np.zeros((0, 2)), np.array([[3.0, 0.0]]), np.array([[-1.0, 0.0]]),
                    np.array([0.3]))
    poses = np.array([[[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]]])  # the robot at 0 s and, 0.5 m on, at 1 s
    gaps = predicted_gaps(poses, np.array([0.0, 1.0]), movers, 0.34)
    assert gaps[0] == pytest.approx([3.0 - 0.64, 2.0 - 0.5 - 0.64])


def test_the_safety_layer_gets_out_of_the_way_of_a_mover_coming_at_a_standing_robot():
    layer = SafetyLayer(LIMITS, SafetyParams())
    stand = Command(np.zeros(2), 0.0, 0.0)
    coming = _obs(np.array([[0.0, 3.0]]), (1.4, 0.0), (-1.2, 0.0))
    out = layer.filter(coming, stand)
    assert out.info["safety"] == "evading"
    assert (out.linear_m_s, out.angular_rad_s) != (0.0, 0.0)  # standing still is not safe here
    # What it chose keeps more clearance to the mover over the horizon than standing would.
    times = np.linspace(0.0, 1.0, 21)
    from planners.arcs import rollout

    chosen = rollout((0.0, 0.0, 0.0), np.array([out.linear_m_s]), np.array([out.angular_rad_s]), times)
    standing = rollout((0.0, 0.0, 0.0), np.array([0.0]), np.array([0.0]), times)
    assert predicted_gaps(chosen, times, coming.movers, 0.34).min() > predicted_gaps(standing, times, coming.movers,
                                                                                        0.34).min() + 0.2
    # The same mover going away: the command stands as it was.
    going = _obs(np.array([[0.0, 3.0]]), (1.4, 0.0), (1.2, 0.0))
    assert SafetyLayer(LIMITS, SafetyParams()).filter(going, stand).info["safety"] != "evading"


def test_the_evasion_stays_inside_the_worlds_bounds():
    # A mover coming head on at a robot standing 0.5 m inside the bounds' left edge, facing +x: without bounds
    # the layer backs away, out of the world (x < -0.5 + 0.34 within its horizon); given them, it takes an
    # option that keeps the footprint inside, whose predicted conflict with the mover comes no sooner than
    # standing's.
    from planners.arcs import rollout

    stand = Command(np.zeros(2), 0.0, 0.0)
    coming = _obs(np.array([[0.0, 3.0]]), (1.4, 0.0), (-1.2, 0.0))
    free = SafetyLayer(LIMITS, SafetyParams()).filter(coming, stand)
    assert free.info["safety"] == "evading" and free.linear_m_s < 0 and free.angular_rad_s == 0.0
    bounds = (-0.5, -5.0, 10.0, 5.0)
    kept = SafetyLayer(LIMITS, SafetyParams(), bounds=bounds).filter(coming, stand)
    assert kept.info["safety"] == "evading" and (kept.linear_m_s, kept.angular_rad_s) != (free.linear_m_s, 0.0)
    times = np.linspace(0.0, 1.0, 21)
    path = rollout((0.0, 0.0, 0.0), np.array([kept.linear_m_s]), np.array([kept.angular_rad_s]), times)[0]
    assert path[:, 0].min() >= bounds[0] + LIMITS.footprint_radius_m
    long = np.linspace(0.0, 2.0, 41)
    kept_path = rollout((0.0, 0.0, 0.0), np.array([kept.linear_m_s]), np.array([kept.angular_rad_s]), long)
    standing = rollout((0.0, 0.0, 0.0), np.array([0.0]), np.array([0.0]), long)

    def first_conflict_s(poses: np.ndarray) -> float:
        return float(long[np.argmax(predicted_gaps(poses, long, coming.movers, 0.34)[0] < 0.05)])

    assert first_conflict_s(kept_path) >= first_conflict_s(standing) == pytest.approx(0.6)  # (0.76 - 0.05) / 1.2
    # A footprint already over the edge (bound at -0.2: 0.14 m out) may still evade, but not further out: from a
    # mover coming down on it from the side, it drives on along the edge.
    over = (-0.2, -5.0, 10.0, 5.0)
    side = _obs(np.array([[3.0, 3.0]]), (0.0, 1.4), (0.0, -1.2))
    moved = SafetyLayer(LIMITS, SafetyParams(), bounds=over).filter(side, stand)
    assert moved.info["safety"] == "evading" and (moved.linear_m_s, moved.angular_rad_s) != (0.0, 0.0)
    path = rollout((0.0, 0.0, 0.0), np.array([moved.linear_m_s]), np.array([moved.angular_rad_s]), times)[0]
    assert path[:, 0].min() >= -0.2 + LIMITS.footprint_radius_m - 0.14 - 1e-9


def test_a_mover_coming_from_behind_faster_than_half_speed_is_outrun():
    # 1.2 m behind a robot that drives on at 1 m/s, a mover comes on at 1.6 m/s: at the method's speed, or at half
    # the top speed, it catches up within the 2 s compared (gap 1.2 - 0.64 = 0.56 closing at 0.6 m/s: under the
    # margin at 0.85 s); at the top speed it falls behind, so the layer goes straight on at that speed.
    layer = SafetyLayer(LIMITS, SafetyParams())
    behind = _obs(np.array([[0.0, 6.0]]), (-1.2, 0.0), (1.6, 0.0))
    out = layer.filter(behind, Command(np.array([1.0, 0.0]), 1.0, 0.0))
    assert out.info["safety"] == "evading" and (out.linear_m_s, out.angular_rad_s) == (LIMITS.max_speed_m_s, 0.0)


def test_dwa_refuses_the_arcs_that_meet_a_mover_even_where_it_could_stop_short():
    planner = Dwa(DwaParams())
    planner.reset(Task((0.0, 0.0), (8.0, 0.0), (-5.0, -5.0, 10.0, 5.0), 0.3, LIMITS, 0))
    crossing = _obs(np.array([[0.0, 4.0]]), (1.5, -1.5), (0.0, 1.5))  # will cross the robot's line at x = 1.5
    planner.update_map(crossing)
    planner._last = (1.0, 0.0)  # driving on at its top speed (DwaParams: 1 m/s): the window holds fast arcs
    scored = planner.evaluate(crossing)
    with_movers = scored["admissible"].copy()
    still = Observation(crossing.position_m, 0.0, 1.0, crossing.obstacle_points_m, crossing.static_surface_m())
    without = planner.evaluate(still)["admissible"]
    fast_straight = (scored["v"] > 0.9) & (np.abs(scored["w"]) < 0.2)
    assert fast_straight.any() and without[fast_straight].all()
    assert not with_movers[fast_straight].any()


def test_the_compiled_gaps_are_the_numpy_expressions_to_the_bit():
    """predicted_gaps pose by pose and disc by disc: the floats (and the shape) of the numpy expression it replaced."""
    rng = np.random.default_rng(9)
    for _ in range(200):
        discs, options, samples = (int(n) for n in rng.integers(1, 25, 3))
        movers = Movers(np.zeros((0, 2)), np.zeros((0, 2)), rng.uniform(-8, 8, (discs, 2)),
                        rng.normal(0.0, 1.3, (discs, 2)), rng.uniform(0.1, 0.8, discs))
        poses = np.concatenate([rng.uniform(-3, 3, (options, samples, 2)), rng.uniform(-3, 3, (options, samples, 1))],
                               axis=-1)
        times = np.sort(rng.uniform(0.0, 2.0, samples))
        centres = movers.disc_centres_m[None] + times[:, None, None] * movers.disc_velocities_m_s[None]
        offset = poses[..., None, :2] - centres[None]
        reference = (np.sqrt(np.einsum("ktdi,ktdi->ktd", offset, offset)) - movers.disc_radii_m - 0.33).min(axis=-1)
        assert np.array_equal(predicted_gaps(poses, times, movers, 0.33), reference)


def test_a_mover_upon_the_robot_whatever_it_does_is_met_by_the_option_that_closes_on_it_the_slowest():
    # Head on, 0.66 m away (a gap of 0.02 m, under the margin already), closing at 1.5 m/s: every option conflicts
    # at the first instant compared (0.05 s), so the first conflict's time ties them all. The tie goes to the
    # option whose gap is the largest at that instant (a naive evaluation of every option): backing straight at
    # half the top speed (0.02 - 0.05 * (1.5 - 1.0) = -0.005 m), never the method's command, which drives on into
    # the mover (0.02 - 0.05 * 2.5 = -0.105 m).
    from planners.arcs import rim_limited, rollout

    layer = SafetyLayer(LIMITS, SafetyParams())
    upon = _obs(np.array([[0.0, 6.0]]), (0.66, 0.0), (-1.5, 0.0))
    out = layer.filter(upon, Command(np.array([1.0, 0.0]), 1.0, 0.0))
    p = SafetyParams()
    turn, half, top = 1.5, 1.0, 2.0
    options = np.array([(1.0, 0.0), (0.0, 0.0), (-p.safety_reverse_m_s, 0.0), (-half, 0.0), (0.0, turn), (0.0, -turn),
                        (half, turn / 2), (half, -turn / 2), (half, turn), (half, -turn), (top, 0.0),
                        (top, turn / 2), (top, -turn / 2)])
    options[:, 0] = rim_limited(options[:, 0], options[:, 1], LIMITS)
    times = np.linspace(0.0, 2.0, 41)[1:]
    at_first = []
    for v, w in options:
        poses = rollout((0.0, 0.0, 0.0), np.array([v]), np.array([w]), times)
        gaps = predicted_gaps(poses, times, upon.movers, LIMITS.footprint_radius_m)[0]
        assert gaps[0] < p.safety_margin_m  # every one conflicts at once
        at_first.append(gaps[0])
    assert at_first[0] == pytest.approx(-0.105) and max(at_first) == pytest.approx(-0.005)
    assert out.info["safety"] == "evading"
    assert (out.linear_m_s, out.angular_rad_s) == tuple(options[int(np.argmax(at_first))]) == (-1.0, 0.0)


def test_having_evaded_the_layer_gives_the_command_back_only_once_it_is_clear_over_the_whole_horizon():
    # The method drives straight on at 1 m/s at a mover coming head on at 0.5 m/s. 1.44 m away, the margin is lost
    # 0.5 s ahead: the layer evades. Next step, 2.94 m away, it would be lost only 1.5 s ahead: beyond the static
    # horizon (1 s), within the movers' (2 s). A layer with nothing behind it gives the method its command; one
    # that evaded at the last step keeps evading; one whose evasion was long ago does not.
    drive = Command(np.array([1.0, 0.0]), 1.0, 0.0)
    near = _obs(np.array([[0.0, 6.0]]), (1.44, 0.0), (-0.5, 0.0), time_s=1.0)
    later = _obs(np.array([[0.0, 6.0]]), (2.94, 0.0), (-0.5, 0.0), time_s=1.05)
    fresh = SafetyLayer(LIMITS, SafetyParams())
    assert fresh.filter(later, drive).info.get("safety") != "evading"
    layer = SafetyLayer(LIMITS, SafetyParams())
    assert layer.filter(near, drive).info["safety"] == "evading"
    kept = layer.filter(later, drive)
    assert kept.info["safety"] == "evading" and (kept.linear_m_s, kept.angular_rad_s) != (1.0, 0.0)
    again = layer.filter(later, drive)  # a second command of the same step is judged as the first
    assert (again.linear_m_s, again.angular_rad_s, again.info["safety"]) == (kept.linear_m_s, kept.angular_rad_s,
                                                                              "evading")
    long_ago = SafetyLayer(LIMITS, SafetyParams())
    assert long_ago.filter(_obs(np.array([[0.0, 6.0]]), (1.44, 0.0), (-0.5, 0.0), time_s=0.5), drive).info[
        "safety"] == "evading"
    assert long_ago.filter(later, drive).info.get("safety") != "evading"


def test_the_margin_to_a_mover_grows_with_the_time_ahead_by_the_spread():
    # A mover passes the standing robot sideways at 1 m/s, its closest approach 0.8 s ahead with a gap of 0.2 m
    # (0.84 m between centres, less the mover's 0.3 and the robot's 0.34). With no spread the margin is 0.05 m
    # and standing is kept; with 0.3 m/s of spread the margin 0.6 s ahead is 0.23 m, more than the 0.22 m gap
    # then (by hand): the layer evades, and its way out keeps the grown margin longer than standing would have.
    stand = Command(np.zeros(2), 0.0, 0.0)
    passing = _obs(np.array([[0.0, 6.0]]), (0.84, -0.8), (0.0, 1.0))
    assert SafetyLayer(LIMITS, SafetyParams(safety_mover_spread_m_s=0.0)).filter(passing, stand).info.get(
        "safety") != "evading"
    params = SafetyParams(safety_mover_spread_m_s=0.3)
    out = SafetyLayer(LIMITS, params).filter(passing, stand)
    assert out.info["safety"] == "evading" and (out.linear_m_s, out.angular_rad_s) != (0.0, 0.0)

    def first_conflict_s(v: float, w: float) -> float:  # naive: pose by pose, time by time
        times = np.linspace(0.0, 2.0, 41)[1:]
        x = y = yaw = 0.0
        for t in times:
            x, y, yaw = x + 0.05 * v * np.cos(yaw + 0.025 * w), y + 0.05 * v * np.sin(yaw + 0.025 * w), yaw + 0.05 * w
            gap = np.hypot(x - 0.84, y - (-0.8 + t)) - 0.3 - 0.34
            if gap < 0.05 + 0.3 * t:
                return float(t)
        return np.inf

    assert first_conflict_s(0.0, 0.0) == pytest.approx(0.6)
    assert first_conflict_s(out.linear_m_s, out.angular_rad_s) > 0.6
    with pytest.raises(ValueError, match="safety_mover_spread_m_s"):
        SafetyParams(safety_mover_spread_m_s=-0.1)


def test_a_mover_crossing_ahead_is_yielded_to_on_the_methods_way_not_fled():
    # The method drives on at 1 m/s; a mover crosses 1.5 m ahead at 1.5 m/s, on the robot's line at 1 s, where
    # at 1 m/s the robot would be 0.5 m from it (centres): a conflict. At half speed it stays 0.95 m off (a gap of
    # 0.31 m, by hand), clear over the 2 s: the layer slows on the method's way, where it had backed away.
    drive = Command(np.array([1.0, 0.0]), 1.0, 0.0)
    crossing = _obs(np.array([[0.0, 6.0]]), (1.5, -1.5), (0.0, 1.5))
    out = SafetyLayer(LIMITS, SafetyParams(safety_mover_spread_m_s=0.0)).filter(crossing, drive)
    assert out.info["safety"] == "evading"
    assert (out.linear_m_s, out.angular_rad_s) == (0.5, 0.0)
    times = np.linspace(0.0, 2.0, 41)[1:]
    gaps = np.hypot(1.5 - 0.5 * times, -1.5 + 1.5 * times) - 0.3 - 0.34
    assert gaps.min() == pytest.approx(0.309, abs=1e-3) and out.info["mover_gap_m"] == pytest.approx(gaps.min())


def test_a_fast_track_not_yet_classed_moving_counts_as_a_mover_only_with_safety_unconfirmed_on():
    # A classed mover far off (so the layer's mover rules run) and a track not yet classed moving that comes at the
    # standing robot at 1.2 m/s from 1.4 m: off (the default) it is a static surface 1.06 m away and standing is
    # kept; on, standing meets it within 0.5 s and the layer moves; a threshold above its speed leaves it alone.
    stand = Command(np.zeros(2), 0.0, 0.0)
    base = _obs(np.array([[0.0, 6.0]]), (8.0, 8.0), (0.0, 1.0))
    coming = Tracks(np.array([[8.0, 8.0], [1.4, 0.0]]), np.array([[0.0, 1.0], [-1.2, 0.0]]), np.array([0.3, 0.3]),
                    np.array([True, False]))
    surface = np.vstack([[0.0, 6.0], _circle((1.4, 0.0)), base.movers.surface_m])  # the movers' points come last
    obs = Observation(base.position_m, base.yaw_rad, base.time_s, base.obstacle_points_m, surface, tracks=coming,
                      movers=base.movers)
    assert len(obs.static_surface_m()) == 25  # the unconfirmed track's circle is static surface to the static rules
    assert SafetyLayer(LIMITS, SafetyParams()).filter(obs, stand).info.get("safety") != "evading"
    out = SafetyLayer(LIMITS, SafetyParams(safety_unconfirmed="on")).filter(obs, stand)
    assert out.info["safety"] == "evading" and (out.linear_m_s, out.angular_rad_s) != (0.0, 0.0)
    slow_enough = SafetyParams(safety_unconfirmed="on", safety_unconfirmed_speed_m_s=1.5)
    assert SafetyLayer(LIMITS, slow_enough).filter(obs, stand).info.get("safety") != "evading"
    with pytest.raises(ValueError, match="safety_unconfirmed must be one of on, off"):
        SafetyParams(safety_unconfirmed="yes")


def _fan(origin, facing_rad, free_m=5.0, fov_rad=1.5 * np.pi, count=271, hit_at=None):
    """A lidar scan from `origin`: `count` rays over `fov_rad` about `facing_rad`, each free to `free_m`; with
    `hit_at` (ray index, range) one ray hit something there."""
    bearings = facing_rad + np.linspace(-fov_rad / 2, fov_rad / 2, count)
    ranges = np.full(count, free_m)
    hit = np.zeros(count, dtype=bool)
    if hit_at is not None:
        ranges[hit_at[0]], hit[hit_at[0]] = hit_at[1], True
    origin = np.asarray(origin, dtype=float)
    return Rays(origin, origin + ranges[:, None] * np.column_stack([np.cos(bearings), np.sin(bearings)]), hit)


def test_the_space_seen_free_by_hand():
    # A 270-degree fan facing +x (1-degree rays, free to 5 m; the ray straight ahead hit at 3 m, a 0.05 m margin):
    # seen free ahead short of the hit and to the side short of the range; behind (the blind 90 degrees) and past
    # the range unseen. A later scan facing -x sees behind; once older than the memory, the first is forgotten.
    space = RecentFreeSpace(memory_s=1.0, margin_m=0.05)
    space.add(0.0, _fan((0.0, 0.0), 0.0, hit_at=(135, 3.0)))
    points = np.array([[2.9, 0.0], [2.97, 0.0], [-2.0, 0.0], [0.0, 4.9], [0.0, 5.1], [-1.0, -1.2]])
    assert space.seen_free(points).tolist() == [True, False, False, True, False, True]
    space.add(0.0, _fan((0.0, 0.0), np.pi))  # a second call of the same step is ignored
    assert not space.seen_free(np.array([[-2.0, 0.0]]))[0]
    space.add(0.5, _fan((0.0, 0.0), np.pi))
    assert space.seen_free(points).tolist() == [True, False, True, True, False, True]  # (2.97, 0): neither's
    space.add(1.6, _fan((0.0, 0.0), np.pi))  # the scan at 0 s is forgotten (the one at 0.5 s too)
    assert space.seen_free(points).tolist() == [False, False, True, True, False, True]
    with pytest.raises(ValueError, match="memory_s"):
        RecentFreeSpace(memory_s=-1.0, margin_m=0.0)


def test_with_blind_backing_on_the_layer_backs_at_speed_only_into_space_seen_free():
    # A mover coming head on at a standing robot facing +x: the layer backs straight at half the top speed (as in
    # test_the_evasion_stays_inside_the_worlds_bounds). With safety_blind_backing on and the space behind never
    # seen (a 270-degree lidar facing +x), it takes another way out; where a scan of the last second saw behind
    # free, it backs as before.
    stand = Command(np.zeros(2), 0.0, 0.0)
    coming = replace(_obs(np.array([[0.0, 3.0]]), (1.4, 0.0), (-1.2, 0.0)), rays=_fan((0.0, 0.0), 0.0))
    assert _drive(SafetyLayer(LIMITS, SafetyParams()).filter(coming, stand)) == (-1.0, 0.0)
    params = SafetyParams(safety_blind_backing="on")
    blind = SafetyLayer(LIMITS, params).filter(coming, stand)
    assert blind.info["safety"] == "evading" and blind.linear_m_s >= -params.safety_reverse_m_s
    seen = SafetyLayer(LIMITS, params)
    seen.note_pose(replace(coming, time_s=0.5, rays=_fan((0.0, 0.0), np.pi)))  # it had faced -x half a second ago
    assert _drive(seen.filter(coming, stand)) == (-1.0, 0.0)
    with pytest.raises(ValueError, match="safety_blind_backing"):
        SafetyParams(safety_blind_backing="maybe")


def _drive(command: Command) -> tuple[float, float]:
    return command.linear_m_s, command.angular_rad_s


def test_with_evasion_proximity_on_a_way_out_keeps_to_the_proximity_cap_of_the_static_surface():
    # The outrun of test_a_mover_coming_from_behind_faster_than_half_speed_is_outrun, beside a wall 0.35 m off the
    # footprint's side (points every 5 cm along y = 0.215 + 0.35): off (the default), the layer goes straight on at
    # the top speed, the wall's rule 1 notwithstanding; on, at rule 1's cap for that clearance, by hand
    # 2 x (0.35 - 0.05) / (0.6 - 0.05) m/s, straight (chosen at the top speed, then capped).
    wall = np.column_stack([np.arange(-2.0, 6.0, 0.05), np.full(160, 0.215 + 0.35)])
    behind = _obs(wall, (-1.2, 0.0), (1.6, 0.0))
    drive = Command(np.array([1.0, 0.0]), 1.0, 0.0)
    out = SafetyLayer(LIMITS, SafetyParams()).filter(behind, drive)
    assert out.info["safety"] == "evading" and (out.linear_m_s, out.angular_rad_s) == (LIMITS.max_speed_m_s, 0.0)
    capped = SafetyLayer(LIMITS, SafetyParams(safety_evasion_proximity="on")).filter(behind, drive)
    assert capped.info["safety"] == "evading"
    assert capped.linear_m_s == pytest.approx(LIMITS.max_speed_m_s * 0.30 / 0.55) and capped.angular_rad_s == 0.0
    # Backing too: a mover comes head on at the standing robot (1.4 m off, 1.2 m/s), a wall 0.25 m off its side;
    # the layer backs away at half the top speed, and with the option at the cap, by hand 2 x 0.20 / 0.55 m/s.
    side = np.column_stack([np.arange(-3.0, 3.0, 0.05), np.full(120, 0.215 + 0.25)])
    coming, stand = _obs(side, (1.4, 0.0), (-1.2, 0.0)), Command(np.zeros(2), 0.0, 0.0)
    out = SafetyLayer(LIMITS, SafetyParams()).filter(coming, stand)
    assert out.info["safety"] == "evading" and (out.linear_m_s, out.angular_rad_s) == (-1.0, 0.0)
    backed = SafetyLayer(LIMITS, SafetyParams(safety_evasion_proximity="on")).filter(coming, stand)
    assert backed.linear_m_s == pytest.approx(-LIMITS.max_speed_m_s * 0.20 / 0.55) and backed.angular_rad_s == 0.0
    with pytest.raises(ValueError, match="safety_evasion_proximity"):
        SafetyParams(safety_evasion_proximity="yes")
