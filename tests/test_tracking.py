"""Tracks that follow movers and a static map that forgets where they were: a synthetic mover seen by a
still sensor, hand-checked velocity and latency; static worlds driven by the robot, where nothing is ever
taken for a mover and the map is exactly the untracked estimator's."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from planners.geometry import Circle, Rectangle
from testbed.scenario.library import resolve_world
from testbed.scenario.robots import get_robot
from testbed.scenario.world import load_world
from testbed.sensing.estimation import ObstacleMap, fit_circle
from testbed.sensing.tracking import MoverTracker, TrackerParams, _associate, _cluster_fits, _kernels, clear_seen_free
from testbed.sim.raycast import PlanarRayCaster
from testbed.sim.simulation import LidarScan, Pose2D, Simulation

ANGLES = np.linspace(-math.pi, math.pi, 720, endpoint=False)


def _scan(shapes, time_s_unused=0.0, origin=(0.0, 0.0)) -> LidarScan:
    ranges = PlanarRayCaster(shapes).ranges(np.array(origin), ANGLES, 30.0)
    return LidarScan(Pose2D(origin[0], origin[1], 0.0), ANGLES, ranges, 30.0)


def _step(static: ObstacleMap, tracker: MoverTracker, scan: LidarScan, time_s: float) -> list[bool]:
    groups = static.segment(scan)
    withheld = tracker.update(groups, scan, time_s)
    for group, held in zip(groups, withheld):
        if not held:
            static.add_group(group)
    clear_seen_free(static, tracker, scan)
    return withheld


def _cluster_fit(points: np.ndarray, max_radius_m: float) -> tuple[float, float, float, float]:
    return tuple(_cluster_fits(points, np.array([0]), np.array([len(points)]), max_radius_m)[0])


def test_the_cluster_fit_is_the_least_squares_circle():
    angles = np.linspace(-0.9, 1.4, 25)
    arc = np.column_stack([3.0 + 0.4 * np.cos(angles), -1.0 + 0.4 * np.sin(angles)])
    extent, cx, cy, radius, circle = _cluster_fit(arc, 1.4)
    (ex, ey), er = fit_circle(arc, 1.4)
    assert (cx, cy, radius) == pytest.approx((ex, ey, er), abs=1e-9) and radius == pytest.approx(0.4)
    assert extent == pytest.approx(np.linalg.norm(arc.max(axis=0) - arc.min(axis=0)))
    line = np.column_stack([np.linspace(0, 1, 10), np.zeros(10)])  # no circle: the box's centre
    assert _cluster_fit(line, 1.4)[1:3] == pytest.approx((0.5, 0.0))


def test_the_clusters_fitted_at_once_are_each_fitted_alone():
    """The compiled pass over a scan's clusters, laid end to end, gives each cluster's own fit to the bit."""
    rng = np.random.default_rng(7)
    clusters = [rng.normal(size=(n, 2)) * rng.uniform(0.05, 1.0) + rng.uniform(-5, 5, 2)
                for n in rng.integers(1, 30, 40)]
    clusters += [np.column_stack([np.linspace(0, 1, 5), np.zeros(5)]), np.zeros((2, 2))]  # a line, a point twice
    sizes = np.array([len(c) for c in clusters])
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    together = _cluster_fits(np.concatenate(clusters), starts, starts + sizes, 1.4)
    alone = np.array([_kernels().cluster_fits(c, np.array([0]), np.array([len(c)]), 1.4)[0] for c in clusters])
    assert np.array_equal(together, alone)
    assert np.array_equal(_kernels().cluster_fits(np.concatenate(clusters), starts, starts + sizes, 1.4), together)


def _associate_reference(measured: np.ndarray, expected: np.ndarray, gate_m: float) -> dict[int, int]:
    """The numpy expression the compiled association replaced: every pair's distance, sorted stably, taken
    greedily while within the gate."""
    distance = np.linalg.norm(measured[:, None, :] - expected[None, :, :], axis=2)
    order = np.argsort(distance, axis=None, kind="stable")
    assigned: dict[int, int] = {}
    taken: set[int] = set()
    for flat in order[: int(np.count_nonzero(distance <= gate_m))]:
        k, j = divmod(int(flat), len(expected))
        if k in assigned or j in taken:
            continue
        assigned[k] = j
        taken.add(j)
    return assigned


def test_the_association_takes_the_nearest_pairs_first_as_the_numpy_expression_did():
    rng = np.random.default_rng(3)
    for trial in range(300):
        measured = rng.uniform(0, 3, (int(rng.integers(1, 15)), 2))
        expected = rng.uniform(0, 3, (int(rng.integers(1, 15)), 2))
        if trial % 3 == 0:  # ties: a measurement on a track, the same distance to two tracks
            expected[0] = measured[0]
            expected = np.vstack([expected, 2 * measured[-1] - expected[-1]])
        for associate in (_associate, _kernels().associate):
            joins = associate(measured, expected, 0.6)
            assert {k: j for k, j in enumerate(joins.tolist()) if j >= 0} == _associate_reference(measured, expected, 0.6)
        # The tracks' states given instead, each predicted ahead in the kernel: as predicted by numpy beforehand.
        states = np.column_stack([expected, rng.uniform(-2, 2, (len(expected), 2))])
        ahead = rng.uniform(0, 0.6, len(expected))
        predicted = states[:, :2] + states[:, 2:] * ahead[:, None]
        for associate in (_associate, _kernels().associate):
            assert np.array_equal(associate(measured, states, 0.6, ahead), _kernels().associate(measured, predicted, 0.6))


def test_a_mover_gets_a_moving_track_with_its_velocity_and_leaves_no_smear():
    velocity = np.array([0.8, -0.3])
    wall = Rectangle((0.0, 9.0), (6.0, 0.2))  # static, behind nothing
    static, tracker = ObstacleMap(), MoverTracker()
    confirmed_at = None
    for k in range(60):  # 3 s at 20 Hz
        t = 0.05 * k
        mover = Circle(tuple(np.array([-1.5, 4.0]) + velocity * t), 0.3)
        _step(static, tracker, _scan([wall, mover]), t)
        if confirmed_at is None and tracker.movers:
            confirmed_at = t
    assert confirmed_at is not None and confirmed_at <= 1.0  # the window's worth of measurements, and a bit
    (track,) = tracker.movers
    assert np.linalg.norm(track.velocity - velocity) < 0.1
    assert np.linalg.norm(track.position - mover.centre) < 0.1 and track.radius_m == pytest.approx(0.3, abs=0.05)
    # The static map holds the wall, and nothing of where the mover has been.
    samples = static.surface_points()
    assert len(samples) and np.all(np.abs(samples[:, 1] - 8.8) < 0.05)
    assert tracker.confirmations == [(track.ident, 0.0, confirmed_at)]


def test_a_mover_that_stops_is_static_again():
    static, tracker = ObstacleMap(), MoverTracker()
    for k in range(80):
        t = 0.05 * k
        x = -1.5 + 0.8 * min(t, 2.0)  # moves for 2 s, then stands
        _step(static, tracker, _scan([Circle((x, 4.0), 0.3)]), t)
        if k == 39:
            assert tracker.movers
    assert not tracker.movers


def test_a_mover_that_starts_is_classed_from_its_recent_centres():
    """It stands 1 s, then moves at 1 m/s: the whole window bends until it has forgotten the standing centres,
    but the latest recent_s keep to a line half a window earlier."""
    def confirmed(params: TrackerParams) -> float | None:
        static, tracker = ObstacleMap(), MoverTracker(params)
        for k in range(60):
            t = 0.05 * k
            _step(static, tracker, _scan([Circle((-1.0 + max(t - 1.0, 0.0), 4.0), 0.3)]), t)
            if tracker.movers:
                return t
        return None

    recent = confirmed(TrackerParams())
    whole = confirmed(TrackerParams(recent_s=0.0))
    assert recent is not None and whole is not None
    displaced_s = TrackerParams().moving_displacement_m / 1.0  # the displacement's worth of motion, at 1 m/s
    assert 1.0 + displaced_s <= recent <= 1.0 + displaced_s + 0.2 < whole


def test_a_mover_coming_slowly_at_the_sensor_is_classed_from_the_long_lag():
    """At 0.5 m/s straight at the sensor its near side comes 0.15 m into what the scan 0.3 s before saw free, short
    of clear_margin_m (0.2 m): without the long lag it is followed, its line straight, and never classed moving. With
    it, its near side stands 0.5 m inside what the scan 1 s before saw free: classed once that scan is a second old."""
    def confirmed(params: TrackerParams) -> float | None:
        static, tracker = ObstacleMap(), MoverTracker(params)
        for k in range(80):
            t = 0.05 * k
            _step(static, tracker, _scan([Circle((0.0, 6.0 - 0.5 * t), 0.3)]), t)
            if tracker.movers:
                return t
        return None

    p = TrackerParams()
    assert p.clear_margin_m / p.evidence_lag_s > 0.5 > p.clear_margin_m / p.evidence_long_lag_s
    assert confirmed(replace(p, evidence_long_lag_s=0.0)) is None
    classed = confirmed(p)
    assert classed is not None and p.evidence_long_lag_s <= classed <= p.evidence_long_lag_s + 0.15


def test_a_mover_that_turns_is_followed_the_sooner_the_more_acceleration_the_filter_allows():
    """At 1 m/s along x for 2 s, then along y: before the corner every setting has its velocity; 0.2 and 0.3 s after
    it the estimate is the nearer the new velocity the larger the filter's white acceleration (measured by hand:
    0.98, 0.72, 0.39 and 0.08 m/s off at 0.2 s for 1, 2, 4 and 8 m/s^2): the lag a larger one saves, and what
    it costs on a straight leg, are the README's (1 and 4 m/s^2 tried at 0.3.0.dev18, not kept)."""
    def errors(acceleration_std_m_s2: float) -> list[float]:
        static = ObstacleMap()
        tracker = MoverTracker(replace(TrackerParams(), acceleration_std_m_s2=acceleration_std_m_s2))
        out = []
        for k in range(51):
            t = 0.05 * k
            centre = (-2.0 + min(t, 2.0), 4.0 + max(t - 2.0, 0.0))
            _step(static, tracker, _scan([Circle(centre, 0.3)]), t)
            if k in (39, 44, 46):  # 1.95 s, then 0.2 and 0.3 s after the corner
                (track,) = tracker.movers
                out.append(float(np.linalg.norm(track.velocity - ((1.0, 0.0) if t < 2.0 else (0.0, 1.0)))))
        return out

    settings = [errors(a) for a in (1.0, 2.0, 4.0, 8.0)]
    assert all(before < 1e-3 for before, _, _ in settings)
    for later in (1, 2):
        assert [e[later] for e in settings] == sorted([e[later] for e in settings], reverse=True)
    assert settings[0][1] > 0.9 and settings[3][1] < 0.1


