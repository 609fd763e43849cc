"""Lidar ranges against hand-computed geometry, and the obstacle estimator."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from testbed.scenario.robots import get_robot
from testbed.scenario.world import load_world
from testbed.sensing.estimation import ObstacleMap, fit_circle
from testbed.sim.simulation import LidarScan, Pose2D, Simulation

WORLD = """\
name: rays
bounds: [-6, -6, 6, 6]
start: [0, 0]
start_yaw: 0.0
goal: [-4, -4]
obstacles:
  - {type: box, xy: [3, 0], size: [1, 1]}
  - {type: cylinder, xy: [0, 4], radius: 0.5}
"""


def _ray_circle(origin, angle, centre, radius):
    d = np.array([math.cos(angle), math.sin(angle)])
    f = np.asarray(origin) - np.asarray(centre)
    b = f @ d
    disc = b * b - (f @ f - radius * radius)
    return -b - math.sqrt(disc)


@pytest.fixture(scope="module")
def noiseless_scan():
    husky = get_robot("husky")
    robot = replace(husky, lidar=replace(husky.lidar, noise_std_m=0.0))
    import pathlib
    import tempfile

    with tempfile.TemporaryDirectory() as folder:
        path = pathlib.Path(folder) / "rays.yaml"
        path.write_text(WORLD)
        with Simulation(load_world(path), robot) as sim:
            yield sim.scan(np.random.default_rng(0)), sim.pose()


def test_ray_against_box_face_has_hand_computed_range(noiseless_scan):
    scan, pose = noiseless_scan
    i = int(np.argmin(np.abs(scan.angles_rad)))  # the ray straight ahead
    angle = scan.angles_rad[i] + pose.yaw
    expected = (2.5 - pose.x) / math.cos(angle)  # the box's face is the plane x = 2.5
    assert scan.ranges_m[i] == pytest.approx(expected, abs=1e-3)


@pytest.mark.parametrize("angle_deg", [90.0, 85.0, 95.0])
def test_ray_against_cylinder_has_hand_computed_range(noiseless_scan, angle_deg):
    scan, pose = noiseless_scan
    i = int(np.argmin(np.abs(scan.angles_rad - math.radians(angle_deg))))
    expected = _ray_circle((pose.x, pose.y), scan.angles_rad[i] + pose.yaw, (0.0, 4.0), 0.5)
    assert scan.ranges_m[i] == pytest.approx(expected, abs=2e-3)  # Bullet's collision margin


def test_rays_that_miss_are_inf_and_robot_body_is_never_hit(noiseless_scan):
    scan, pose = noiseless_scan
    i = int(np.argmin(np.abs(scan.angles_rad - math.pi * 0.75)))  # up and to the left: nothing there
    assert math.isinf(scan.ranges_m[i])
    assert np.nanmin(np.where(np.isfinite(scan.ranges_m), scan.ranges_m, np.nan)) > 1.5  # nothing at the robot


def _synthetic_scan(origin, centre, radius, rng, noise=0.01, rays=360, max_range=10.0):
    angles = np.linspace(-math.pi, math.pi, rays, endpoint=False)
    ranges = np.full(rays, np.inf)
    f = np.asarray(origin[:2]) - np.asarray(centre)
    for i, a in enumerate(angles + origin[2]):
        d = np.array([math.cos(a), math.sin(a)])
        b = f @ d
        disc = b * b - (f @ f - radius * radius)
        if disc >= 0 and -b - math.sqrt(disc) > 0:
            ranges[i] = -b - math.sqrt(disc) + rng.normal(0, noise)
    return LidarScan(Pose2D(*origin), angles, ranges, max_range)


def test_estimator_recovers_cylinder_centre_from_one_noisy_scan():
    rng = np.random.default_rng(3)
    m = ObstacleMap()
    m.update(_synthetic_scan((0.0, 0.0, 0.0), (4.0, 1.0), 0.5, rng))
    assert len(m.tracks) == 1
    centres, radii = m.circles()
    assert np.linalg.norm(centres[0] - [4.0, 1.0]) < 0.05  # stated tolerance: 5 cm from one view
    assert radii[0] == pytest.approx(0.5, abs=0.05)


def test_estimator_keeps_one_obstacle_across_scans_and_improves():
    rng = np.random.default_rng(4)
    m = ObstacleMap()
    for origin in [(0.0, 0.0, 0.0), (1.0, -1.5, 0.3), (2.0, 3.0, -0.5), (6.0, 2.5, 2.0)]:
        m.update(_synthetic_scan(origin, (4.0, 1.0), 0.5, rng))
    assert len(m.tracks) == 1
    centres, radii = m.circles()
    assert np.linalg.norm(centres[0] - [4.0, 1.0]) < 0.01  # seen from all round: 1 cm
    nearest = m.nearest_points(np.array([4.0, -1.0]))[0]
    assert np.linalg.norm(nearest - [4.0, 0.5]) < 0.075  # samples are kept on a 5 cm grid


def test_two_separate_obstacles_are_two_tracks():
    rng = np.random.default_rng(5)
    m = ObstacleMap()
    m.update(_synthetic_scan((0.0, 0.0, 0.0), (4.0, 1.0), 0.5, rng))
    m.update(_synthetic_scan((0.0, 0.0, 0.0), (-3.0, 2.0), 0.4, rng))
    assert len(m.tracks) == 2


def test_circle_fit_is_exact_on_exact_points():
    t = np.linspace(0, 1.2, 15)
    pts = np.column_stack([2 + 0.7 * np.cos(t), -1 + 0.7 * np.sin(t)])
    centre, radius = fit_circle(pts, 3.0)
    assert np.allclose(centre, [2, -1]) and radius == pytest.approx(0.7)


def _grazing(origin, angle, shapes, tolerance_m=0.005) -> bool:
    """Does the ray pass within `tolerance_m` of a circle's rim, or near a box corner (where casts disagree)?"""
    from planners.geometry import Circle

    direction = np.array([math.cos(angle), math.sin(angle)])
    for s in shapes:
        points = [np.asarray(s.centre)] if isinstance(s, Circle) else list(s.corners())
        for p in points:
            offset = p - np.asarray(origin)
            across = abs(offset[0] * direction[1] - offset[1] * direction[0])
            rim = s.radius if isinstance(s, Circle) else 0.0
            if offset @ direction > 0 and abs(across - rim) < tolerance_m:
                return True
    return False


