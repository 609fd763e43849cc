"""The geometry kernel against hand-computed values and brute force; the accelerated queries against the exact ones."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planners.base import RobotLimits
from planners.freespace import ClearanceGrid, FreeSpace, PointIndex, TreeFreeSpace
from planners.geometry import (
    Circle,
    GrownSet,
    GrownShape,
    Rectangle,
    bound_walls,
    box_distance,
    footprint_clearance,
    footprint_distances,
    point_segment_distance,
    signed_distance,
)

COMPACT = RobotLimits(0.34, 2.0, 4.0, half_extents_m=(0.254, 0.215))
DISC = RobotLimits(0.34, 2.0, 4.0)


def _rectangle_boundary(rect: Rectangle, spacing_m: float = 2e-3) -> np.ndarray:
    corners = np.vstack([rect.corners(), rect.corners()[:1]])
    pieces = []
    for a, b in zip(corners[:-1], corners[1:]):
        n = int(math.ceil(np.linalg.norm(b - a) / spacing_m))
        pieces.append(a + (b - a) * np.linspace(0.0, 1.0, n, endpoint=False)[:, None])
    return np.vstack(pieces)


def _inside(rect: Rectangle, points: np.ndarray) -> np.ndarray:
    c, s = math.cos(rect.yaw), math.sin(rect.yaw)
    offset = points - np.asarray(rect.centre)
    local = np.column_stack([c * offset[:, 0] + s * offset[:, 1], -s * offset[:, 0] + c * offset[:, 1]])
    return np.all(np.abs(local) < np.asarray(rect.half_extents), axis=1)


def _brute_signed_distance(rect: Rectangle, points: np.ndarray) -> np.ndarray:
    """Distance to a densely sampled boundary, negative inside: a reference that shares no formula."""
    boundary = _rectangle_boundary(rect)
    distance = np.sqrt(((points[:, None] - boundary[None]) ** 2).sum(axis=2)).min(axis=1)
    return np.where(_inside(rect, points), -distance, distance)


@pytest.mark.parametrize("point, expected", [
    ((2.0, 0.0), 1.0),  # off the end
    ((0.0, -1.5), 1.0),  # off the side
    ((4.0, 4.5), 5.0),  # off a corner: the 3-4-5 triangle
    ((-4.0, -4.5), 5.0),
    ((0.5, 0.0), -0.5),  # inside: the depth to the nearest side
    ((0.9, 0.1), -0.1),
    ((1.0, 0.2), 0.0),  # on the boundary
])
@pytest.mark.parametrize("hypot", [False, True])
def test_box_distance_by_hand(point, expected, hypot):
    assert box_distance(np.array(point), (1.0, 0.5), hypot=hypot) == pytest.approx(expected, abs=1e-12)


def test_the_two_ways_of_the_corner_length_differ_at_most_in_the_last_bits():
    rng = np.random.default_rng(0)
    local = rng.uniform(-3.0, 3.0, (10000, 2))
    by_norm, by_hypot = box_distance(local, (0.4, 0.2)), box_distance(local, (0.4, 0.2), hypot=True)
    assert np.all(np.abs(by_norm - by_hypot) <= 4 * np.spacing(np.abs(by_norm)))


def test_the_signed_distance_of_a_turned_rectangle_is_the_brute_force_one():
    rng = np.random.default_rng(1)
    rect = Rectangle((1.0, -0.5), (0.8, 0.3), 0.7)
    points = rng.uniform(-2.0, 4.0, (500, 2))
    assert signed_distance(rect, points) == pytest.approx(_brute_signed_distance(rect, points), abs=2e-3)


def test_point_segment_distance_by_hand_and_by_sampling():
    assert point_segment_distance(np.array([0.0, 1.0]), np.array([-1.0, 0.0]), np.array([1.0, 0.0])) == 1.0
    assert point_segment_distance(np.array([3.0, 4.0]), np.array([-1.0, 0.0]), np.array([0.0, 0.0])) == 5.0
    assert point_segment_distance(np.array([3.0, 4.0]), np.zeros(2), np.zeros(2)) == 5.0  # no length: a point
    rng = np.random.default_rng(2)
    p, a, b = (rng.uniform(-3, 3, (200, 2)) for _ in range(3))
    samples = a[:, None] + (b - a)[:, None] * np.linspace(0.0, 1.0, 20001)[None, :, None]
    brute = np.sqrt(((samples - p[:, None]) ** 2).sum(axis=2)).min(axis=1)
    assert point_segment_distance(p, a, b) == pytest.approx(brute, abs=1e-3)


def test_the_footprint_at_a_pose_is_the_rectangle_there():
    """footprint_distances (points into each pose's frame) against signed_distance of the same rectangle."""
    rng = np.random.default_rng(3)
    poses = np.column_stack([rng.uniform(-2, 2, 50), rng.uniform(-2, 2, 50), rng.uniform(-4, 4, 50)])
    points = rng.uniform(-3, 3, (80, 2))
    by_pose = footprint_distances(poses, points, COMPACT.half_extents_m)
    for pose, row in zip(poses, by_pose):
        rect = Rectangle((pose[0], pose[1]), COMPACT.half_extents_m, pose[2])
        assert row == pytest.approx(signed_distance(rect, points), abs=1e-12)
    hypot = footprint_distances(poses, points, COMPACT.half_extents_m, hypot=True)  # what footprint_clearance uses
    assert np.array_equal(footprint_clearance(poses, points, COMPACT), hypot.min(axis=1))
    discs = np.linalg.norm(points[None] - poses[:, None, :2], axis=2).min(axis=1) - DISC.footprint_radius_m
    assert footprint_clearance(poses, points, DISC) == pytest.approx(discs, abs=1e-12)
    assert np.all(np.isinf(footprint_clearance(poses, np.zeros((0, 2)), COMPACT)))


def test_the_bound_walls_grown_by_the_radius_end_exactly_at_the_bounds():
    bounds, radius = (-2.0, -3.0, 12.0, 4.0), 0.39
    walls = GrownSet([GrownShape(w, radius) for w in bound_walls(bounds, radius)])
    xmin, ymin, xmax, ymax = bounds
    on_bounds = np.array([[xmin, 0.5], [xmax, 0.5], [5.0, ymin], [5.0, ymax]])
    assert walls.point_clearance(on_bounds) == pytest.approx(np.zeros(4), abs=1e-12)
    assert walls.point_clearance(np.array([[5.0, 0.5]]))[0] == pytest.approx(3.5)  # the nearest bound: 3.5 m
    corners_out = np.array([[xmin - 0.1, ymin - 0.1], [xmax + 0.1, ymax + 0.1]])  # no way round a corner
    assert np.all(walls.point_clearance(corners_out) < 0)


def _every_pose_against_every_rectangle(grown: GrownSet, poses: np.ndarray, limits: RobotLimits) -> np.ndarray:
    """`GrownSet.footprint_clearance` as it was: no pose passed over (the reference for its pruning)."""
    from planners.geometry import from_pose_frames, outline_samples

    half = limits.half_extents_m
    best = np.full(len(poses), np.inf)
    if len(grown.radii):
        best = (footprint_distances(poses, grown.centres, half) - grown.radii[None]).min(axis=1)
    outline = from_pose_frames(poses, outline_samples(half))
    for g in grown.others:
        best = np.minimum(best, g.signed_distance(outline).min(axis=1))
        best = np.minimum(best, footprint_distances(poses, g.core.corners(), half).min(axis=1) - g.margin_m)
    return best


@pytest.mark.parametrize("discs", [0, 5])
def test_the_footprint_clearance_passes_over_only_rectangles_that_cannot_be_nearest(discs):
    # Long walls and small boxes, poses near, far and inside: the figures to the bit of measuring every pose.
    rng = np.random.default_rng(11)
    walls = [Rectangle((0.0, 10.0), (10.0, 0.1), 0.0), Rectangle((-10.0, 0.0), (0.1, 10.0), 0.0),
             Rectangle((0.0, -10.0), (10.0, 0.1), 0.0)]
    boxes = [Rectangle(tuple(c), tuple(h), float(y)) for c, h, y in
             zip(rng.uniform(-8, 8, (6, 2)), rng.uniform(0.1, 1.0, (6, 2)), rng.uniform(-2, 2, 6))]
    circles = [Circle(tuple(c), float(r)) for c, r in zip(rng.uniform(-8, 8, (discs, 2)), rng.uniform(0.1, 0.5, discs))]
    grown = GrownSet([GrownShape(s, 0.05) for s in walls + boxes + circles])
    poses = np.column_stack([rng.uniform(-10.5, 10.5, 800), rng.uniform(-10.5, 10.5, 800), rng.uniform(-4, 4, 800)])
    measured = grown.footprint_clearance(poses, COMPACT)
    assert np.array_equal(measured, _every_pose_against_every_rectangle(grown, poses, COMPACT))
    assert (measured < 0).any() and (measured > 1.0).any()  # overlaps and clear poses both tried


def test_the_footprint_against_grown_shapes_is_exact_for_discs_and_to_the_outline_spacing_for_rectangles():
    rng = np.random.default_rng(4)
    circles = [Circle(tuple(c), float(r)) for c, r in zip(rng.uniform(-3, 3, (6, 2)), rng.uniform(0.1, 0.4, 6))]
    boxes = [Rectangle(tuple(c), tuple(h), float(y)) for c, h, y in
             zip(rng.uniform(-3, 3, (3, 2)), rng.uniform(0.1, 0.5, (3, 2)), rng.uniform(-2, 2, 3))]
    margin = 0.05
    poses = np.column_stack([rng.uniform(-3, 3, 15), rng.uniform(-3, 3, 15), rng.uniform(-4, 4, 15)])
    measured = GrownSet([GrownShape(s, margin) for s in circles + boxes]).footprint_clearance(poses, COMPACT)
    for pose, value in zip(poses, measured):
        robot = Rectangle((pose[0], pose[1]), COMPACT.half_extents_m, pose[2])
        discs = [float(signed_distance(robot, np.array(c.centre))) - c.radius for c in circles]
        outline = _rectangle_boundary(robot)
        # Two rectangles apart: the nearest pair has a corner of one; overlapping ones: the depth is negative.
        rects = [min(float(_brute_signed_distance(b, outline).min()),
                     float(_brute_signed_distance(robot, b.corners()).min())) for b in boxes]
        assert value == pytest.approx(min(discs + rects) - margin, abs=0.01)


def _random_world(rng: np.random.Generator, discs: int, margin_m: float) -> list[GrownShape]:
    """Discs of three radii (so TreeFreeSpace's trees are used) and a few turned rectangles, grown."""
    centres = rng.uniform(-8, 8, (discs, 2))
    radii = rng.choice([0.1, 0.15, 0.25], discs)
    shapes: list[Circle | Rectangle] = [Circle((float(x), float(y)), float(r)) for (x, y), r in zip(centres, radii)]
    shapes += [Rectangle(tuple(c), tuple(h), float(yaw)) for c, h, yaw in
               zip(rng.uniform(-8, 8, (5, 2)), rng.uniform(0.1, 1.0, (5, 2)), rng.uniform(-3, 3, 5))]
    return [GrownShape(s, margin_m) for s in shapes]


@pytest.mark.parametrize("tolerance_m", [0.0, 1e-6, 1e-4, 0.05])
def test_every_free_space_answers_as_the_exact_one(tolerance_m):
    rng = np.random.default_rng(5)
    grown = _random_world(rng, 250, 0.34)
    exact = GrownSet(grown)
    # 2000 queries x 250 discs: above TreeFreeSpace's SMALL_WORK, so its trees and culling answer.
    spaces: list[FreeSpace] = [exact, ClearanceGrid(exact, (-9.0, -9.0, 9.0, 9.0)), TreeFreeSpace(grown)]
    a = rng.uniform(-10, 10, (2000, 2))  # some off the grid: the grid defers those to the exact test
    b = a + rng.normal(0.0, 1.5, (2000, 2))
    points_exact, segments_exact = exact.points_free(a, tolerance_m), exact.segments_free(a, b, tolerance_m)
    assert 0.1 < points_exact.mean() < 0.9 and 0.1 < segments_exact.mean() < 0.9
    for space in spaces:
        assert np.array_equal(space.points_free(a, tolerance_m), points_exact), type(space).__name__
        assert np.array_equal(space.segments_free(a, b, tolerance_m), segments_exact), type(space).__name__


def test_exact_free_space_is_the_clearance_against_the_tolerance():
    exact = GrownSet([GrownShape(Circle((0.0, 0.0), 1.0), 0.5)])
    points = np.array([[1.5, 0.0], [1.49, 0.0], [0.0, 1.51]])
    assert exact.point_clearance(points) == pytest.approx([0.0, -0.01, 0.01])
    assert list(exact.points_free(points)) == [True, False, True]  # touching is free
    assert list(exact.points_free(points, tolerance_m=0.02)) == [True, True, True]
    assert list(exact.segments_free(np.array([[-3.0, 1.4]]), np.array([[3.0, 1.4]]))) == [False]


@pytest.mark.parametrize("footprint", [COMPACT, DISC], ids=["rectangle", "disc"])
def test_the_point_index_answers_as_the_exact_footprint_clearance(footprint):
    rng = np.random.default_rng(6)
    wall = np.column_stack([np.linspace(-3, 3, 121), np.full(121, 0.3)])  # 5 cm apart, beside the poses
    points = np.vstack([wall, rng.uniform(-4, 4, (40, 2))])
    poses = np.column_stack([rng.uniform(-2, 2, 1000), rng.uniform(-2, 2, 1000), rng.uniform(-4, 4, 1000)])
    cap = 0.5
    fast = PointIndex(points, footprint, cap_m=cap).clearance(poses.reshape(10, 100, 3))
    exact = np.minimum(footprint_clearance(poses, points, footprint), cap).reshape(10, 100)
    assert fast == pytest.approx(exact, abs=1e-12)
    assert 0.1 < (exact < cap).mean() < 0.9


def test_the_compiled_footprint_clearance_is_the_numpy_expressions_to_the_bit():
    """Pose by pose and point by point, compiled: the least of footprint_distances(hypot=True) over the points,
    the same floats (poses at any heading, points inside and outside the rectangle)."""
    from planners.geometry import footprint_clearance, footprint_distances
    from testbed.scenario.robots import get_robot

    rng = np.random.default_rng(5)
    limits = get_robot("compact").limits()
    inside = 0
    for _ in range(300):
        poses = np.column_stack([rng.uniform(-1, 1, 12), rng.uniform(-1, 1, 12), rng.uniform(-7, 7, 12)])
        points = rng.uniform(-2, 2, (int(rng.integers(1, 200)), 2))
        reference = footprint_distances(poses, points, limits.half_extents_m, hypot=True).min(axis=1)
        ours = footprint_clearance(poses, points, limits)
        assert np.array_equal(ours, reference)
        inside += int((reference < 0).sum())
    assert inside > 100
    assert footprint_clearance(np.zeros(3), np.array([[1.0, 0.0]]), limits) == 1.0 - limits.half_extents_m[0]


def test_the_first_pose_within_a_floor_and_the_clearance_at_one_pose_are_footprint_clearances():
    """first_pose_within stops at the first pose footprint_clearance puts under the floor (-1: none), and
    pose_clearance is footprint_clearance at one pose, to the bit; for the rectangle and for the disc."""
    from planners.geometry import first_pose_within, pose_clearance
    from testbed.scenario.robots import get_robot

    rng = np.random.default_rng(8)
    found = {True: 0, False: 0}
    for footprint in (get_robot("compact").limits(), DISC):
        for _ in range(300):
            poses = np.column_stack([rng.uniform(-1, 1, 20), rng.uniform(-1, 1, 20), rng.uniform(-7, 7, 20)])
            points = rng.uniform(-4.0, 4.0, (int(rng.integers(0, 120)), 2))
            floor = float(rng.uniform(-0.2, 0.3))
            blocked = np.flatnonzero(footprint_clearance(poses, points, footprint) < floor)
            expected = int(blocked[0]) if len(blocked) else -1
            assert first_pose_within(poses, points, footprint, floor) == expected
            found[expected >= 0] += 1
            pose = tuple(poses[0].tolist())
            assert pose_clearance(pose, points, footprint) == float(footprint_clearance(np.array(pose), points,
                                                                                         footprint))
    assert min(found.values()) > 50


def test_the_nearest_path_point_and_the_polyline_distance_are_the_numpy_expressions_to_the_bit():
    """nearest_point_index: numpy's argmin and min of the norms; polyline_distance: the segment-by-segment numpy
    expression it replaced (segments of no length included)."""
    from planners.geometry import nearest_point_index, polyline_distance

    rng = np.random.default_rng(9)
    for _ in range(500):
        path = np.cumsum(rng.uniform(-0.1, 0.1, (int(rng.integers(2, 60)), 2)), axis=0)
        path[rng.random(len(path)) < 0.1] = path[0]  # repeated points: segments of no length
        position = path[int(rng.integers(len(path)))] + rng.uniform(-0.5, 0.5, 2)
        norms = np.linalg.norm(path - position, axis=1)
        assert nearest_point_index(path, position) == (int(np.argmin(norms)), float(np.min(norms)))
        a, b = path[:-1], path[1:]
        ab = b - a
        t = np.clip(np.einsum("ij,ij->i", position - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12), 0, 1)
        assert polyline_distance(path, position) == float(np.min(np.linalg.norm(a + t[:, None] * ab - position,
                                                                                 axis=1)))