def test_a_circles_track_takes_no_centre_of_another_shape_until_refit_s():
    """Seen as one with a neighbour or fitted by its box, a group's centre is off by up to the radius: a track
    fitted as a circle keeps its prediction for refit_s, then takes what it is given."""
    p = TrackerParams()
    tracker = MoverTracker(p)
    angles = np.linspace(-math.pi / 2 - 0.8, -math.pi / 2 + 0.8, 15)  # the side facing the sensor at the origin
    arc = np.column_stack([2.0 + 0.3 * np.cos(angles), 3.0 + 0.3 * np.sin(angles)])
    wider = np.column_stack([2.0 + 0.6 * np.cos(angles), 3.0 + 0.3 + 0.6 * np.sin(angles)])  # centre 0.3 m off
    line = np.column_stack([np.linspace(1.8, 2.2, 9), np.full(9, 2.7)])  # no circle: its box's centre, 0.3 m off
    scan, t = _scan([]), 0.0
    for k in range(10):
        t = 0.05 * k
        tracker.update([arc], scan, t)
    (track,) = tracker.tracks
    assert track.circle and track.radius_m == pytest.approx(0.3) and track.position == pytest.approx((2.0, 3.0))
    measured_s = t
    for group in (wider, line):
        while t < measured_s + p.refit_s - 0.06:
            x, y, vx, vy = track.state
            dt = round(t + 0.05, 9) - track.last_time_s
            t = round(t + 0.05, 9)
            tracker.update([group], scan, t)
            assert track.state == [x + vx * dt, y + vy * dt, vx, vy] and track.last_time_s == t  # seen, predicted
        t = round(t + 0.05, 9)
        tracker.update([group], scan, t)  # refit_s without a centre: taken
        assert np.linalg.norm(track.position - (2.0, 3.0)) > 0.1 and track.measured_s == t
        for k in range(20):  # back on its own circle
            t = round(t + 0.05, 9)
            tracker.update([arc], scan, t)
        assert track.circle and track.position == pytest.approx((2.0, 3.0), abs=0.01)
        measured_s = t