@pytest.mark.parametrize("world_name, robot", [("barn:60", "compact"), ("fig5c", "compact"), ("fig67", "husky")])
def test_closed_form_rays_agree_with_bullets(world_name, robot):
    """Cylinders and boxes are cast in closed form; Bullet's convex cast agrees to 1 cm except on grazing rays."""
    from testbed.scenario.library import resolve_world
    from testbed.scenario.shapes import world_shapes

    world = load_world(resolve_world(world_name))
    spec = get_robot(robot)
    spec = replace(spec, lidar=replace(spec.lidar, noise_std_m=0.0))
    shapes = world_shapes(world)
    compared = 0
    with Simulation(world, spec) as ours, Simulation(world, spec, engine_rays_only=True) as bullet:
        for _ in range(4):
            for sim in (ours, bullet):
                sim.drive(0.8 * spec.max_speed_m_s, 0.4)
                sim.step(60)
            a, b = ours.scan(np.random.default_rng(0)), bullet.scan(np.random.default_rng(0))
            assert a.origin == b.origin
            for i in range(len(a.angles_rad)):
                ra, rb = a.ranges_m[i], b.ranges_m[i]
                same = (math.isinf(ra) and math.isinf(rb)) or abs(ra - rb) <= 0.01
                if not same:
                    assert _grazing((a.origin.x, a.origin.y), a.angles_rad[i] + a.origin.yaw, shapes), (i, ra, rb)
                compared += 1
    assert compared > 1000


def _naive_range(origin, angle, shapes, max_range):
    """March along the ray in 1 mm steps: the first point inside a shape (a reference, slow and plain)."""
    from planners.geometry import signed_distance

    direction = np.array([math.cos(angle), math.sin(angle)])
    t = 0.0
    while t <= max_range:
        p = np.asarray(origin) + t * direction
        d = min(float(signed_distance(s, p)) for s in shapes)
        if d <= 0:
            return t
        t += max(d, 1e-3)  # sphere tracing: never steps over a surface
    return math.inf


def test_planar_rays_against_a_naive_ray_march():
    from planners.geometry import Circle, Rectangle
    from testbed.sim.raycast import PlanarRayCaster

    shapes = [Circle((3.0, 0.5), 0.4), Circle((-2.0, -2.0), 1.0), Rectangle((0.0, 3.0), (1.5, 0.3), 0.4),
              Rectangle((0.6, -0.2), (0.5, 0.5), 0.0)]  # the origin is inside the last box's bounding circle
    caster = PlanarRayCaster(shapes)
    origin = np.array([0.0, 0.0])
    for angles in (np.linspace(-math.pi, math.pi, 360, endpoint=False) + 0.3,  # a lidar's: uniform
                   np.random.default_rng(2).uniform(-math.pi, math.pi, 50)):  # any angles
        ours = caster.ranges(origin, angles, 10.0)
        reference = np.array([_naive_range(origin, a, shapes, 10.0) for a in angles])
        finite = np.isfinite(reference)
        assert np.array_equal(np.isfinite(ours), finite)
        assert np.max(np.abs(ours[finite] - reference[finite])) < 2e-3


def test_planar_rays_find_a_shape_straddling_a_full_circle_lidars_seam():
    """The first ray points at -pi: a shape just behind the robot spans both ends of the scan."""
    from planners.geometry import Circle
    from testbed.sim.raycast import PlanarRayCaster

    shapes = [Circle((-3.0, -0.3), 0.5), Circle((-3.0, 0.3), 0.5)]
    angles = np.linspace(-math.pi, math.pi, 720, endpoint=False)
    ours = PlanarRayCaster(shapes).ranges(np.zeros(2), angles, 10.0)
    reference = np.array([_naive_range(np.zeros(2), a, shapes, 10.0) for a in angles])
    assert np.array_equal(np.isfinite(ours), np.isfinite(reference))
    assert np.max(np.abs(ours[np.isfinite(ours)] - reference[np.isfinite(reference)])) < 2e-3