def test_a_mover_along_a_wall_is_measured_from_its_part_of_the_walls_group():
    """Touching the wall it runs along, the mover is one group with it, too wide to be a mover: its track is
    measured from the points on its predicted circle, where without them it is lost."""
    wall = Rectangle((3.0, 5.0), (4.0, 0.2))  # x 1 to 5, its face at y = 4.9
    for params, followed in ((TrackerParams(), True), (TrackerParams(ring_points=0), False)):
        static, tracker = ObstacleMap(), MoverTracker(params)
        merged = 0
        for k in range(130):
            t = 0.05 * k
            centre = np.array([-2.0 + 1.0 * t, 4.58])  # 2 cm off the face, along it from t = 3 s
            scan = _scan([wall, Circle(tuple(centre), 0.3)])
            wide = [g for g in static.segment(scan) if np.linalg.norm(g.max(axis=0) - g.min(axis=0)) > 1.4
                    and np.any(np.abs(np.linalg.norm(g - centre, axis=1) - 0.3) < 0.01)]
            _step(static, tracker, scan, t)
            if t >= 5.0:
                merged += bool(wide)
                assert bool(tracker.movers) == followed
                if followed:
                    (track,) = tracker.movers
                    assert np.linalg.norm(track.position + track.velocity * (t - track.last_time_s) - centre) < 0.05
                    assert np.linalg.norm(track.velocity - (1.0, 0.0)) < 0.2
                    assert (track in [t for t, _ in tracker.parts]) == bool(wide) and (not wide or track.last_time_s == t)
        assert merged >= 15  # most of the scans from 5 s on


def test_a_mover_seen_as_one_group_with_a_tracked_mover_gets_its_own_track():
    """Side by side, two movers are one group too wide to be either: the tracked one is measured from its circle,
    and what is left of the group, the other, is followed as a group of its own (given to planners apart)."""
    static, tracker = ObstacleMap(), MoverTracker()
    merged, first = 0, None
    for k in range(70):
        t = 0.05 * k
        a = np.array([-3.0 + 1.0 * t, 4.0])  # alone for 1.5 s, then the other beside it, 5 mm apart
        b = a + (0.905, 0.0)
        scan = _scan([Circle(tuple(a), 0.45)] + ([Circle(tuple(b), 0.45)] if t >= 1.5 else []))
        merged += t >= 1.5 and len(static.segment(scan)) == 1
        _step(static, tracker, scan, t)
        on_b = [m for m in tracker.movers if np.linalg.norm(m.position - b) < 0.1]
        if first is None and on_b:
            first = t
        if t >= 2.0:
            (track,) = on_b  # one track on it, not one a scan
            assert np.linalg.norm(track.velocity - (1.0, 0.0)) < 0.1
            assert len([m for m in tracker.tracks if np.linalg.norm(m.position - b) < 0.5]) == 1
            if len(static.segment(scan)) == 1:
                assert (track, True) in tracker.parts and len(track.points) >= 10
    assert merged >= 30 and first is not None and first <= 1.5 + 0.4


FOV_ANGLES = np.linspace(-0.75 * math.pi, 0.75 * math.pi, 541)  # 270 degrees, as the robots' lidars


def test_a_mover_behind_the_sensor_is_carried_on_and_one_gone_in_view_is_dropped():
    """Out of the field of view a moving track goes on by its velocity for hidden_forget_s; a mover that
    vanishes where the rays look is dropped after forget_s."""
    p = TrackerParams()
    static, tracker = ObstacleMap(), MoverTracker(p)
    velocity = np.array([-1.0, 0.0])
    left_view_s = None
    for k in range(130):  # 6.5 s: its centre passes the view's edge (bearing 135 degrees) at x = -3, t = 4 s
        t = 0.05 * k
        centre = np.array([1.0, 3.0]) + velocity * t
        ranges = PlanarRayCaster([Circle(tuple(centre), 0.3)]).ranges(np.zeros(2), FOV_ANGLES, 30.0)
        _step(static, tracker, LidarScan(Pose2D(0.0, 0.0, 0.0), FOV_ANGLES, ranges, 30.0), t)
        if left_view_s is None and not np.isfinite(ranges).any():
            left_view_s = t
        if left_view_s is not None and t - left_view_s < p.hidden_forget_s - 0.1:
            (track,) = tracker.movers  # unseen, carried on
            ahead = t - track.last_time_s
            assert np.linalg.norm(track.position + track.velocity * ahead - centre) < 0.2
    # Wholly out once the centre is its radius beyond the edge ray: 0.3 = (t - 4) sin 45 deg, t = 4.42 (scans 0.05 s)
    assert left_view_s == pytest.approx(4.45)
    assert not tracker.tracks  # dropped hidden_forget_s after it was last seen
    static, tracker = ObstacleMap(), MoverTracker(p)
    for k in range(60):
        t = 0.05 * k
        shapes = [Circle((-1.0 + 1.0 * t, 4.0), 0.3)] if t < 2.0 else []  # gone at 2 s, in full view
        _step(static, tracker, _scan(shapes), t)
        if k == 39:
            assert tracker.movers
        if t >= 2.0 + p.forget_s + 0.01:
            assert not tracker.tracks


def _driven_scans(world_name: str, robot: str, steps: int):
    world = load_world(resolve_world(world_name))
    spec = get_robot(robot)
    with Simulation(world, spec) as sim:
        for k in range(steps):
            sim.drive(0.7 * spec.max_speed_m_s, 0.25 * math.sin(0.1 * k))
            sim.step(12, check_contacts=False)
            yield sim.time_s, sim.scan(np.random.default_rng(k))


@pytest.mark.parametrize("world_name, robot", [("barn:60", "compact"), ("fig5c", "husky"), ("fig67", "husky")])
def test_in_a_static_world_nothing_is_taken_for_a_mover_and_the_map_is_the_untracked_one(world_name, robot):
    tracked, tracker, plain = ObstacleMap(), MoverTracker(), ObstacleMap()
    for time_s, scan in _driven_scans(world_name, robot, 200):
        assert not any(_step(tracked, tracker, scan, time_s))
        plain.update(scan)
    assert tracker.confirmations == [] and len(tracker.tracks) > 0
    assert len(tracked.tracks) == len(plain.tracks)
    for a, b in zip(tracked.tracks, plain.tracks):
        assert np.array_equal(a.keys, b.keys) and np.array_equal(a.sums, b.sums)


def test_free_space_clears_once_something_has_moved():
    """A sample that a ray has since passed well beyond is cleared, but only after a mover has been seen."""
    static, tracker = ObstacleMap(), MoverTracker()
    post = Circle((0.0, 3.0), 0.2)
    _step(static, tracker, _scan([post]), 0.0)
    assert len(static.tracks) == 1
    tracker.confirmations.append((99, 0.0, 0.0))  # as if something had been seen to move
    assert clear_seen_free(static, tracker, _scan([])) > 0 and static.tracks == []


def test_the_physics_env_gives_planners_the_movers_apart_from_the_map(tmp_path):
    from planners.base import Command
    from testbed.episode.envs import PhysicsEnv

    path = tmp_path / "w.yaml"
    path.write_text("name: w\nbounds: [-3, -6, 12, 6]\nstart: [0, 0]\ngoal: [10, 0]\nobstacles:\n"
                    "  - {type: cylinder, radius: 0.3, motion: {waypoints: [[5, -4], [5, 4]], speed_m_s: 1}}\n")
    spec = replace(get_robot("compact"), lidar=replace(get_robot("compact").lidar, noise_std_m=0.0))
    env = PhysicsEnv(load_world(path), spec)
    obs, _ = env.reset(0)
    for _ in range(40):
        obs, *_ = env.step(Command(np.zeros(2), 0.0, 0.0))
    assert obs.tracks is not None and obs.tracks.moving.sum() == 1
    k = int(np.flatnonzero(obs.tracks.moving)[0])
    assert obs.tracks.velocities_m_s[k] == pytest.approx((0.0, 1.0), abs=0.15)
    true_centre = np.array(env.world.obstacle_xy(0, env.time_s))
    assert np.linalg.norm(obs.tracks.positions_m[k] - true_centre) < 0.1
    assert np.min(np.linalg.norm(obs.obstacle_points_m - true_centre, axis=1)) == pytest.approx(0.3, abs=0.05)
    assert len(env.map.surface_points()) == 0  # nothing of the mover in the static map
    figures = env.estimation_figures()
    assert figures["movers_tracked"] == 1 and figures["track_latency_s"] < 1.0
    assert figures["mover_velocity_error_m_s"] < 0.2
    env.close()


def test_the_compiled_free_space_test_is_the_numpy_expression():
    """`_ray_beyond` point by point, compiled, against the vector expression it replaced, to the bit: points
    near and far, on rays and between them, behind the sensor's seam, with some rays that hit nothing."""
    from testbed.sensing.tracking import RAY_LATERAL_M, _ray_beyond

    def reference(points, scan, margin_m, half_width_m=0.0):
        origin = np.array([scan.origin.x, scan.origin.y])
        angles = scan.angles_rad
        count = len(angles)
        spacing = float(angles[1] - angles[0])
        offset = points - origin
        distance = np.linalg.norm(offset, axis=1)
        bearing = np.arctan2(offset[:, 1], offset[:, 0]) - scan.origin.yaw
        ray = np.rint(np.mod(bearing - angles[0], 2 * math.pi) / spacing).astype(np.int64)
        # The rays either side that must pass beyond it too: the two neighbours, or all within half_width_m of it.
        width = np.maximum(1, np.ceil(half_width_m / (distance * spacing)).astype(np.int64)) if half_width_m else 1
        inside = (ray >= width) & (ray < count - width)
        ray = np.where(inside, ray, count // 2)
        reach = np.where(np.isfinite(scan.ranges_m), scan.ranges_m, scan.max_range_m)
        least = np.array([reach[r - w:r + w + 1].min() for r, w in np.broadcast(ray, width)])
        lateral = distance * np.abs(np.sin(bearing - angles[ray]))
        return inside & (lateral <= RAY_LATERAL_M) & (least >= distance + margin_m)

    rng = np.random.default_rng(7)
    angles = np.linspace(-math.pi, math.pi, 360, endpoint=False)
    ranges = rng.uniform(0.5, 12.0, 360)
    ranges[rng.random(360) < 0.2] = np.inf
    scan = LidarScan(Pose2D(1.0, -2.0, 0.7), angles, ranges, 10.0)
    # On the rays (some exactly, some a hair off), and anywhere.
    on = rng.integers(0, 360, 3000)
    along = rng.uniform(0.1, 12.0, (3000, 1)) * np.column_stack([np.cos(angles[on] + 0.7), np.sin(angles[on] + 0.7)])
    points = np.vstack([np.array([1.0, -2.0]) + along + rng.normal(0, 0.01, (3000, 2)) * (rng.random((3000, 1)) < 0.5),
                        rng.uniform(-12, 12, (3000, 2))])
    for margin_m, half_width_m in ((0.0, 0.0), (0.2, 0.0), (0.2, 0.1)):
        ours, theirs = _ray_beyond(points, scan, margin_m, half_width_m), reference(points, scan, margin_m, half_width_m)
        assert ours.dtype == bool and np.array_equal(ours, theirs)
        assert 100 < ours.sum() < len(points) - 100  # both answers are well represented
    # A wider neighbourhood asks more of a point: never free where the three rays alone say it is not.
    wide, narrow = _ray_beyond(points, scan, 0.2, 0.1), _ray_beyond(points, scan, 0.2)
    assert not (wide & ~narrow).any() and (narrow & ~wide).sum() > 100


def test_tracking_quality_by_hand_a_disc_and_a_box_mover():
    """Hits on a disc mover and on a box mover mark each first hit; a moving track within 1 m of a mover hit
    before confirms it and its velocity error is against that mover's; the box is asked for as a shape only
    while it has not been hit, and the phantoms are counted on the first scan of every twenty."""
    from planners.geometry import Circle, Rectangle
    from testbed.sensing.quality import TrackingQuality

    shapes = [Circle((0.0, 0.0), 1.0), Circle((5.0, 0.0), 0.5), Rectangle((0.0, 5.0), (0.5, 0.25), 0.0)]
    quality = TrackingQuality([1, 2], shapes)
    asked: list[float] = []

    def placed(time_s: float):
        def shapes_now():
            asked.append(time_s)
            return [shapes[0], Circle((5.0 + time_s, 0.0), 0.5), Rectangle((0.0, 5.0 - time_s), (0.5, 0.25), 0.0)]
        return shapes_now

    def centres(time_s: float) -> np.ndarray:
        return np.array([[5.0 + time_s, 0.0], [0.0, 5.0 - time_s]])

    velocities = {1: (1.0, 0.0), 2: (0.0, -1.0)}
    none = np.zeros((0, 2))
    # t = 0: a hit on the disc's boundary (5.5, 0); none on the box. The estimate: one sample on the disc, one
    # where nothing is (10, 10): half of it phantom.
    quality.observe(0.0, centres(0.0), placed(0.0), velocities.__getitem__, np.array([[5.5, 0.0]]), none, none,
                    lambda: np.array([[4.5, 0.0], [10.0, 10.0]]))
    assert quality.first_hit_s == {1: 0.0} and quality.phantom_shares == [0.5]
    # t = 0.05: the box's lower side is at y = 4.7; a hit at (0.2, 4.72) is on it. A moving track at (5.3, 0.1)
    # going (0.8, 0.3): within 1 m of the disc's centre (5.05, 0), so it confirms the disc, error |(-0.2, 0.3)|.
    quality.observe(0.05, centres(0.05), placed(0.05), velocities.__getitem__, np.array([[0.2, 4.72]]),
                    np.array([[5.3, 0.1]]), np.array([[0.8, 0.3]]), lambda: none)
    assert quality.first_hit_s == {1: 0.0, 2: 0.05} and quality.confirmed_s == {1: 0.05}
    assert quality.velocity_errors == pytest.approx([math.hypot(0.2, 0.3)])
    assert asked == [0.0, 0.05]  # once a scan (t = 0: the box's hit test and the phantom count), while needed
    quality.observe(0.1, centres(0.1), placed(0.1), velocities.__getitem__, np.array([[0.2, 4.67]]), none, none,
                    lambda: none)
    assert asked == [0.0, 0.05]  # both hit before, no phantom count due: the shapes are not asked for
    figures = quality.figures()
    assert figures["movers_tracked"] == 1 and figures["track_latency_s"] == pytest.approx(0.05)
    assert figures["phantom_fraction"] == 0.5


def test_the_phantom_count_is_every_point_against_every_true_boundary():
    """The count measures a shape only at the points still far and within its box (walls, turned boxes, discs
    standing still and moving): the share of a naive count over every point and every shape, to the bit."""
    from planners.geometry import Circle, Rectangle, signed_distance
    from testbed.sensing.quality import PHANTOM_M, TrackingQuality

    rng = np.random.default_rng(8)
    shapes = [Rectangle((0.0, 10.0), (10.0, 0.1), 0.0), Rectangle((-10.0, 0.0), (0.1, 10.0), 0.0),
              Rectangle((2.0, -3.0), (1.0, 0.3), 0.7), Circle((3.0, 3.0), 0.5), Circle((-4.0, 2.0), 0.4),
              Rectangle((-2.0, -6.0), (0.4, 0.2), 0.0)]
    movers = [4, 5]  # a disc and a box that move
    quality = TrackingQuality(movers, shapes)
    none = np.zeros((0, 2))
    for scan in range(5):
        now = [Circle((-4.0 + 0.3 * scan, 2.0), 0.4), Rectangle((-2.0, -6.0 + 0.2 * scan), (0.4, 0.2), 0.0)]
        placed = shapes[:4] + now
        # Samples on every boundary (within a few cm) and some where nothing is.
        surface = np.vstack([np.column_stack([rng.uniform(-10, 10, 300), 10.0 + rng.normal(0, 0.06, 300)]),
                             np.column_stack([-10.0 + rng.normal(0, 0.06, 300), rng.uniform(-10, 10, 300)]),
                             now[0].centre + 0.42 * np.column_stack([np.cos(a := rng.uniform(0, 7, 40)), np.sin(a)]),
                             rng.uniform(-11, 11, (200, 2))])
        for _ in range(20):  # the count is taken on the first scan of every twenty
            quality.observe(0.05 * scan, np.array([s.centre for s in now]), lambda p=placed: p,
                            lambda i: (0.0, 0.0), none, none, none, lambda pts=surface: pts)
        naive = np.ones(len(surface), dtype=bool)
        for shape in placed:
            naive &= np.abs(signed_distance(shape, surface)) > PHANTOM_M
        assert quality.phantom_shares[-1] == float(np.mean(naive))
    assert 0.05 < quality.phantom_shares[0] < 0.5
    # One point left to measure among several, 1e-16 m from PHANTOM_M (found in review): numpy's product of a
    # single row can round otherwise than the same row among others; the count must be the whole array's.
    box = Rectangle((0.49395902215000165, 1.106732457369192), (1.9164092429485131, 2.7684335734145273),
                    -2.762442740014783)
    disc = Circle((20.0, 20.0), 1.0)
    edge = np.array([[-1.3499491330820899, 0.2868707171268233]])  # (0.10000000000000009 alone, ...964 among others)
    estimate = np.vstack([edge, disc.centre + np.column_stack([np.cos(a := np.linspace(0, 6, 10)), np.sin(a)])])
    lone = TrackingQuality([], [box, disc])
    lone.observe(0.0, np.zeros((0, 2)), lambda: [box, disc], lambda i: (0.0, 0.0), none, none, none,
                 lambda: estimate)
    naive = (np.abs(signed_distance(box, estimate)) > PHANTOM_M) & (np.abs(signed_distance(disc, estimate)) > PHANTOM_M)
    assert lone.phantom_shares == [float(np.mean(naive))]


def test_the_compiled_line_tests_decide_as_numpys_figures_do():
    """`_line_tests` (sums in order) against `_moves_along_a_line` (numpy's): on histories of steady and of jittery
    centres, the whole window's verdict and its recent part's are the same wherever they are decided, and the
    figures lie near enough to their thresholds that both answers and some undecided ones come up."""
    from testbed.sensing.tracking import FAILS, PASSES, UNDECIDED

    tracker, p = MoverTracker(), TrackerParams()
    rng = np.random.default_rng(11)
    verdicts = {FAILS: 0, PASSES: 0, UNDECIDED: 0}
    for case in range(4000):
        n = int(rng.integers(3, 25))
        times = 10.0 + 0.05 * np.arange(n)
        speed = rng.uniform(0.0, 1.0)
        heading = rng.uniform(-math.pi, math.pi)
        jitter = float(rng.choice([0.0, 0.01, 0.05, 0.1]))
        xy = rng.uniform(-20, 20, 2) + speed * (times - times[0])[:, None] * [math.cos(heading), math.sin(heading)]
        xy = xy + rng.normal(0, jitter, (n, 2))
        history = [(float(t), float(x), float(y)) for t, (x, y) in zip(times, xy)]
        since = float(times[-1] - rng.uniform(0.0, 0.6))
        margin = 1e-9 if case % 2 else 0.02  # a wide margin: undecided ones too
        whole, recent = _kernels().line_tests(np.array(history), since, p.confirm_hits, p.moving_speed_m_s,
                                              p.moving_displacement_m, p.consistency_m, margin)
        for verdict, rows in ((whole, history), (recent, [h for h in history if h[0] >= since])):
            verdicts[verdict] += 1
            if verdict != UNDECIDED:
                assert (verdict == PASSES) == tracker._moves_along_a_line(rows)
    assert min(verdicts.values()) > 50, verdicts


def test_a_hidden_track_is_judged_on_the_scans_own_figures():
    """`_hidden` on a scan's `_View`: out of range, behind a 270-degree sensor, behind the ray's hit, or seen."""
    from testbed.sensing.tracking import Track, _hidden, _View

    angles = np.linspace(-0.75 * math.pi, 0.75 * math.pi, 271)
    ranges = np.full(271, np.inf)
    ranges[135] = 2.0  # the ray straight ahead (+x) hits at 2 m
    view = _View.of(LidarScan(Pose2D(0.0, 0.0, 0.0), angles, ranges, 10.0))

    def at(x: float, y: float) -> Track:
        return Track(0, [x, y, 0.0, 0.0], (0.0, 0.0, 0.0), 0.3, 0.0, 0.0, moving=True)

    assert _hidden(at(11.0, 0.0), 1.0, view)  # its near side beyond the range
    assert _hidden(at(-3.0, 0.0), 1.0, view)  # behind the sensor
    assert _hidden(at(4.0, 0.0), 1.0, view)  # behind the hit at 2 m
    assert not _hidden(at(1.0, 0.0), 1.0, view) and not _hidden(at(0.0, 3.0), 1.0, view)
